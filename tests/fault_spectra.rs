//! Issue 12, validation "Fault frequencies": with a local tooth fault the
//! housing accelerometer's spectrum has lines at the textbook fault
//! frequency that the healthy run does not have. Ring fixed, f_c the
//! carrier frequency, f_m = Z_r f_c:
//! - sun tooth: N f_m / Z_s (6.375 Hz in the paper example),
//! - planet tooth: f_m / Z_p,
//! - ring tooth: N f_c, the planet-pass frequency: the healthy
//!   planet-pass comb sits on the same lines and is 10-100 times stronger
//!   than what a 0.4 crack adds there, so not in a plain spectrum (below).
//!
//! Sampled at 16 kHz over a whole number of carrier turns, Hann window;
//! the line at the fault frequency and at twice it must exceed the healthy
//! run's by the case's factor.
//!
//! The ring tooth is shown as a CM engineer would: a time-synchronous
//! average over carrier revolutions (resampled between tacho pulses)
//! against a healthy baseline, at the carrier angles where each planet
//! meets the faulted tooth (docs/MODEL.md, "Seeing tooth faults").

mod common;

use gearbox_sim::config::Config;
use gearbox_sim::sensors::Sensors;
use gearbox_sim::sim::Simulation;
use rustfft::num_complex::Complex;
use std::f64::consts::PI;

/// Above twice the top natural frequency (3.9 kHz), so the resonances that
/// every stiffness switch rings do not fold into the band (a sample is the
/// signal at its instant: the anti-alias filter is off by default).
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
    /// Record length in carrier revolutions (resolution `f_c / turns`).
    turns: f64,
}

fn fm(c: &Config) -> f64 {
    c.model.mesh_frequency_hz
}
fn n_planets(c: &Config) -> f64 {
    c.model.planet_count() as f64
}

#[test]
fn issue12_tooth_faults_add_lines_at_their_characteristic_frequencies() {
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
            turns: 8.0,
        },
        Case {
            name: "sun tooth, 4 planets, 50 Hz mesh",
            config: &["planets.count:=4", "operating.mesh_frequency_hz:=50.0"],
            fault: sun,
            fault_hz: |c| n_planets(c) * fm(c) / c.model.geometry.sun_teeth as f64,
            ratio: 10.0,
            turns: 8.0,
        },
        Case {
            name: "planet tooth, paper example",
            config: &[],
            fault: planet,
            fault_hz: |c| fm(c) / c.model.geometry.planet_teeth as f64,
            ratio: 10.0,
            turns: 8.0,
        },
        Case {
            name: "planet tooth, 4 planets",
            config: &["planets.count:=4"],
            fault: planet,
            fault_hz: |c| fm(c) / c.model.geometry.planet_teeth as f64,
            ratio: 10.0,
            turns: 8.0,
        },
        // At 50 Hz (f_c = 50/68 Hz) 16384 Hz is 22282.24 samples per carrier
        // turn, so the broadband stiffness-switch content above Nyquist
        // folds onto fractional carrier orders: order 3 x 22282.24 - 66844
        // = 2.72 (2.00 Hz, 2e-4 m/s^2) sits 0.1 orders from f_m / Z_p
        // (order 68/26 = 2.615, 1.923 Hz). Resolving the two takes more
        // than 8 turns: 52 turns (= 136 planet-tooth periods) put both
        // f_m / Z_p and 2 f_m / Z_p on bins.
        Case {
            name: "planet tooth, 4 planets, 50 Hz mesh",
            config: &["planets.count:=4", "operating.mesh_frequency_hz:=50.0"],
            fault: planet,
            fault_hz: |c| fm(c) / c.model.geometry.planet_teeth as f64,
            ratio: 10.0,
            turns: 52.0,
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
        let secs = case.turns / f_c;
        let (h, x) = (signal(&healthy, secs), signal(&faulty, secs));
        assert_eq!(h.len(), x.len());
        let (sh, sx) = (common::hann_spectrum(&h), common::hann_spectrum(&x));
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

/// An accelerometer record with the tacho: channel 0 from `t0_secs` at
/// `RATE_HZ`, and the carrier pulse times.
struct Record {
    x: Vec<f64>,
    t0_secs: f64,
    pulses_secs: Vec<f64>,
}

/// `revs` whole carrier revolutions (and a little more) after a settling second.
fn record(cfg: &Config, revs: usize) -> Record {
    let mut sim = Simulation::new(cfg).unwrap();
    let mut s = Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs());
    let settle = (1.0 * cfg.simulation.tick_rate_hz) as u64;
    let mut r = Record {
        x: Vec::new(),
        t0_secs: f64::NAN,
        pulses_secs: Vec::new(),
    };
    for k in 0.. {
        sim.advance_tick(&mut s).unwrap();
        if k >= settle {
            let b = s.batch();
            if r.x.is_empty() {
                r.t0_secs = b.first_sample_index as f64 / b.sample_rate_hz;
            }
            r.x.extend(b.channel(0));
            r.pulses_secs.extend_from_slice(&b.carrier_pulse_times_secs);
        }
        s.clear();
        if r.pulses_secs.len() > revs + 1 {
            break;
        }
    }
    r
}

/// Zeroes every frequency above `cutoff_hz` (a brick-wall low-pass over
/// the whole record), so the resampling below does not alias.
fn low_pass(x: &[f64], cutoff_hz: f64) -> Vec<f64> {
    let n = x.len();
    let mut buf: Vec<Complex<f64>> = x.iter().map(|v| Complex::new(*v, 0.0)).collect();
    let mut planner = rustfft::FftPlanner::new();
    planner.plan_fft_forward(n).process(&mut buf);
    let k_cut = (cutoff_hz * n as f64 / RATE_HZ) as usize;
    for (k, c) in buf.iter_mut().enumerate() {
        if k.min(n - k) > k_cut {
            *c = Complex::new(0.0, 0.0);
        }
    }
    planner.plan_fft_inverse(n).process(&mut buf);
    buf.iter().map(|c| c.re / n as f64).collect()
}

/// Time-synchronous average over carrier revolutions: each revolution
/// between two tacho pulses is resampled onto `m` equal carrier-angle steps
/// (angle 0 at the pulse), and the revolutions are averaged.
fn synchronous_average(r: &Record, m: usize) -> Vec<f64> {
    let f_c = (r.pulses_secs.len() - 1) as f64 / (r.pulses_secs.last().unwrap() - r.pulses_secs[0]);
    // Below both the sample rate's and the angular grid's Nyquist frequency.
    let x = low_pass(&r.x, 0.45 * RATE_HZ.min(m as f64 * f_c));
    let mut avg = vec![0.0; m];
    let revs: Vec<(f64, f64)> = r
        .pulses_secs
        .windows(2)
        .map(|w| (w[0], w[1]))
        .filter(|(a, b)| *a >= r.t0_secs && ((b - r.t0_secs) * RATE_HZ) as usize + 1 < x.len())
        .collect();
    for (a, b) in &revs {
        for (i, v) in avg.iter_mut().enumerate() {
            let s = (a + (b - a) * i as f64 / m as f64 - r.t0_secs) * RATE_HZ;
            let (k, frac) = (s.floor() as usize, s - s.floor());
            *v += x[k] * (1.0 - frac) + x[k + 1] * frac;
        }
    }
    avg.iter_mut().for_each(|v| *v /= revs.len() as f64);
    avg
}

/// Mean square of `x` (one carrier revolution on an even grid) over
/// carrier angles `[from_rad, to_rad)`, wrapping.
fn segment_energy(x: &[f64], from_rad: f64, to_rad: f64) -> f64 {
    let m = x.len() as i64;
    let step = 2.0 * PI / m as f64;
    let (a, b) = ((from_rad / step).round() as i64, (to_rad / step).round() as i64);
    let sum: f64 = (a..b).map(|i| x[i.rem_euclid(m) as usize].powi(2)).sum();
    sum / (b - a) as f64
}

/// Where ring tooth `tooth` sits (fixed-frame angle, rad): planet 0's
/// carrier-frame position plus the carrier angle at the middle of that
/// tooth's contact with planet 0, from the ground-truth tooth contacts.
fn ring_tooth_angle_rad(cfg: &Config, tooth: usize) -> f64 {
    let sim = Simulation::new(cfg).unwrap();
    let model = sim.model();
    let f_m = fm(cfg);
    let turn = cfg.model.geometry.ring_teeth as f64 / f_m;
    let dt = 1.0 / (f_m * 200.0);
    let inside: Vec<f64> = (0..(turn / dt) as usize)
        .map(|i| i as f64 * dt)
        .filter(|t| model.teeth_in_contact(1, *t).has_central_tooth(tooth))
        .collect();
    // The contact may wrap past the scan's end: then it is split, and the
    // later piece is a revolution early.
    let mid = if inside.last().unwrap() - inside[0] > 0.5 * turn {
        let (early, late): (Vec<f64>, Vec<f64>) = inside.iter().partition(|t| **t < 0.5 * turn);
        (early.iter().sum::<f64>() + late.iter().map(|t| t - turn).sum::<f64>()) / inside.len() as f64
    } else {
        inside.iter().sum::<f64>() / inside.len() as f64
    };
    model.carrier_angle_rad(mid) + cfg.model.planet_angles_rad[0]
}

#[test]
fn issue12_ring_tooth_crack_shows_in_the_synchronous_average_where_each_planet_meets_it() {
    const M: usize = 16384;
    let sensor_deg = 90.0;
    for (name, extra, revs) in [
        ("paper example", &[][..], 16),
        (
            "4 planets, 50 Hz mesh",
            &["planets.count:=4", "operating.mesh_frequency_hz:=50.0"][..],
            16,
        ),
    ] {
        let mut base: Vec<&str> = vec!["sensors.tacho.carrier_mark_deg:=0.0"];
        base.extend_from_slice(extra);
        let healthy = config(&base);
        let z_r = healthy.model.geometry.ring_teeth as usize;
        // The ring tooth under the sensor.
        let tooth = (0..z_r)
            .min_by_key(|k| {
                let d =
                    gearbox_sim::sensors::window::wrap(ring_tooth_angle_rad(&healthy, *k) - sensor_deg * PI / 180.0);
                (d.abs() * 1e6) as i64
            })
            .unwrap();
        let theta = ring_tooth_angle_rad(&healthy, tooth);
        let tooth_s = format!("faults.c.tooth:={tooth}");
        let mut with = base.clone();
        with.extend_from_slice(&[
            "faults.c.kind:=crack",
            "faults.c.gear:=ring",
            "faults.c.severity:=0.4",
            &tooth_s,
        ]);
        let faulty = config(&with);
        let n = healthy.model.planet_count();
        let (th, tx) = (
            synchronous_average(&record(&healthy, revs), M),
            synchronous_average(&record(&faulty, revs), M),
        );
        // Baseline comparison: the faulted average minus the healthy one.
        let d: Vec<f64> = th.iter().zip(&tx).map(|(h, x)| x - h).collect();
        // Carrier angle (from the tacho mark at 0) at which planet j meets the tooth.
        let pitch = 2.0 * PI / z_r as f64;
        let mut shown = Vec::new();
        for (j, psi) in healthy.model.planet_angles_rad.iter().enumerate() {
            let a = (theta - psi).rem_euclid(2.0 * PI);
            // While the planet meets the tooth (contact ratio 1.6 pitches
            // about `a`) and just after, against the pitches before.
            let at = segment_energy(&d, a - pitch, a + 2.0 * pitch);
            let before = segment_energy(&d, a - 4.0 * pitch, a - pitch);
            // The same measure half a planet spacing on: nothing starts there.
            let b = a + PI / n as f64;
            let elsewhere =
                segment_energy(&d, b - pitch, b + 2.0 * pitch) / segment_energy(&d, b - 4.0 * pitch, b - pitch);
            shown.push(format!(
                "planet {j} at carrier {:.1} deg: {at:.2e} vs {before:.2e} before ({:.0}x; {elsewhere:.2}x half a spacing on)",
                a.to_degrees(),
                at / before
            ));
            assert!(
                at > 10.0 * before && elsewhere < 2.0,
                "{name}: no onset where planet {j} meets ring tooth {tooth} (carrier {:.1} deg): {at:.3e} vs {before:.3e} \
                 before; {elsewhere:.2}x half a spacing on",
                a.to_degrees()
            );
        }
        eprintln!(
            "{name}: ring tooth {tooth} at {:.1} deg, TSA difference (m/s^2)^2: {}",
            theta.to_degrees(),
            shown.join("; ")
        );
    }
}
