//! Stage two for the `sensors:` section: checks every entry (errors name
//! the dotted parameter, with the accelerometer's name) and builds
//! [`SensorSettings`] in SI, defaults filled in.

use super::raw::{RawAccelerometer, RawSensors};
use super::{Checker, DEG};
use crate::sensors::settings::{
    default_window_width_rad, AccelerometerSettings, AdcSettings, Direction, SensorSettings, TachoSettings,
    WindowShape, DEFAULT_SUN_TO_RING_PATH_RATIO,
};

/// The model's numbers the defaults come from.
pub(super) struct Defaults {
    pub planets: usize,
    pub ring_mass_kg: f64,
}

/// `vibration_rate_hz`: `simulation.vibration_sample_rate_hz`, the rate
/// when the section gives none.
pub(super) fn validate(
    c: &mut Checker,
    raw: Option<&RawSensors>,
    vibration_rate_hz: f64,
    params: &Defaults,
) -> SensorSettings {
    let Some(r) = raw else {
        return SensorSettings::legacy(vibration_rate_hz);
    };
    let rate = match r.sample_rate_hz {
        Some(f) => {
            if c.check("sensors.sample_rate_hz", f) && f != vibration_rate_hz {
                c.fail(
                    "sensors.sample_rate_hz",
                    f,
                    &format!(
                        "differs from simulation.vibration_sample_rate_hz = {vibration_rate_hz}: one sample clock serves \
                         the accelerometers and the vibration topic; give both the same value (or leave \
                         sensors.sample_rate_hz out)"
                    ),
                );
            }
            f
        }
        None => vibration_rate_hz,
    };
    let noise_seed = match r.noise_seed {
        Some(s) => {
            c.check_count("sensors.noise_seed", s);
            s.max(0) as u64
        }
        None => 0,
    };
    let accelerometers = r
        .accelerometers
        .iter()
        .map(|(name, a)| accelerometer(c, name, a, params))
        .collect();
    let tacho = r.tacho.as_ref().filter(|t| t.enabled.unwrap_or(true)).map(|t| {
        let mark = t.carrier_mark_deg.unwrap_or(0.0);
        c.check("sensors.tacho.carrier_mark_deg", mark);
        TachoSettings {
            carrier_mark_rad: mark * DEG,
            sun_pulses: t.sun_pulses.unwrap_or(false),
        }
    });
    let anti_alias_oversampling = match r.anti_alias_oversampling {
        Some(f) => {
            c.check_count("sensors.anti_alias_oversampling", f);
            f.clamp(1, 16) as u32
        }
        None => 1,
    };
    SensorSettings {
        sample_rate_hz: rate,
        noise_seed,
        accelerometers,
        tacho,
        anti_alias_oversampling,
    }
}

fn accelerometer(c: &mut Checker, name: &str, a: &RawAccelerometer, params: &Defaults) -> AccelerometerSettings {
    let field = |key: &str| format!("sensors.accelerometers.{name}.{key}");
    // The name becomes the channel name (`<name>_m_per_s2`) and a ROS 2 parameter segment.
    let well_formed = name.chars().next().is_some_and(|ch| ch.is_ascii_lowercase())
        && name
            .chars()
            .all(|ch| ch.is_ascii_lowercase() || ch.is_ascii_digit() || ch == '_');
    if !well_formed {
        c.fail(
            &format!("sensors.accelerometers.{name}"),
            name,
            "an accelerometer's name must be lower_snake_case (letters, digits, _; a letter first)",
        );
    }
    c.check(&field("angle_deg"), a.angle_deg);
    let direction = match a.direction.as_deref() {
        None | Some("radial") => Direction::Radial,
        Some("tangential") => Direction::Tangential,
        Some(other) => {
            c.not_one_of(&field("direction"), other);
            Direction::Radial
        }
    };
    let window = match a.window.as_deref() {
        None | Some("hann") => WindowShape::Hann,
        Some("gaussian") => WindowShape::Gaussian,
        Some(other) => {
            c.not_one_of(&field("window"), other);
            WindowShape::Hann
        }
    };
    let mut get = |key: &str, v: Option<f64>| {
        if let Some(v) = v {
            c.check(&field(key), v);
        }
        v
    };
    let width = get("window_width_deg", a.window_width_deg).map(|w| w * DEG);
    let rigid = get("rigid_body_gain", a.rigid_body_gain);
    let ring = get("ring_path_gain_m_per_s2_per_n", a.ring_path_gain_m_per_s2_per_n);
    let sun = get("sun_path_gain_m_per_s2_per_n", a.sun_path_gain_m_per_s2_per_n);
    let noise = get("noise_rms_m_per_s2", a.noise_rms_m_per_s2);
    let range = get("range_m_per_s2", a.range_m_per_s2);
    let sensitivity = get("sensitivity_v_per_m_per_s2", a.sensitivity_v_per_m_per_s2);
    let full_scale = get("adc_full_scale", a.adc_full_scale);
    if let Some(b) = a.adc_bits {
        c.check_count(&field("adc_bits"), b);
    }
    let adc = match (a.adc_bits, full_scale) {
        (Some(bits), Some(full_scale)) => Some(AdcSettings {
            bits: bits.clamp(2, 32) as u32,
            full_scale,
        }),
        (None, None) => None,
        (Some(bits), None) => {
            c.fail(&field("adc_bits"), bits, "needs adc_full_scale (the ADC's input range)");
            None
        }
        (None, Some(fs)) => {
            c.fail(&field("adc_full_scale"), fs, "needs adc_bits (the ADC's resolution)");
            None
        }
    };
    let ring = ring.unwrap_or(1.0 / params.ring_mass_kg);
    AccelerometerSettings {
        name: name.to_string(),
        angle_rad: a.angle_deg * DEG,
        direction,
        window,
        window_width_rad: width.unwrap_or_else(|| default_window_width_rad(params.planets)),
        rigid_body_gain: rigid.unwrap_or(1.0),
        ring_path_gain_m_per_s2_per_n: ring,
        sun_path_gain_m_per_s2_per_n: sun.unwrap_or(DEFAULT_SUN_TO_RING_PATH_RATIO * ring),
        noise_rms_m_per_s2: noise.unwrap_or(0.0),
        range_m_per_s2: range,
        sensitivity_v_per_m_per_s2: sensitivity,
        adc,
    }
}
