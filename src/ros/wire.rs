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
message!(Float64, "std_msgs/msg/Float64", Float64 { data: 1.0 });
message!(Wrench, "geometry_msgs/msg/Wrench", Wrench::default());
message!(Clock, "rosgraph_msgs/msg/Clock", Clock::default());
message!(Header, "std_msgs/msg/Header", h());

/// The per-tick messages of one sample, filled in place (the vectors keep
/// their capacity from tick to tick).
#[derive(Debug, Clone, Default)]
pub struct TickMessages {
    pub tooth_forces: ToothForces,
    pub bearing_loads: BearingLoads,
    pub mesh_states: MeshStates,
    pub state: GearboxState,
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
    GetTypeDescriptionResponse
);
