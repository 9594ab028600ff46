//! Issue 12, sensors: exact sample times, values equal to the state at
//! those times, seeded noise, saturation and quantisation, tacho pulses on
//! the carrier angle law, planet-pass modulation as McFadden & Smith
//! predict it, and the new topics in bags read by the Python mcap readers.

mod common;
use gearbox_sim::config::Config;
use gearbox_sim::integrate::OdeSystem;
use gearbox_sim::model::GearboxModel;
use gearbox_sim::ros::wire::{SensorMessages, Time};
use gearbox_sim::sensors::Sensors;
use gearbox_sim::sim::{NoHandler, Simulation, StepHandler};
use rustfft::num_complex::Complex;
use std::f64::consts::{PI, TAU};

/// The paper example with one sensor section given as `-p` overrides
/// (`key:=value` under `sensors.`), at `rate_hz`.
fn config(rate_hz: f64, sensors: &[&str], more: &[&str]) -> Config {
    let mut o = vec![
        format!("simulation.vibration_sample_rate_hz:={rate_hz}"),
        format!("sensors.sample_rate_hz:={rate_hz}"),
    ];
    o.extend(sensors.iter().map(|s| format!("sensors.{s}")));
    o.extend(more.iter().map(|s| s.to_string()));
    common::config_with(&o.iter().map(String::as_str).collect::<Vec<_>>())
}

/// Records the time of every step end at which the sensors took a sample.
struct Spy {
    sensors: Sensors,
    times: Vec<f64>,
}

impl StepHandler<GearboxModel> for Spy {
    fn on_step(&mut self, model: &GearboxModel, t_prev: f64, t: f64, y: &[f64]) {
        self.sensors.on_step(model, t_prev, t, y);
    }
    fn sample_period_secs(&self) -> Option<f64> {
        self.sensors.sample_period_secs()
    }
    fn on_outputs(&mut self, model: &GearboxModel, t: f64, o: &[f64]) {
        let before = self.sensors.batch().samples();
        self.sensors.on_outputs(model, t, o);
        if self.sensors.batch().samples() > before {
            self.times.push(t);
        }
    }
}

/// Every channel's samples over `ticks` ticks (one batch per tick), and the
/// index of the first sample; asserts the batches join without a gap.
fn run_channels(cfg: &Config, ticks: u64) -> (Vec<Vec<f64>>, u64) {
    let mut sim = Simulation::new(cfg).unwrap();
    let mut s = Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs());
    let mut out = vec![Vec::new(); s.channels()];
    let mut first = None;
    let mut next = None;
    for _ in 0..ticks {
        sim.advance_tick(&mut s).unwrap();
        let b = s.batch();
        if b.samples() > 0 {
            assert_eq!(
                next.unwrap_or(b.first_sample_index),
                b.first_sample_index,
                "batches join"
            );
            first.get_or_insert(b.first_sample_index);
            next = Some(b.first_sample_index + b.samples() as u64);
            for (c, o) in out.iter_mut().enumerate() {
                o.extend(b.channel(c));
            }
        }
        s.clear();
    }
    assert_eq!(s.take_overflow(), 0);
    (out, first.unwrap())
}

#[test]
fn samples_land_on_their_exact_times_at_51k2() {
    let rate = 51_200.0;
    let cfg = config(rate, &["accelerometers.top.angle_deg:=90.0"], &[]);
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut spy = Spy {
        sensors: Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs()),
        times: Vec::new(),
    };
    let mut msgs = SensorMessages::new(&cfg.sensors, cfg.model.carrier_speed_rad_per_s());
    let mut expected_next = 1u64;
    let ticks = 25u64;
    for tick in 1..=ticks {
        spy.times.clear();
        sim.advance_tick(&mut spy).unwrap();
        let b = spy.sensors.batch();
        // Samples k with k / rate in ((tick - 1) ms, tick ms]: 51 or 52 per tick.
        let last = (tick as f64 * rate / 1000.0 + 1e-9).floor() as u64;
        assert_eq!(b.first_sample_index, expected_next, "tick {tick}");
        assert_eq!(b.samples() as u64, last + 1 - expected_next, "tick {tick}");
        assert_eq!(b.data.len(), b.samples(), "one channel");
        for (i, &t) in spy.times.iter().enumerate() {
            let due = (expected_next + i as u64) as f64 / rate;
            assert!((t - due).abs() <= 1e-12, "tick {tick}: sample {i} at {t}, due {due}");
        }
        msgs.fill(sim.t_secs(), sim.model().carrier_angle_rad(sim.t_secs()), b);
        let a = msgs.accelerometers.as_ref().unwrap();
        assert_eq!(a.header.stamp, Time::from_secs(expected_next as f64 / rate));
        assert_eq!(a.first_sample_index, expected_next);
        assert_eq!(a.channel_names, ["top_m_per_s2"]);
        assert_eq!(a.header.frame_id, "gearbox_housing");
        expected_next = last + 1;
        spy.sensors.clear();
    }
    assert_eq!(expected_next - 1, (ticks as f64 * 51.2) as u64, "1280 samples in 25 ms");
}

#[test]
fn sample_values_equal_the_state_evaluated_at_their_time() {
    // Run A: 1 kHz ticks, the sampler lands steps on every 1/51200 s.
    // Run B: ticks at the sample rate itself, no handler; the same sampler
    // is then fed each tick's state through its per-sample entry point.
    let rate = 51_200.0;
    let sensors = [
        "accelerometers.top.angle_deg:=90.0",
        "accelerometers.side.angle_deg:=0.0",
        "accelerometers.side.direction:=tangential",
    ];
    let a_cfg = config(rate, &sensors, &[]);
    let (a, first) = run_channels(&a_cfg, 20);
    assert_eq!(first, 1);
    let b_cfg = config(
        rate,
        &sensors,
        &[
            "simulation.tick_rate_hz:=51200.0",
            "simulation.publish_rate_hz:=51200.0",
            // The reference: tight DOPRI5, stopping at every sample time.
            "integrator.method:=dopri5",
            "integrator.rel_tol:=1e-11",
            "integrator.abs_tol_m:=1e-15",
        ],
    );
    let mut sim = Simulation::new(&b_cfg).unwrap();
    let mut s = Sensors::new(&b_cfg.sensors, sim.model(), 1.0);
    let n = a[0].len();
    let dofs = sim.model().dofs();
    let mut dy = vec![0.0; 2 * dofs];
    let mut o = vec![0.0; sim.model().output_count()];
    for k in 1..=n as u64 {
        sim.advance_tick(&mut NoHandler).unwrap();
        assert!((sim.t_secs() - k as f64 / rate).abs() < 1e-15);
        // Accelerations from the right-hand side (the interval just ended).
        sim.model().rhs(sim.t_secs(), sim.state(), &mut dy);
        sim.model().outputs_from_state(sim.state(), &dy[dofs..], &mut o);
        s.sample(sim.model(), k, sim.t_secs(), &o);
    }
    for (c, ch) in a.iter().enumerate() {
        let b: Vec<f64> = s.batch().channel(c).collect();
        assert_eq!(b.len(), ch.len());
        let rms = (ch.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        assert!(rms > 1e-3, "channel {c} carries a signal ({rms} m/s^2)");
        let worst = ch.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        eprintln!("channel {c}: {:.2e} of the rms off", worst / rms);
        // The exact stepper's own level at these rates (its sub-level
        // remainders are 4th-order Taylor steps): about 1e-5 of the RMS.
        assert!(worst <= 2e-5 * rms, "channel {c}: {worst:e} m/s^2 off (rms {rms:e})");
    }
}

#[test]
fn the_rigid_body_term_is_the_rings_fixed_frame_acceleration() {
    // Paths off: a radial sensor at angle a reads (a_x, a_y) . (cos a, sin a)
    // of the `vibration` (ring) channels, which come from the frame change.
    let cfg = config(
        10_000.0,
        &[
            "accelerometers.s.angle_deg:=30.0",
            "accelerometers.s.ring_path_gain_m_per_s2_per_n:=0.0",
            "accelerometers.s.sun_path_gain_m_per_s2_per_n:=0.0",
        ],
        &[],
    );
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut s = Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs());
    for _ in 0..50 {
        sim.advance_tick(&mut s).unwrap();
        let b = s.batch();
        for (k, v) in b.channel(0).enumerate() {
            let (sa, ca) = (30f64.to_radians()).sin_cos();
            let want = b.ring_x_m_per_s2[k] * ca + b.ring_y_m_per_s2[k] * sa;
            assert!((v - want).abs() <= 1e-12 * (1.0 + want.abs()), "{v} vs {want}");
        }
        s.clear();
    }
}

#[test]
fn noise_is_reproducible_per_seed_and_has_its_rms() {
    let with = |seed: u32, rms: f64| {
        let cfg = config(
            10_000.0,
            &[
                "accelerometers.a.angle_deg:=90.0",
                &format!("accelerometers.a.noise_rms_m_per_s2:={rms}"),
                "accelerometers.b.angle_deg:=0.0",
                &format!("accelerometers.b.noise_rms_m_per_s2:={rms}"),
                &format!("noise_seed:={seed}"),
            ],
            &[],
        );
        run_channels(&cfg, 40).0
    };
    let clean = with(1, 0.0);
    let a = with(1, 0.5);
    assert_eq!(a, with(1, 0.5), "same seed, same samples");
    let b = with(2, 0.5);
    assert_ne!(a[0], b[0], "another seed, other noise");
    assert_ne!(a[0], a[1], "each channel its own stream");
    for (noisy, clean) in a.iter().zip(&clean) {
        let d: Vec<f64> = noisy.iter().zip(clean).map(|(x, y)| x - y).collect();
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let std = (d.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
        // 400 samples: the standard deviation's own spread is about 3.5%.
        assert!((std - 0.5).abs() < 0.06, "noise std {std}");
        assert!(mean.abs() < 0.1, "noise mean {mean}");
    }
}

#[test]
fn saturation_sensitivity_and_quantisation() {
    let base = ["accelerometers.a.angle_deg:=90.0"];
    let (ideal, _) = run_channels(&config(10_000.0, &base, &[]), 30);
    let peak = ideal[0].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.0);
    let range = 0.3 * peak;
    let sens = 0.0102;
    let bits = 8;
    let fs = 1.2 * range * sens;
    let cfg = config(
        10_000.0,
        &[
            base[0],
            &format!("accelerometers.a.range_m_per_s2:={range}"),
            &format!("accelerometers.a.sensitivity_v_per_m_per_s2:={sens}"),
            &format!("accelerometers.a.adc_bits:={bits}"),
            &format!("accelerometers.a.adc_full_scale:={fs}"),
        ],
        &[],
    );
    assert_eq!(cfg.sensors.channel_names(), ["a_v"], "volts after a sensitivity");
    let (out, _) = run_channels(&cfg, 30);
    let step = fs / 128.0;
    let mut clipped = 0;
    for (v, a) in out[0].iter().zip(&ideal[0]) {
        let code = v / step;
        assert!(
            (code - code.round()).abs() < 1e-9,
            "{v} V is not a multiple of the {step} V step"
        );
        let analogue = a.clamp(-range, range) * sens;
        assert!((v - analogue).abs() <= 0.5 * step + 1e-15, "{v} V vs {analogue} V");
        if a.abs() > range {
            clipped += 1;
            assert!((v.abs() - (range * sens)).abs() <= 0.5 * step + 1e-15);
        }
    }
    assert!(clipped > 0, "the range was exceeded somewhere");
}

#[test]
fn tacho_pulses_fall_where_the_carrier_angle_law_puts_them() {
    let phi0 = 350.0f64.to_radians();
    let mark = 20.0f64.to_radians();
    let cfg = config(
        1000.0,
        &["tacho.carrier_mark_deg:=20.0", "tacho.sun_pulses:=true"],
        &["operating.initial_carrier_angle_deg:=350.0"],
    );
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut s = Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs());
    let mut msgs = SensorMessages::new(&cfg.sensors, cfg.model.carrier_speed_rad_per_s());
    let (mut carrier, mut sun) = (Vec::new(), Vec::new());
    for _ in 0..1500 {
        sim.advance_tick(&mut s).unwrap();
        msgs.fill(sim.t_secs(), sim.model().carrier_angle_rad(sim.t_secs()), s.batch());
        let m = msgs.tacho.as_ref().unwrap();
        carrier.extend_from_slice(&m.carrier_pulse_times_s);
        sun.extend_from_slice(&m.sun_pulse_times_s);
        for &t in &m.carrier_pulse_times_s {
            assert!(
                t > sim.t_secs() - sim.tick_secs() && t <= sim.t_secs(),
                "a pulse in its own tick"
            );
        }
        let want = (phi0 + PI * sim.t_secs()).rem_euclid(TAU);
        assert!((m.carrier_angle_rad - want).abs() < 1e-12);
        assert!(m.carrier_angle_rad >= 0.0 && m.carrier_angle_rad < TAU);
        assert_eq!(m.carrier_revolutions, carrier.len() as u64);
        s.clear();
    }
    // W_c = 2 pi 34 / 68 = pi rad/s: the mark is passed 30 deg after the
    // start, then every 2 s; 1.5 s holds one pulse, at 1/6 s.
    assert_eq!(carrier.len(), 1);
    let w = cfg.model.carrier_speed_rad_per_s();
    assert!((w - PI).abs() < 1e-15);
    let t1 = (mark + TAU - phi0) / w;
    assert!((carrier[0] - t1).abs() < 1e-12, "{} vs {t1}", carrier[0]);
    assert!((sim.model().carrier_angle_rad(carrier[0]) - (mark + TAU)).abs() < 1e-12);
    // The sun, fixed ring: 1 + 68/16 = 5.25 times the carrier, mark at
    // phi = 0: pulses where 5.25 phi(t) = 2 pi k.
    let r = 5.25;
    let want: Vec<f64> = (1..)
        .map(|k| (TAU * k as f64 / r - phi0) / w)
        .filter(|&t| t > 0.0)
        .take_while(|&t| t <= 1.5 + 1e-12)
        .collect();
    assert_eq!(want.len(), 4);
    assert_eq!(sun.len(), want.len());
    for (a, b) in sun.iter().zip(&want) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

/// Complex amplitude of every bin of `x` (plain FFT, scaled by 1 / n).
fn spectrum(x: &[f64]) -> Vec<Complex<f64>> {
    let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v, 0.0)).collect();
    rustfft::FftPlanner::new().plan_fft_forward(buf.len()).process(&mut buf);
    let n = x.len() as f64;
    buf.iter().map(|c| c / n).collect()
}

/// Each channel's spectrum over 4 s (two carrier revolutions: every line
/// on a bin, 0.25 Hz apart) after 3 s to settle (the start from the
/// mean-stiffness static state rings the 42 Hz modes: 2% damping leaves
/// 1e-7 of it after 3 s).
fn spectra(cfg: &Config) -> Vec<Vec<Complex<f64>>> {
    let rate = cfg.sensors.sample_rate_hz as usize;
    let (ch, first) = run_channels(cfg, 7000);
    assert_eq!(first, 1);
    ch.iter().map(|c| spectrum(&c[3 * rate - 1..7 * rate - 1])).collect()
}

fn show(lines: &[Complex<f64>]) -> String {
    lines
        .iter()
        .map(|c| format!("{:.3e}", c.norm()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Lines `k f_m + n f_c`, `n` in -4..=4, of each spectrum.
fn sidebands(cfg: &Config, spectra: &[Vec<Complex<f64>>], k: usize) -> Vec<Vec<Complex<f64>>> {
    let fm = cfg.model.mesh_frequency_hz;
    let fc = cfg.model.carrier_speed_rad_per_s() / TAU;
    spectra
        .iter()
        .map(|s| {
            (-4..=4i32)
                .map(|n| {
                    let bin = (k as f64 * fm + n as f64 * fc) * 4.0;
                    assert!((bin - bin.round()).abs() < 1e-9);
                    s[bin.round() as usize]
                })
                .collect()
        })
        .collect()
}

/// McFadden & Smith (1985): with N equally spaced planets the sideband
/// `k f_m + n f_c` survives the sum over planets only when
/// `(k Z_r + n) mod N = 0`.
fn allowed(k: i32, n: i32, planets: i32) -> bool {
    (k * 68 + n).rem_euclid(planets) == 0
}

fn path_sensor(name: &str, angle: f64) -> Vec<String> {
    vec![
        format!("accelerometers.{name}.angle_deg:={angle}"),
        format!("accelerometers.{name}.rigid_body_gain:=0.0"),
        format!("accelerometers.{name}.window_width_deg:=120.0"),
    ]
}

fn planet_pass_config(planets: u32, gravity: bool, angles: &[f64]) -> Config {
    let sensors: Vec<String> = angles
        .iter()
        .enumerate()
        .flat_map(|(i, a)| path_sensor(&format!("s{i}"), *a))
        .collect();
    // 12288 Hz = 24576 carrier orders, a multiple of 12: aliases of the
    // broadband stiffness-switch jumps (anti-alias filter off) fold onto
    // carrier orders of the same class mod 3 and mod 4, so they obey the
    // planet-count rule too.
    config(
        12_288.0,
        &sensors.iter().map(String::as_str).collect::<Vec<_>>(),
        &[
            &format!("planets.count:={planets}"),
            &format!("gravity_enabled:={gravity}"),
        ],
    )
}

#[test]
fn planet_pass_sidebands_follow_mcfadden_smith_for_3_and_4_planets() {
    for planets in [3, 4] {
        let cfg = planet_pass_config(planets, false, &[90.0]);
        let spectra = spectra(&cfg);
        // Near f_m the mesh force barely fluctuates (quasi-static: the
        // torque sets it) and aliases are as large: only the rule is
        // checked there. k = 31 (1054 Hz) sits among the 1-1.1 kHz modes.
        for k in [1, 2, 31] {
            let lines = &sidebands(&cfg, &spectra, k)[0];
            let mag: Vec<f64> = lines.iter().map(|c| c.norm()).collect();
            let order = |i: usize| i as i32 - 4;
            let (allowed_power, other_power) = mag.iter().enumerate().fold((0.0, 0.0), |(a, o), (i, m)| {
                if allowed(k as i32, order(i), planets as i32) {
                    (a + m * m, o)
                } else {
                    (a, o + m * m)
                }
            });
            let dominant = order(mag.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0);
            eprintln!(
                "N = {planets}, k = {k}: |X(k f_m + n f_c)|, n = -4..4: {}; dominant n = {dominant}",
                show(lines)
            );
            assert!(
                other_power < 1e-4 * allowed_power,
                "N = {planets}, k = {k}: orders the planets should cancel carry {:.2e} of the power",
                other_power / allowed_power
            );
            // The dominant sideband: the allowed order nearest the mesh
            // harmonic (k = 31: 31 x 68 = 2108 = 3 x 702 + 2, 4 x 527).
            if k == 31 {
                let want = if planets == 3 { 1 } else { 0 };
                assert_eq!(dominant, want, "N = {planets}, k = {k}");
            }
        }
    }
}

#[test]
fn planet_pass_pattern_against_the_sensor_angle() {
    // Without gravity the rule holds wherever the sensor is.
    let d = 60.0f64;
    let cfg = planet_pass_config(3, false, &[90.0, 90.0 + d]);
    let spectra_sym = spectra(&cfg);
    for k in [1usize, 31] {
        for (s, lines) in sidebands(&cfg, &spectra_sym, k).iter().enumerate() {
            let (mut ok, mut other) = (0.0, 0.0);
            for (i, c) in lines.iter().enumerate() {
                if allowed(k as i32, i as i32 - 4, 3) {
                    ok += c.norm_sqr();
                } else {
                    other += c.norm_sqr();
                }
            }
            assert!(other < 1e-4 * ok, "sensor {s}, k = {k}: {:.2e}", other / ok);
        }
    }
    // Gravity loads the planets by where they are in the fixed frame, so
    // a sensor at the top hears other planet loads than one at the side.
    let cfg = planet_pass_config(3, true, &[90.0, 90.0 + d]);
    let lines = sidebands(&cfg, &spectra(&cfg), 31);
    let mag = |c: &Vec<Complex<f64>>| c.iter().map(|x| x.norm()).collect::<Vec<_>>();
    let (a, b) = (mag(&lines[0]), mag(&lines[1]));
    let diff = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let top = a.iter().cloned().fold(0.0, f64::max);
    eprintln!(
        "gravity: |X| at 90 deg {}, at 150 deg {}",
        show(&lines[0]),
        show(&lines[1])
    );
    assert!(diff > 0.02 * top, "the sideband pattern changes with the sensor angle");
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-sensors-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn simulate_records_the_sensor_topics_and_python_decodes_them() {
    let dir = tmp("bag");
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_configs/sensors_example.yaml");
    let out = common::bin()
        .args(["simulate", "--duration", "0.6", "--no-sync", "--output"])
        .arg(&dir)
        .args(["--ros-args", "--params-file", example])
        .args(["-p", "operating.initial_carrier_angle_deg:=300.0"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/sensors_decode.py");
    let py = std::process::Command::new(common::test_python())
        .arg(script)
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "sensors_decode.py (mcap, mcap-ros2-support, rosbags from the test venv):\n{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    // The same run in process: the Python reader must see exactly these values.
    let cfg = gearbox_sim::config::ConfigSource {
        params_files: vec![example.into()],
        overrides: vec!["operating.initial_carrier_angle_deg:=300.0".into()],
        ..Default::default()
    }
    .load()
    .unwrap();
    assert_eq!(cfg.sensors.sample_rate_hz, 51_200.0);
    let (channels, _) = run_channels(&cfg, 600);
    let a = &got["accelerometers"];
    assert_eq!(a["messages"], 600, "a batch per tick");
    assert_eq!(a["channel_names"], serde_json::json!(["side_m_per_s2", "top_v"]));
    assert_eq!(a["first_sample_index"], 1);
    assert_eq!(a["contiguous"], true, "first_sample_index runs on without a gap");
    let decoded: Vec<Vec<f64>> = serde_json::from_value(a["channels"].clone()).unwrap();
    assert_eq!(decoded.len(), channels.len());
    for (c, (d, want)) in decoded.iter().zip(&channels).enumerate() {
        assert_eq!(d.len(), want.len(), "channel {c}");
        // The binary and this test compile the evaluation separately: a
        // last-bit difference may flip a 24-bit ADC code (0.6 uV).
        if let Some(k) = (0..d.len()).find(|&k| (d[k] - want[k]).abs() > 1e-6) {
            panic!(
                "channel {c}, sample {k}: decoded {:?}, in process {:?}",
                &d[k..k + 3],
                &want[k..k + 3]
            );
        }
    }
    assert_eq!(channels[0].len(), 30_720, "0.6 s at 51.2 kHz");
    let t = &got["tacho"];
    assert_eq!(t["messages"], 600);
    // phi = 300 deg + 180 deg/s t passes 360 deg at t = 1/3 s.
    let pulses: Vec<f64> = serde_json::from_value(t["carrier_pulse_times_s"].clone()).unwrap();
    assert_eq!(pulses.len(), 1);
    assert!((pulses[0] - 1.0 / 3.0).abs() < 1e-12, "{pulses:?}");
    let sun: Vec<f64> = serde_json::from_value(t["sun_pulse_times_s"].clone()).unwrap();
    let phi0 = 300f64.to_radians();
    let want: Vec<f64> = (1..)
        .map(|k| (TAU * k as f64 / 5.25 - phi0) / PI)
        .filter(|&t| t > 0.0)
        .take_while(|&t| t <= 0.6)
        .collect();
    assert!(!want.is_empty());
    assert_eq!(sun.len(), want.len());
    for (a, b) in sun.iter().zip(&want) {
        assert!((a - b).abs() < 1e-12);
    }
    assert_eq!(got["vibration_messages"], 600);
    let rosbags = &got["rosbags_per_topic"];
    assert_eq!(
        rosbags["/gearbox/accelerometers"], 600,
        "rosbags reads them with the bag's types"
    );
    assert_eq!(rosbags["/gearbox/tacho"], 600);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn default_config_keeps_the_single_ring_accelerometer() {
    let cfg = common::config_with(&[]);
    assert_eq!(cfg.sensors.sample_rate_hz, 10_000.0);
    assert!(cfg.sensors.accelerometers.is_empty() && cfg.sensors.tacho.is_none());
    let m = SensorMessages::new(&cfg.sensors, 1.0);
    assert!(
        m.accelerometers.is_none() && m.tacho.is_none(),
        "no new topics unless configured"
    );
    // The old key still sets the rate.
    let cfg = common::config_with(&["simulation.vibration_sample_rate_hz:=20000.0"]);
    assert_eq!(cfg.sensors.sample_rate_hz, 20_000.0);
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut s = Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs());
    sim.advance_tick(&mut s).unwrap();
    assert_eq!(s.batch().samples(), 20);
}

#[test]
fn issue12_batched_sampling_equals_sample_by_sample() {
    // The sensors take the exact stepper's samples a window at a time, the
    // carrier angle and the Hann phases turned by tables from each window's
    // first sample; sample by sample (the `Spy`) they are computed afresh.
    // Both must agree to rounding, on Hann and Gaussian windows, radial and
    // tangential, across a planet's wrap at +-pi under a full-turn window,
    // and as a planet enters a narrow window.
    let probe = config(51_200.0, &[], &[]);
    let sim = Simulation::new(&probe).unwrap();
    let w = sim.model().params().carrier_speed_rad_per_s();
    let psi0 = sim.model().params().planet_angles_rad[0];
    // Planet 0 passes the sensor's back (d = pi) 10 ms into the run.
    let wrap_deg = (psi0 - PI + 0.01 * w).to_degrees();
    let wrap_angle = format!("accelerometers.wrap.angle_deg:={wrap_deg}");
    // And enters a 30-degree window (d = -15 deg) at 10 ms.
    let edge_deg = (psi0 + 0.01 * w).to_degrees() + 15.0;
    let edge_angle = format!("accelerometers.narrow.angle_deg:={edge_deg}");
    let sensors = [
        "accelerometers.top.angle_deg:=90.0",
        "accelerometers.side.angle_deg:=10.0",
        "accelerometers.side.direction:=tangential",
        "accelerometers.side.window:=gaussian",
        wrap_angle.as_str(),
        "accelerometers.wrap.window_width_deg:=360.0",
        edge_angle.as_str(),
        "accelerometers.narrow.window_width_deg:=30.0",
    ];
    let cfg = config(51_200.0, &sensors, &[]);
    let ticks = 20;
    let (batched, first) = run_channels(&cfg, ticks);
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut spy = Spy {
        sensors: Sensors::new(&cfg.sensors, sim.model(), 1.0),
        times: Vec::new(),
    };
    for _ in 0..ticks {
        sim.advance_tick(&mut spy).unwrap();
    }
    assert_eq!(first, 1);
    for (c, ch) in batched.iter().enumerate() {
        let one: Vec<f64> = spy.sensors.batch().channel(c).collect();
        assert_eq!(one.len(), ch.len(), "channel {c}: as many samples");
        let scale = ch.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = ch.iter().zip(&one).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        eprintln!("channel {c}: batched off by {:.1e} of its largest", worst / scale);
        assert!(
            scale > 0.0 && worst <= 1e-12 * scale,
            "channel {c}: {worst:e} off (largest {scale:e})"
        );
    }
}

#[test]
fn issue12_planet_path_outputs_give_the_signal_of_every_mesh_force() {
    use gearbox_sim::model::outputs::OutputSet;
    // Accelerometers that weigh the paths alike read one path force per
    // planet (fewer rows for the exact stepper); a second sensor with other
    // gains makes the model give every mesh force. Sensor `a` must read the
    // same either way, to rounding, radial and tangential.
    for direction in ["radial", "tangential"] {
        let own = [
            "accelerometers.a.angle_deg:=90.0".to_string(),
            format!("accelerometers.a.direction:={direction}"),
        ];
        let other = [
            "accelerometers.b.angle_deg:=200.0",
            "accelerometers.b.sun_path_gain_m_per_s2_per_n:=3.0e-5",
        ];
        let alone: Vec<&str> = own.iter().map(String::as_str).collect();
        let both: Vec<&str> = alone.iter().copied().chain(other).collect();
        let (paths_cfg, meshes_cfg) = (config(51_200.0, &alone, &[]), config(51_200.0, &both, &[]));
        assert!(
            matches!(paths_cfg.sensors.output_set(), OutputSet::PlanetPaths { gains: Some(_), ring_u } if ring_u == (direction == "tangential"))
        );
        assert_eq!(meshes_cfg.sensors.output_set(), OutputSet::Meshes);
        let (p, _) = run_channels(&paths_cfg, 100);
        let (m, _) = run_channels(&meshes_cfg, 100);
        assert_eq!((p.len(), m.len()), (1, 2));
        let scale = m[0].iter().fold(0.0f64, |x, v| x.max(v.abs()));
        let worst = m[0].iter().zip(&p[0]).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        eprintln!("{direction}: planet paths off by {:.1e} of the largest", worst / scale);
        assert!(
            scale > 0.0 && m[0].len() == p[0].len() && worst <= 1e-11 * scale,
            "{direction}: {worst:e} off (largest {scale:e})"
        );
    }
}
