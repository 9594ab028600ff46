//! Issue 12, sensors: the optional anti-alias filter
//! (`sensors.anti_alias_oversampling`, src/sensors/antialias.rs). Tones fed
//! through the sensor set as the ring's acceleration: one above the output
//! Nyquist frequency is attenuated by the design's 80 dB, one in the
//! passband comes out with the design's ripple and no delay (the samples'
//! time stamps hold); and the simulated 2 kHz spectrum loses its aliased
//! floor.

mod common;

use gearbox_sim::config::Config;
use gearbox_sim::model::outputs;
use gearbox_sim::sensors::antialias::{PASSBAND_FRACTION, STOPBAND_ATTENUATION_DB, STOPBAND_FRACTION};
use gearbox_sim::sensors::Sensors;
use gearbox_sim::sim::Simulation;
use std::f64::consts::PI;

const RATE_HZ: f64 = 2048.0;

fn config(oversampling: u32) -> Config {
    config_with(oversampling, &[])
}

fn config_with(oversampling: u32, extra: &[&str]) -> Config {
    let mut o = vec![
        format!("simulation.vibration_sample_rate_hz:={RATE_HZ}"),
        "sensors.accelerometers.top.angle_deg:=90.0".to_string(),
        format!("sensors.anti_alias_oversampling:={oversampling}"),
    ];
    o.extend(extra.iter().map(|s| s.to_string()));
    let o: Vec<&str> = o.iter().map(String::as_str).collect();
    common::config_with(&o)
}

/// The `vibration` channel (ring x, fixed frame) when the ring's
/// acceleration is `tone(t)` along x: the sensors sampled directly at their
/// exact-sample times, as the simulation would call them.
fn through_sensors(cfg: &Config, secs: f64, tone: impl Fn(f64) -> f64) -> (Vec<f64>, u64, f64) {
    let sim = Simulation::new(cfg).unwrap();
    let model = sim.model();
    let mut s = Sensors::new(&cfg.sensors, model, secs + 1.0);
    let fine = RATE_HZ * cfg.sensors.anti_alias_oversampling as f64;
    let mut o = vec![0.0; model.output_count()];
    for i in 1..=(secs * fine) as u64 {
        let t = i as f64 / fine;
        // The outputs hold the ring's absolute acceleration on the carrier axes.
        let (sn, cs) = model.carrier_angle_rad(t).sin_cos();
        let v = tone(t);
        o[outputs::RING_X] = cs * v;
        o[outputs::RING_Y] = -sn * v;
        s.sample(model, i, t, &o);
    }
    let b = s.batch();
    (b.ring_x_m_per_s2.clone(), b.first_sample_index, b.start_secs)
}

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

#[test]
fn issue12_anti_alias_stops_tones_above_nyquist_and_passes_the_band_undelayed() {
    let cfg = config(4);
    let secs = 2.0;
    // Skip the start (the filter's history begins constant) and the tail.
    let skip = 64;
    for f_hz in [
        (STOPBAND_FRACTION + 0.02) * RATE_HZ,
        0.7 * RATE_HZ,
        1.3 * RATE_HZ,
        3.1 * RATE_HZ,
    ] {
        let (x, _, _) = through_sensors(&cfg, secs, |t| (2.0 * PI * f_hz * t).sin());
        let out = rms(&x[skip..]) * 2f64.sqrt();
        let db = -20.0 * out.log10();
        eprintln!("{f_hz:.0} Hz tone (above {:.0} Hz Nyquist): {db:.1} dB", RATE_HZ / 2.0);
        assert!(
            db >= STOPBAND_ATTENUATION_DB,
            "{f_hz} Hz: attenuated by only {db:.1} dB"
        );
    }
    // Unfiltered, the 0.7 x rate tone comes through at full size (as 0.3 x rate).
    let (x, _, _) = through_sensors(&config(1), secs, |t| (2.0 * PI * 0.7 * RATE_HZ * t).sin());
    let alias = rms(&x[skip..]) * 2f64.sqrt();
    assert!((alias - 1.0).abs() < 1e-2, "unfiltered: {alias}");
    for f_hz in [10.0, 0.2 * RATE_HZ, PASSBAND_FRACTION * RATE_HZ] {
        let tone = |t: f64| (2.0 * PI * f_hz * t + 0.3).sin();
        let (x, first, start) = through_sensors(&cfg, secs, tone);
        assert_eq!(first, 1, "output sample k is due at k / rate");
        assert!((start - 1.0 / RATE_HZ).abs() < 1e-12);
        // Sample k against the tone at k / rate: any delay would show here.
        let err = x
            .iter()
            .enumerate()
            .skip(skip)
            .map(|(k, v)| (v - tone((first + k as u64) as f64 / RATE_HZ)).abs())
            .fold(0.0f64, f64::max);
        eprintln!(
            "{f_hz:.0} Hz tone (passband to {:.0} Hz): max error {err:.2e}",
            PASSBAND_FRACTION * RATE_HZ
        );
        assert!(err < 2e-4, "{f_hz} Hz: error {err:.2e} (ripple or delay)");
    }
}

/// Amplitude spectrum (Hann) of channel 0 over `secs` after a settling second.
fn spectrum(cfg: &Config, secs: f64) -> Vec<f64> {
    let mut sim = Simulation::new(cfg).unwrap();
    let mut s = Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs());
    let settle = cfg.simulation.tick_rate_hz as u64;
    let mut x = Vec::new();
    for k in 0..settle + (secs * cfg.simulation.tick_rate_hz) as u64 {
        sim.advance_tick(&mut s).unwrap();
        if k >= settle {
            x.extend(s.batch().channel(0));
        }
        s.clear();
    }
    common::hann_spectrum(&x)
}

#[test]
fn issue12_anti_alias_lowers_the_2_khz_spectrum_floor() {
    // 12 carrier turns, 0.06 Hz bins.
    let extra = &["operating.mesh_frequency_hz:=50.0"][..];
    let secs = 12.0 * 68.0 / 50.0;
    let (raw, filtered) = (
        spectrum(&config_with(1, extra), secs),
        spectrum(&config_with(4, extra), secs),
    );
    let bin = |f: f64| (f * secs) as usize;
    // The floor: the median bin between 50 Hz and the passband edge (most
    // bins hold no line of the signal itself).
    let floor = |s: &[f64]| {
        let mut v = s[bin(50.0)..bin(PASSBAND_FRACTION * RATE_HZ)].to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (fr, ff) = (floor(&raw), floor(&filtered));
    eprintln!(
        "2048 Hz floor (median bin, 50-819 Hz): point samples {fr:.2e}, anti-aliased {ff:.2e} m/s^2 ({:.0}x)",
        fr / ff
    );
    assert!(ff < fr / 3.0, "floor {fr:.2e} -> {ff:.2e}");
}
