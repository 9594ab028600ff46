//! Issue 12, validation "Fault frequencies": with a local tooth fault the
//! housing accelerometer's spectrum has lines at the textbook fault
//! frequency that the healthy run does not have. Ring fixed, f_c the
//! carrier frequency, f_m = Z_r f_c:
//! - sun tooth: N f_m / Z_s (6.375 Hz in the paper example),
//! - planet tooth: f_m / Z_p,
//! - ring tooth: N f_c, the planet-pass frequency. Not tested here: the
//!   healthy planet-pass comb sits on the same lines and is 10-100 times
//!   stronger than what a 0.4 crack adds there (a synchronous average is
//!   the tool for it; see the issue notes).
//!
//! Sampled at 16 kHz for about 16 s (a whole number of carrier turns),
//! Hann window; the line at
//! the fault frequency and at twice it must exceed the healthy run's by the
//! case's factor.

mod common;

use gearbox_sim::config::Config;
use gearbox_sim::sensors::Sensors;
use gearbox_sim::sim::Simulation;
use rustfft::num_complex::Complex;
use std::f64::consts::PI;

/// Above twice the top natural frequency (3.9 kHz), so the resonances that
/// every stiffness switch rings do not fold into the band (a sample is the
/// signal at its instant: there is no anti-alias filter).
const RATE_HZ: f64 = 16384.0;

fn config(extra: &[&str]) -> Config {
    let mut o = vec![
        format!("simulation.vibration_sample_rate_hz:={RATE_HZ}"),
        "sensors.accelerometers.top.angle_deg:=90.0".to_string(),
    ];
    o.extend(extra.iter().map(|s| s.to_string()));
    let o: Vec<&str> = o.iter().map(String::as_str).collect();
    common::config_with(&o)
}

/// The accelerometer channel over `secs` after a settling second.
fn signal(cfg: &Config, secs: f64) -> Vec<f64> {
    let mut sim = Simulation::new(cfg).unwrap();
    let mut s = Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs());
    let settle = (1.0 * cfg.simulation.tick_rate_hz) as u64;
    let ticks = settle + (secs * cfg.simulation.tick_rate_hz).round() as u64;
    let mut out = Vec::new();
    for k in 0..ticks {
        sim.advance_tick(&mut s).unwrap();
        if k >= settle {
            out.extend(s.batch().channel(0));
        }
        s.clear();
    }
    out
}

/// Hann-windowed amplitude spectrum; bin `k` is at `k RATE / len`.
fn spectrum(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = x
        .iter()
        .enumerate()
        .map(|(i, v)| Complex::new((v - mean) * (0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos()), 0.0))
        .collect();
    rustfft::FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    buf[..n / 2].iter().map(|c| c.norm() / n as f64).collect()
}

/// Largest amplitude within one bin of `f_hz`.
fn line(spec: &[f64], len: usize, f_hz: f64) -> f64 {
    let k = (f_hz * len as f64 / RATE_HZ).round() as usize;
    debug_assert!(k >= 1);
    spec[k - 1..=k + 1].iter().fold(0.0f64, |m, v| m.max(*v))
}

struct Case {
    name: &'static str,
    config: &'static [&'static str],
    fault: &'static [&'static str],
    /// The fault frequency from the tooth counts.
    fault_hz: fn(&Config) -> f64,
    /// How much the faulted line must exceed the healthy one.
    ratio: f64,
}

fn fm(c: &Config) -> f64 {
    c.model.mesh_frequency_hz
}
fn n_planets(c: &Config) -> f64 {
    c.model.planet_count() as f64
}

#[test]
fn issue12_tooth_faults_add_lines_at_their_characteristic_frequencies() {
    let secs = 16.0;
    let sun: &[&str] = &[
        "faults.c.kind:=crack",
        "faults.c.gear:=sun",
        "faults.c.tooth:=3",
        "faults.c.severity:=0.4",
    ];
    let planet: &[&str] = &[
        "faults.c.kind:=crack",
        "faults.c.gear:=planet",
        "faults.c.planet:=0",
        "faults.c.tooth:=5",
        "faults.c.severity:=0.4",
    ];
    let cases = [
        Case {
            name: "sun tooth, paper example",
            config: &[],
            fault: sun,
            fault_hz: |c| n_planets(c) * fm(c) / c.model.geometry.sun_teeth as f64,
            ratio: 10.0,
        },
        Case {
            name: "sun tooth, 4 planets, 50 Hz mesh",
            config: &["planets.count:=4", "operating.mesh_frequency_hz:=50.0"],
            fault: sun,
            fault_hz: |c| n_planets(c) * fm(c) / c.model.geometry.sun_teeth as f64,
            ratio: 10.0,
        },
        Case {
            name: "planet tooth, paper example",
            config: &[],
            fault: planet,
            fault_hz: |c| fm(c) / c.model.geometry.planet_teeth as f64,
            ratio: 10.0,
        },
        Case {
            name: "planet tooth, 4 planets",
            config: &["planets.count:=4"],
            fault: planet,
            fault_hz: |c| fm(c) / c.model.geometry.planet_teeth as f64,
            ratio: 10.0,
        },
    ];
    for case in &cases {
        let healthy = config(case.config);
        let mut with: Vec<&str> = case.config.to_vec();
        with.extend_from_slice(case.fault);
        let faulty = config(&with);
        let f = (case.fault_hz)(&healthy);
        // A whole number of carrier turns, so the strong healthy lines
        // (multiples of f_c) sit on bins and do not leak.
        let f_c = fm(&healthy) / healthy.model.geometry.ring_teeth as f64;
        let secs = (secs * f_c).round() / f_c;
        let (h, x) = (signal(&healthy, secs), signal(&faulty, secs));
        assert_eq!(h.len(), x.len());
        let (sh, sx) = (spectrum(&h), spectrum(&x));
        let len = h.len();
        // The fault frequency and its second harmonic.
        let mut shown = Vec::new();
        for k in 1..=2 {
            let (a, b) = (line(&sh, len, k as f64 * f), line(&sx, len, k as f64 * f));
            shown.push(format!(
                "{:.3} Hz: healthy {a:.3e}, faulted {b:.3e} m/s^2",
                k as f64 * f
            ));
            assert!(
                b > case.ratio * a,
                "{}: no line at {k} x {f:.3} Hz: healthy {a:.3e}, faulted {b:.3e} m/s^2",
                case.name
            );
        }
        eprintln!("{}: {}", case.name, shown.join("; "));
    }
}
