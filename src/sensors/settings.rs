//! What the sensors are, validated and in SI: the typed form of the
//! configuration's `sensors:` section (`crate::config` builds it).

use serde::Serialize;

/// Which way an accelerometer's axis points on the housing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Outwards, `(cos a, sin a)` at mount angle `a`.
    Radial,
    /// Counter-clockwise (the carrier's sense of rotation), `(-sin a, cos a)`.
    Tangential,
}

impl Direction {
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Radial => "radial",
            Direction::Tangential => "tangential",
        }
    }
}

/// Shape of the transmission-path weight as a planet passes a sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WindowShape {
    /// `cos^2(pi d / w)` for `|d| < w / 2`, else 0 (`w`: full width).
    Hann,
    /// `exp(-4 ln 2 d^2 / w^2)` (`w`: full width at half maximum).
    Gaussian,
}

/// The analogue-to-digital converter of a channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AdcSettings {
    pub bits: u32,
    /// Inputs in `[-full_scale, full_scale]` (output unit: m/s^2, or V with
    /// a sensitivity) map onto the `2^bits` codes; beyond, they clip.
    pub full_scale: f64,
}

/// One housing accelerometer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccelerometerSettings {
    /// The entry's name in the configuration.
    pub name: String,
    /// Mount angle on the housing, fixed frame, from +x counter-clockwise
    /// (+y is up: gravity points along -y).
    pub angle_rad: f64,
    pub direction: Direction,
    pub window: WindowShape,
    pub window_width_rad: f64,
    /// Weight of the ring's lumped rigid-body acceleration (1 = as the
    /// model computes it, 0 = transmission paths only).
    pub rigid_body_gain: f64,
    /// Ring-planet mesh force to acceleration at the sensor when the planet
    /// is under it ((m/s^2)/N).
    pub ring_path_gain_m_per_s2_per_n: f64,
    /// Sun-planet mesh force to acceleration ((m/s^2)/N): through planet,
    /// planet bearing and ring, so smaller.
    pub sun_path_gain_m_per_s2_per_n: f64,
    /// Input-referred white noise, standard deviation (m/s^2); 0 = none.
    pub noise_rms_m_per_s2: f64,
    /// The sensor saturates at +-this acceleration (m/s^2); `None` = never.
    pub range_m_per_s2: Option<f64>,
    /// Output volts per m/s^2; `None` = the output is in m/s^2.
    pub sensitivity_v_per_m_per_s2: Option<f64>,
    pub adc: Option<AdcSettings>,
}

impl AccelerometerSettings {
    /// A radial sensor at `angle_rad` with the default paths for `params`
    /// and an ideal signal chain. Default ring path gain `1 / m_ring` (the
    /// ring's mass includes the housing): the acceleration the force would
    /// give the whole housing as a rigid body, a scale rather than a
    /// measured path (docs/MODEL.md, Sensors).
    pub fn ideal(name: &str, angle_rad: f64, params: &crate::model::GearboxParams) -> Self {
        let ring = 1.0 / params.ring.mass_kg;
        AccelerometerSettings {
            name: name.into(),
            angle_rad,
            direction: Direction::Radial,
            window: WindowShape::Hann,
            window_width_rad: default_window_width_rad(params.planet_count()),
            rigid_body_gain: 1.0,
            ring_path_gain_m_per_s2_per_n: ring,
            sun_path_gain_m_per_s2_per_n: DEFAULT_SUN_TO_RING_PATH_RATIO * ring,
            noise_rms_m_per_s2: 0.0,
            range_m_per_s2: None,
            sensitivity_v_per_m_per_s2: None,
            adc: None,
        }
    }

    /// The channel's name with its unit, as the messages carry it:
    /// `<name>_m_per_s2`, or `<name>_v` with a sensitivity.
    pub fn channel_name(&self) -> String {
        match self.sensitivity_v_per_m_per_s2 {
            Some(_) => format!("{}_v", self.name),
            None => format!("{}_m_per_s2", self.name),
        }
    }
}

/// Default sun path gain as a fraction of the ring path gain.
pub const DEFAULT_SUN_TO_RING_PATH_RATIO: f64 = 0.25;

/// Default window width: one planet spacing, `2 pi / N`.
pub fn default_window_width_rad(planets: usize) -> f64 {
    2.0 * std::f64::consts::PI / planets.max(1) as f64
}

/// The once-per-revolution tachometer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TachoSettings {
    /// Carrier angle of the pulse mark (rad): a pulse when the carrier
    /// angle crosses it, once per revolution.
    pub carrier_mark_rad: f64,
    /// Also a pulse once per sun revolution (nominal sun kinematics).
    pub sun_pulses: bool,
}

/// Every sensor of a run (`sensors:`; absent = today's single ring
/// accelerometer on `vibration` at `simulation.vibration_sample_rate_hz`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorSettings {
    /// One rate for every accelerometer channel and the `vibration` topic (Hz).
    pub sample_rate_hz: f64,
    /// Seed of the sensor noise (per channel streams derived from it).
    pub noise_seed: u64,
    /// Sorted by name (the channel order of the messages): entries of a
    /// ROS 2 parameters file are a map, whose order means nothing.
    pub accelerometers: Vec<AccelerometerSettings>,
    pub tacho: Option<TachoSettings>,
    /// Anti-alias filter: sample at this multiple of the rate, low-pass
    /// and decimate (`antialias`); 1 = point samples of the exact solution.
    pub anti_alias_oversampling: u32,
}

impl SensorSettings {
    /// No accelerometer channels, no tacho: only the ring's fixed-frame
    /// acceleration on `vibration`.
    pub fn legacy(sample_rate_hz: f64) -> Self {
        SensorSettings {
            sample_rate_hz,
            noise_seed: 0,
            accelerometers: Vec::new(),
            tacho: None,
            anti_alias_oversampling: 1,
        }
    }

    pub fn channel_names(&self) -> Vec<String> {
        self.accelerometers.iter().map(|a| a.channel_name()).collect()
    }

    /// The model outputs these sensors read: the ring's x and y (the
    /// `vibration` topic), its u for a tangential accelerometer, and one
    /// path force per planet when every accelerometer weighs the sun and
    /// ring paths alike (else every mesh force).
    pub fn output_set(&self) -> crate::model::outputs::OutputSet {
        use crate::model::outputs::OutputSet;
        let gains = |a: &AccelerometerSettings| (a.sun_path_gain_m_per_s2_per_n, a.ring_path_gain_m_per_s2_per_n);
        let Some(first) = self.accelerometers.first() else {
            return OutputSet::PlanetPaths {
                ring_u: false,
                gains: None,
            };
        };
        if self.accelerometers.iter().any(|a| gains(a) != gains(first)) {
            return OutputSet::Meshes;
        }
        OutputSet::PlanetPaths {
            ring_u: self.accelerometers.iter().any(|a| a.direction == Direction::Tangential),
            gains: Some(gains(first)),
        }
    }
}
