//! Rust types of the messages on the wire, field for field as in `msg/`
//! (`gearbox_msgs`) and the standard packages; `serde` gives their CDR
//! encoding. `tests` check them against the parsed `.msg` definitions.
//! Struct names are the ROS type names, so the check can follow nesting.

use crate::model::ContactState;
use crate::telemetry::Sample;
use serde::{Deserialize, Serialize};

/// A message type with its ROS 2 name.
pub trait Message: Serialize {
    /// `pkg/msg/Type`.
    const TYPE_NAME: &'static str;
    /// An instance with one element in every array (for the field check).
    fn example() -> Self;
}

/// CDR little-endian with the 4-byte encapsulation header, as DDS and
/// rosbag2 carry it.
pub fn to_cdr<T: Serialize>(msg: &T) -> Result<Vec<u8>, cdr_encoding::Error> {
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    out.extend(cdr_encoding::to_vec::<T, byteorder::LittleEndian>(msg)?);
    Ok(out)
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// Simulation time in seconds to ROS time, rounded to the nanosecond.
    pub fn from_secs(t: f64) -> Self {
        let ns = (t * 1e9).round() as i64;
        Time {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }
    pub fn as_nanos(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }
}

/// `header.frame_id` of the telemetry: the carrier frame, in which the
/// model's coordinates are (it rotates with the carrier).
pub const CARRIER_FRAME_ID: &str = "gearbox_carrier";
/// `header.frame_id` of `Vibration`: the fixed housing frame.
pub const HOUSING_FRAME_ID: &str = "gearbox_housing";

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    pub fn at(t_secs: f64, frame_id: &str) -> Self {
        Header {
            stamp: Time::from_secs(t_secs),
            frame_id: frame_id.to_string(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ToothForces {
    pub header: Header,
    pub sun_drive_force_n: Vec<f64>,
    pub sun_back_force_n: Vec<f64>,
    pub ring_drive_force_n: Vec<f64>,
    pub ring_back_force_n: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BearingLoads {
    pub header: Header,
    pub planet_radial_n: Vec<f64>,
    pub planet_tangential_n: Vec<f64>,
    pub planet_magnitude_n: Vec<f64>,
    pub planet_contact_angle_rad: Vec<f64>,
    pub carrier_ring_x_n: f64,
    pub carrier_ring_y_n: f64,
    pub carrier_ring_magnitude_n: f64,
    pub sun_ring_x_n: f64,
    pub sun_ring_y_n: f64,
    pub sun_ring_magnitude_n: f64,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MeshStates {
    pub header: Header,
    pub sun_state: Vec<u8>,
    pub ring_state: Vec<u8>,
    pub sun_radial_gap_closed: Vec<bool>,
    pub ring_radial_gap_closed: Vec<bool>,
    pub sun_radial_closure_m: Vec<f64>,
    pub ring_radial_closure_m: Vec<f64>,
    pub sun_radial_gap_m: f64,
    pub ring_radial_gap_m: f64,
    pub load_sharing: Vec<f64>,
}

impl MeshStates {
    pub const SEPARATED: u8 = ContactState::Separated as u8;
    pub const DRIVE: u8 = ContactState::Drive as u8;
    pub const BACK: u8 = ContactState::Back as u8;
    pub const WEDGED: u8 = ContactState::Wedged as u8;
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct GearboxState {
    pub header: Header,
    pub names: Vec<String>,
    pub position_m: Vec<f64>,
    pub velocity_m_per_s: Vec<f64>,
    pub carrier_angle_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Vibration {
    pub header: Header,
    pub sample_rate_hz: f64,
    pub accel_x_m_per_s2: Vec<f64>,
    pub accel_y_m_per_s2: Vec<f64>,
}

impl Vibration {
    /// Refills `self` (buffers reused) with a batch whose first sample is at
    /// `start_secs`, in the fixed housing frame.
    pub fn set_batch(&mut self, start_secs: f64, sample_rate_hz: f64, x: &[f64], y: &[f64]) {
        self.header = Header::at(start_secs, HOUSING_FRAME_ID);
        self.sample_rate_hz = sample_rate_hz;
        self.accel_x_m_per_s2.clear();
        self.accel_x_m_per_s2.extend_from_slice(x);
        self.accel_y_m_per_s2.clear();
        self.accel_y_m_per_s2.extend_from_slice(y);
    }

    pub fn batch(start_secs: f64, sample_rate_hz: f64, x: &[f64], y: &[f64]) -> Self {
        let mut v = Vibration::default();
        v.set_batch(start_secs, sample_rate_hz, x, y);
        v
    }
}

/// `gearbox_msgs/Accelerometers`: one batch of every accelerometer channel.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Accelerometers {
    pub header: Header,
    pub sample_rate_hz: f64,
    pub first_sample_index: u64,
    pub channel_names: Vec<String>,
    pub channel_angles_rad: Vec<f64>,
    pub channel_directions: Vec<String>,
    pub data: Vec<f64>,
}

impl Accelerometers {
    /// The channel description of `sensors` (once per run; batches then
    /// only refill the header, index and data).
    pub fn for_settings(sensors: &crate::sensors::SensorSettings) -> Self {
        Accelerometers {
            header: Header::at(0.0, HOUSING_FRAME_ID),
            sample_rate_hz: sensors.sample_rate_hz,
            channel_names: sensors.channel_names(),
            channel_angles_rad: sensors.accelerometers.iter().map(|a| a.angle_rad).collect(),
            channel_directions: sensors
                .accelerometers
                .iter()
                .map(|a| a.direction.as_str().to_string())
                .collect(),
            ..Default::default()
        }
    }

    /// Refills the batch part (buffers reused): the stamp is the first
    /// sample's due time `first_sample_index / sample_rate_hz`.
    pub fn set_batch(&mut self, b: &crate::sensors::SensorBatch) {
        self.header.stamp = Time::from_secs(b.first_sample_index as f64 / b.sample_rate_hz);
        self.sample_rate_hz = b.sample_rate_hz;
        self.first_sample_index = b.first_sample_index;
        self.data.clear();
        self.data.extend_from_slice(&b.data);
    }
}

/// `gearbox_msgs/Tacho`: pulses since the previous message and the carrier angle.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Tacho {
    pub header: Header,
    pub carrier_angle_rad: f64,
    pub carrier_speed_rad_per_s: f64,
    pub carrier_revolutions: u64,
    pub carrier_pulse_times_s: Vec<f64>,
    pub sun_pulse_times_s: Vec<f64>,
}

impl Tacho {
    /// Refills `self` (buffers reused) for the tick at `t_secs` with carrier
    /// angle `carrier_angle_rad` (unwrapped) and the pulses of `b`.
    pub fn set(&mut self, t_secs: f64, carrier_angle_rad: f64, speed_rad_per_s: f64, b: &crate::sensors::SensorBatch) {
        self.header = Header::at(t_secs, HOUSING_FRAME_ID);
        self.carrier_angle_rad = carrier_angle_rad.rem_euclid(std::f64::consts::TAU);
        self.carrier_speed_rad_per_s = speed_rad_per_s;
        self.carrier_revolutions = b.carrier_revolutions;
        self.carrier_pulse_times_s.clear();
        self.carrier_pulse_times_s
            .extend_from_slice(&b.carrier_pulse_times_secs);
        self.sun_pulse_times_s.clear();
        self.sun_pulse_times_s.extend_from_slice(&b.sun_pulse_times_secs);
    }
}

/// `std_msgs/Float64` (the carrier torque command).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Float64 {
    pub data: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Wrench` (the aerodynamic load command).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    pub force: Vector3,
    pub torque: Vector3,
}

/// `builtin_interfaces/Duration` (named so as not to shadow `std::time::Duration`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Duration")]
pub struct RosDuration {
    pub sec: i32,
    pub nanosec: u32,
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Quaternion` (the definition's default is the identity).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// A rotation by `angle_rad` about +z.
    pub fn about_z(angle_rad: f64) -> Self {
        let (s, c) = (0.5 * angle_rad).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `std_msgs/ColorRGBA` (components in [0, 1]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[allow(clippy::upper_case_acronyms)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

impl ColorRGBA {
    /// From 8-bit sRGB and alpha.
    pub fn from_rgba8([r, g, b, a]: [u8; 4]) -> Self {
        let f = |v: u8| v as f32 / 255.0;
        ColorRGBA {
            r: f(r),
            g: f(g),
            b: f(b),
            a: f(a),
        }
    }
    pub fn from_rgb8([r, g, b]: [u8; 3]) -> Self {
        Self::from_rgba8([r, g, b, 255])
    }
}

/// `visualization_msgs/UVCoordinate`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[allow(clippy::upper_case_acronyms)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `sensor_msgs/CompressedImage` (a marker's texture).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/MeshFile`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/Marker` (Jazzy: with texture and mesh-file fields).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub type_: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    pub lifetime: RosDuration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const ARROW: i32 = 0;
    pub const SPHERE: i32 = 2;
    pub const LINE_STRIP: i32 = 4;
    pub const LINE_LIST: i32 = 5;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const ADD: i32 = 0;
    pub const DELETEALL: i32 = 3;
}

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `geometry_msgs/TransformStamped`: `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

/// `tf2_msgs/TFMessage` (`/tf`, `/tf_static`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[allow(clippy::upper_case_acronyms)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}

impl TFMessage {
    /// Sets `self` (buffers reused) to the one transform of the carrier
    /// frame in the housing frame at `stamp`: a rotation by the carrier
    /// angle about z (the model's gravity, `-(sin phi, cos phi)` in the
    /// carrier frame, is then straight down in the housing frame).
    pub fn set_carrier(&mut self, stamp: Time, carrier_angle_rad: f64, housing: &str, carrier: &str) {
        self.transforms.resize_with(1, TransformStamped::default);
        let ts = &mut self.transforms[0];
        ts.header.stamp = stamp;
        if ts.header.frame_id != housing {
            ts.header.frame_id = housing.to_string();
        }
        if ts.child_frame_id != carrier {
            ts.child_frame_id = carrier.to_string();
        }
        ts.transform = Transform {
            translation: Vector3::default(),
            rotation: Quaternion::about_z(carrier_angle_rad),
        };
    }
}

/// `rosgraph_msgs/Clock`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}

macro_rules! message {
    ($t:ty, $name:literal, $ex:expr) => {
        impl Message for $t {
            const TYPE_NAME: &'static str = $name;
            fn example() -> Self {
                $ex
            }
        }
    };
}

fn h() -> Header {
    Header::at(1.5, "carrier")
}

message!(
    ToothForces,
    "gearbox_msgs/msg/ToothForces",
    ToothForces {
        header: h(),
        sun_drive_force_n: vec![1.0],
        sun_back_force_n: vec![2.0],
        ring_drive_force_n: vec![3.0],
        ring_back_force_n: vec![4.0],
    }
);
message!(
    BearingLoads,
    "gearbox_msgs/msg/BearingLoads",
    BearingLoads {
        header: h(),
        planet_radial_n: vec![1.0],
        planet_tangential_n: vec![1.0],
        planet_magnitude_n: vec![1.0],
        planet_contact_angle_rad: vec![1.0],
        ..Default::default()
    }
);
message!(
    MeshStates,
    "gearbox_msgs/msg/MeshStates",
    MeshStates {
        header: h(),
        sun_state: vec![1],
        ring_state: vec![3],
        sun_radial_gap_closed: vec![false],
        ring_radial_gap_closed: vec![true],
        sun_radial_closure_m: vec![1e-4],
        ring_radial_closure_m: vec![1e-4],
        load_sharing: vec![1.0],
        ..Default::default()
    }
);
message!(
    GearboxState,
    "gearbox_msgs/msg/GearboxState",
    GearboxState {
        header: h(),
        names: vec!["carrier.x".into()],
        position_m: vec![0.0],
        velocity_m_per_s: vec![0.0],
        carrier_angle_rad: 0.0,
    }
);
message!(
    Vibration,
    "gearbox_msgs/msg/Vibration",
    Vibration {
        header: h(),
        sample_rate_hz: 10e3,
        accel_x_m_per_s2: vec![0.0],
        accel_y_m_per_s2: vec![0.0],
    }
);
message!(
    Accelerometers,
    "gearbox_msgs/msg/Accelerometers",
    Accelerometers {
        header: h(),
        sample_rate_hz: 51.2e3,
        first_sample_index: 1,
        channel_names: vec!["top_m_per_s2".into()],
        channel_angles_rad: vec![0.0],
        channel_directions: vec!["radial".into()],
        data: vec![0.0],
    }
);
message!(
    Tacho,
    "gearbox_msgs/msg/Tacho",
    Tacho {
        header: h(),
        carrier_angle_rad: 0.0,
        carrier_speed_rad_per_s: 1.0,
        carrier_revolutions: 1,
        carrier_pulse_times_s: vec![1.0],
        sun_pulse_times_s: vec![1.0],
    }
);
message!(Float64, "std_msgs/msg/Float64", Float64 { data: 1.0 });
message!(Wrench, "geometry_msgs/msg/Wrench", Wrench::default());
message!(Clock, "rosgraph_msgs/msg/Clock", Clock::default());
message!(Header, "std_msgs/msg/Header", h());
message!(
    MarkerArray,
    "visualization_msgs/msg/MarkerArray",
    MarkerArray {
        markers: vec![Marker {
            header: h(),
            points: vec![Point::default()],
            colors: vec![ColorRGBA::default()],
            texture: CompressedImage {
                data: vec![0],
                ..Default::default()
            },
            uv_coordinates: vec![UVCoordinate::default()],
            mesh_file: MeshFile {
                filename: "m".into(),
                data: vec![0],
            },
            ..Default::default()
        }],
    }
);
message!(
    TFMessage,
    "tf2_msgs/msg/TFMessage",
    TFMessage {
        transforms: vec![TransformStamped::default()],
    }
);

/// The per-tick messages of one sample, filled in place (the vectors keep
/// their capacity from tick to tick).
#[derive(Debug, Clone, Default)]
pub struct TickMessages {
    pub tooth_forces: ToothForces,
    pub bearing_loads: BearingLoads,
    pub mesh_states: MeshStates,
    pub state: GearboxState,
    pub tooth_contacts: super::faults::ToothContactsMsg,
}

impl TickMessages {
    /// `dof_names` once per model (`Layout::dof_name`).
    pub fn new(dof_names: Vec<String>) -> Self {
        let mut m = TickMessages::default();
        m.state.names = dof_names;
        m
    }

    pub fn fill(&mut self, s: &Sample, frame_id: &str) {
        let p = s.load_sharing.len();
        let header = |h: &mut Header| {
            h.stamp = Time::from_secs(s.t_secs);
            if h.frame_id != frame_id {
                h.frame_id = frame_id.to_string();
            }
        };
        let t = &mut self.tooth_forces;
        header(&mut t.header);
        refill(&mut t.sun_drive_force_n, (0..p).map(|j| s.meshes[2 * j].drive_n));
        refill(&mut t.sun_back_force_n, (0..p).map(|j| s.meshes[2 * j].back_n));
        refill(&mut t.ring_drive_force_n, (0..p).map(|j| s.meshes[2 * j + 1].drive_n));
        refill(&mut t.ring_back_force_n, (0..p).map(|j| s.meshes[2 * j + 1].back_n));
        let b = &mut self.bearing_loads;
        header(&mut b.header);
        refill(&mut b.planet_radial_n, s.bearings[..p].iter().map(|f| f.first_n));
        refill(&mut b.planet_tangential_n, s.bearings[..p].iter().map(|f| f.second_n));
        refill(&mut b.planet_magnitude_n, s.bearings[..p].iter().map(|f| f.magnitude_n));
        refill(
            &mut b.planet_contact_angle_rad,
            s.bearings[..p].iter().map(|f| f.contact_angle_rad),
        );
        let (cr, sr) = (&s.bearings[p], &s.bearings[p + 1]);
        (b.carrier_ring_x_n, b.carrier_ring_y_n, b.carrier_ring_magnitude_n) =
            (cr.first_n, cr.second_n, cr.magnitude_n);
        (b.sun_ring_x_n, b.sun_ring_y_n, b.sun_ring_magnitude_n) = (sr.first_n, sr.second_n, sr.magnitude_n);
        let m = &mut self.mesh_states;
        header(&mut m.header);
        refill(&mut m.sun_state, (0..p).map(|j| s.meshes[2 * j].state as u8));
        refill(&mut m.ring_state, (0..p).map(|j| s.meshes[2 * j + 1].state as u8));
        refill(
            &mut m.sun_radial_gap_closed,
            (0..p).map(|j| s.meshes[2 * j].radial_gap_closed),
        );
        refill(
            &mut m.ring_radial_gap_closed,
            (0..p).map(|j| s.meshes[2 * j + 1].radial_gap_closed),
        );
        refill(
            &mut m.sun_radial_closure_m,
            (0..p).map(|j| s.meshes[2 * j].radial_closure_m),
        );
        refill(
            &mut m.ring_radial_closure_m,
            (0..p).map(|j| s.meshes[2 * j + 1].radial_closure_m),
        );
        m.sun_radial_gap_m = s.meshes[0].radial_gap_m;
        m.ring_radial_gap_m = s.meshes[1].radial_gap_m;
        refill(&mut m.load_sharing, s.load_sharing.iter().copied());
        let st = &mut self.state;
        header(&mut st.header);
        refill(&mut st.position_m, s.x_m.iter().copied());
        refill(&mut st.velocity_m_per_s, s.v_m_per_s.iter().copied());
        st.carrier_angle_rad = s.carrier_angle_rad;
        let tc = &mut self.tooth_contacts;
        header(&mut tc.header);
        tc.fill(&s.tooth_contacts);
    }
}

/// The sensor messages of one batch, filled in place: `vibration` (the
/// ring's acceleration), `accelerometers` (when channels are configured)
/// and `tacho` (when configured).
#[derive(Debug, Clone)]
pub struct SensorMessages {
    pub vibration: Vibration,
    pub accelerometers: Option<Accelerometers>,
    pub tacho: Option<Tacho>,
    carrier_speed_rad_per_s: f64,
}

/// Which of [`SensorMessages`] a batch filled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorsDue {
    pub vibration: bool,
    pub accelerometers: bool,
    pub tacho: bool,
}

impl SensorMessages {
    pub fn new(sensors: &crate::sensors::SensorSettings, carrier_speed_rad_per_s: f64) -> Self {
        SensorMessages {
            vibration: Vibration::default(),
            accelerometers: (!sensors.accelerometers.is_empty()).then(|| Accelerometers::for_settings(sensors)),
            tacho: sensors.tacho.as_ref().map(|_| Tacho::default()),
            carrier_speed_rad_per_s,
        }
    }

    /// Refills from batch `b` ending at the tick at `t_secs` with carrier
    /// angle `carrier_angle_rad`; batches without samples fill no
    /// vibration or accelerometers, the tacho is due every batch.
    pub fn fill(&mut self, t_secs: f64, carrier_angle_rad: f64, b: &crate::sensors::SensorBatch) -> SensorsDue {
        let samples = b.samples() > 0;
        if samples {
            self.vibration
                .set_batch(b.start_secs, b.sample_rate_hz, &b.ring_x_m_per_s2, &b.ring_y_m_per_s2);
        }
        let accelerometers = match &mut self.accelerometers {
            Some(a) if samples => {
                a.set_batch(b);
                true
            }
            _ => false,
        };
        let tacho = match &mut self.tacho {
            Some(t) => {
                t.set(t_secs, carrier_angle_rad, self.carrier_speed_rad_per_s, b);
                true
            }
            None => false,
        };
        SensorsDue {
            vibration: samples,
            accelerometers,
            tacho,
        }
    }

    /// Record time (ns) of the batch's sample messages: the stamp of
    /// `vibration`, as before the accelerometers existed.
    pub fn samples_time_ns(&self) -> u64 {
        self.vibration.header.stamp.as_nanos().max(0) as u64
    }
}

/// One tick's messages; any may be missing (filtered bags, cut files).
#[derive(Debug, Clone, Copy, Default)]
pub struct TickParts<'a> {
    pub tooth_forces: Option<&'a ToothForces>,
    pub bearing_loads: Option<&'a BearingLoads>,
    pub mesh_states: Option<&'a MeshStates>,
    pub state: Option<&'a GearboxState>,
}

impl<'a> TickParts<'a> {
    pub fn all(m: &'a TickMessages) -> Self {
        TickParts {
            tooth_forces: Some(&m.tooth_forces),
            bearing_loads: Some(&m.bearing_loads),
            mesh_states: Some(&m.mesh_states),
            state: Some(&m.state),
        }
    }
    /// The stamp of the first message present.
    pub fn stamp(&self) -> Option<Time> {
        let h = [
            self.tooth_forces.map(|m| &m.header),
            self.bearing_loads.map(|m| &m.header),
            self.mesh_states.map(|m| &m.header),
            self.state.map(|m| &m.header),
        ];
        h.into_iter().flatten().next().map(|h| h.stamp)
    }

    /// [`Self::stamp`] in ns.
    pub fn stamp_ns(&self) -> Option<i64> {
        self.stamp().map(|t| t.as_nanos())
    }

    /// The schematic's view of the tick (missing messages draw as zero).
    pub fn frame_input(&self) -> crate::schematic::FrameInput<'a> {
        let v = |m: Option<&'a Vec<f64>>| m.map_or(&[][..], |v| v.as_slice());
        let (tf, b, m) = (self.tooth_forces, self.bearing_loads, self.mesh_states);
        crate::schematic::FrameInput {
            t_secs: self.stamp_ns().unwrap_or(0) as f64 * 1e-9,
            position_m: self.state.map_or(&[][..], |s| s.position_m.as_slice()),
            carrier_angle_rad: self.state.map(|s| s.carrier_angle_rad),
            sun_drive_n: v(tf.map(|m| &m.sun_drive_force_n)),
            sun_back_n: v(tf.map(|m| &m.sun_back_force_n)),
            ring_drive_n: v(tf.map(|m| &m.ring_drive_force_n)),
            ring_back_n: v(tf.map(|m| &m.ring_back_force_n)),
            sun_state: m.map_or(&[][..], |m| m.sun_state.as_slice()),
            ring_state: m.map_or(&[][..], |m| m.ring_state.as_slice()),
            bearing_radial_n: v(b.map(|b| &b.planet_radial_n)),
            bearing_tangential_n: v(b.map(|b| &b.planet_tangential_n)),
        }
    }
}

fn refill<T>(v: &mut Vec<T>, it: impl Iterator<Item = T>) {
    v.clear();
    v.extend(it);
}

/// `diagnostic_msgs/KeyValue`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

/// `diagnostic_msgs/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/DiagnosticArray`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

message!(
    DiagnosticArray,
    "diagnostic_msgs/msg/DiagnosticArray",
    DiagnosticArray {
        header: h(),
        status: vec![DiagnosticStatus {
            level: 0,
            name: "n".into(),
            message: "m".into(),
            hardware_id: "h".into(),
            values: vec![KeyValue {
                key: "k".into(),
                value: "v".into()
            }]
        }],
    }
);

/// `std_srvs/srv/Trigger` request (empty in the .srv; IDL gives empty
/// structures this one placeholder member).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TriggerRequest {
    pub structure_needs_at_least_one_member: u8,
}

/// `std_srvs/srv/Trigger` response.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TriggerResponse {
    pub success: bool,
    pub message: String,
}

/// `type_description_interfaces/srv/GetTypeDescription` request.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct GetTypeDescriptionRequest {
    pub type_name: String,
    pub type_hash: String,
    pub include_type_sources: bool,
}

/// `type_description_interfaces/msg/TypeSource`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TypeSource {
    pub type_name: String,
    pub encoding: String,
    pub raw_file_contents: String,
}

/// `type_description_interfaces/srv/GetTypeDescription` response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GetTypeDescriptionResponse {
    pub successful: bool,
    pub failure_reason: String,
    pub type_description: crate::ros::type_description::TypeDescription,
    pub type_sources: Vec<TypeSource>,
    pub extra_information: Vec<KeyValue>,
}

macro_rules! ros2_message {
    ($($t:ty),*) => {
        $(impl ros2_client::Message for $t {})*
    };
}
ros2_message!(
    Time,
    Header,
    ToothForces,
    BearingLoads,
    MeshStates,
    GearboxState,
    Vibration,
    Accelerometers,
    Tacho,
    Float64,
    Vector3,
    Wrench,
    Clock,
    KeyValue,
    DiagnosticStatus,
    DiagnosticArray,
    TriggerRequest,
    TriggerResponse,
    GetTypeDescriptionRequest,
    GetTypeDescriptionResponse,
    RosDuration,
    Point,
    Quaternion,
    Pose,
    ColorRGBA,
    UVCoordinate,
    CompressedImage,
    MeshFile,
    Marker,
    MarkerArray,
    Transform,
    TransformStamped,
    TFMessage
);
