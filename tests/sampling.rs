//! Issue 12: a sampler at CM rates reads the state at its exact sample
//! times. The exact stepper produces the states inside its steps from the
//! exact solution of each window (`PiecewiseExact::set_sampling`);
//! they must equal the states of a run that stops at every sample time.

use gearbox_sim::config::{Config, ConfigSource, IntegratorSettings};
use gearbox_sim::integrate::OdeSystem;
use gearbox_sim::model::GearboxModel;
use gearbox_sim::sim::{Engine, Simulation, StepHandler};

fn config(overrides: &[&str]) -> Config {
    ConfigSource {
        overrides: overrides.iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    }
    .load()
    .expect("embedded config")
}

/// Keeps every sample: time, state and accelerations.
struct Recorder {
    period_secs: f64,
    times: Vec<f64>,
    states: Vec<Vec<f64>>,
    accels: Vec<Vec<f64>>,
    /// Every step end seen, in order (must increase).
    ends: Vec<f64>,
}

impl StepHandler<GearboxModel> for Recorder {
    fn on_step(&mut self, _: &GearboxModel, t_prev: f64, t: f64, _: &[f64]) {
        assert!(t > t_prev, "steps reported in order: {t_prev} then {t}");
        self.ends.push(t);
    }
    fn sample_period_secs(&self) -> Option<f64> {
        Some(self.period_secs)
    }
    fn sample_states(&self) -> bool {
        true
    }
    fn on_sample(&mut self, _: &GearboxModel, t: f64, y: &[f64], a: &[f64]) {
        self.times.push(t);
        self.states.push(y.to_vec());
        self.accels.push(a.to_vec());
    }
}

fn sampled(cfg: &Config, rate_hz: f64, secs: f64) -> (Recorder, Simulation) {
    let mut sim = Simulation::new(cfg).unwrap();
    let mut rec = Recorder {
        period_secs: 1.0 / rate_hz,
        times: Vec::new(),
        states: Vec::new(),
        accels: Vec::new(),
        ends: Vec::new(),
    };
    let ticks = (secs * cfg.simulation.tick_rate_hz).round() as u64;
    for _ in 0..ticks {
        sim.advance_tick(&mut rec).unwrap();
    }
    (rec, sim)
}

/// A reference that stops at every sample time: DOPRI5 at a tight
/// tolerance with one tick per sample.
fn reference(cfg: &Config, rate_hz: f64, secs: f64) -> Vec<Vec<f64>> {
    let mut c = cfg.clone();
    c.simulation.tick_rate_hz = rate_hz;
    c.simulation.publish_rate_hz = rate_hz;
    c.integrator = IntegratorSettings::Dopri5 {
        rel_tol: 1e-11,
        abs_tol_m: 1e-15,
        max_step_secs: 1e-5,
    };
    let mut sim = Simulation::new(&c).unwrap();
    let n = (secs * rate_hz).round() as usize;
    (0..n)
        .map(|_| {
            sim.advance_tick(&mut gearbox_sim::sim::NoHandler).unwrap();
            sim.state().to_vec()
        })
        .collect()
}

#[test]
fn issue12_states_at_51_2_khz_sample_times_match_a_run_that_stops_there() {
    for (name, overrides) in [
        ("paper", &[][..]),
        ("aero", &["aero.enabled:=true"][..]),
        ("planets4", &["planets.count:=4"][..]),
    ] {
        let cfg = config(overrides);
        let (rate, secs) = (51_200.0, 0.05);
        let (rec, sim) = sampled(&cfg, rate, secs);
        // Every sample time, once, in order.
        let expected = (secs * rate).round() as usize;
        assert_eq!(rec.times.len(), expected, "{name}: sample count");
        for (k, t) in rec.times.iter().enumerate() {
            assert!((t - (k + 1) as f64 / rate).abs() < 1e-12, "{name}: sample {k} at {t}");
        }
        assert!(rec.ends.windows(2).all(|w| w[1] > w[0]));
        let Engine::Exact(e) = sim.engine() else {
            panic!("default is exact")
        };
        let st = e.piecewise_stats();
        assert!(
            st.samples > expected as u64 / 2,
            "{name}: most samples come from inside steps: {st:?}"
        );
        // Against the reference, per component, relative to the largest
        // displacement and velocity of the run.
        let r = reference(&cfg, rate, secs);
        let dofs = sim.model().dofs();
        let scale = |rows: std::ops::Range<usize>| {
            r.iter()
                .flat_map(|y| y[rows.clone()].iter())
                .fold(0.0f64, |m, v| m.max(v.abs()))
        };
        let (sx, sv) = (scale(0..dofs), scale(dofs..2 * dofs));
        // Accelerations: the right-hand side at the reference states.
        // (The stiffness of the interval just before each time, as the
        // stepper's window there has it.)
        let mut dy = vec![0.0; 2 * dofs];
        let mut model = sim.model().clone();
        let ra: Vec<Vec<f64>> = r
            .iter()
            .zip(&rec.times)
            .map(|(y, &t)| {
                model.prepare_interval(t - 1e-9, t);
                model.rhs(t, y, &mut dy);
                dy[dofs..].to_vec()
            })
            .collect();
        let sa = ra.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut worst = (0.0f64, 0.0f64, 0.0f64);
        for ((a, b), (aa, ba)) in rec.states.iter().zip(&r).zip(rec.accels.iter().zip(&ra)) {
            for i in 0..dofs {
                worst.0 = worst.0.max((a[i] - b[i]).abs() / sx);
                worst.1 = worst.1.max((a[dofs + i] - b[dofs + i]).abs() / sv);
                worst.2 = worst.2.max((aa[i] - ba[i]).abs() / sa);
            }
        }
        eprintln!(
            "{name}: worst sample error {:.2e} (x), {:.2e} (v), {:.2e} (a) of the largest",
            worst.0, worst.1, worst.2
        );
        assert!(worst.0 < 1e-6 && worst.1 < 1e-5 && worst.2 < 1e-4, "{name}: {worst:?}");
    }
}

#[test]
fn issue12_sampling_leaves_the_trajectory_unchanged() {
    // The samples come from side propagations: the tick states with and
    // without a sampler agree (up to the substep rounded to the period).
    let cfg = config(&[]);
    let (_, with) = sampled(&cfg, 50_000.0, 0.2);
    let mut without = Simulation::new(&cfg).unwrap();
    for _ in 0..200 {
        without.advance_tick(&mut gearbox_sim::sim::NoHandler).unwrap();
    }
    let dofs = with.model().dofs();
    let scale = without.state()[..dofs].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (a, b) in with.state()[..dofs].iter().zip(&without.state()[..dofs]) {
        assert!((a - b).abs() < 1e-7 * scale, "{a} vs {b}");
    }
}

/// Keeps every sample's outputs only (the exact stepper then propagates
/// the outputs alone).
struct OutputRecorder {
    period_secs: f64,
    times: Vec<f64>,
    outputs: Vec<Vec<f64>>,
}

impl StepHandler<GearboxModel> for OutputRecorder {
    fn on_step(&mut self, _: &GearboxModel, _: f64, _: f64, _: &[f64]) {}
    fn sample_period_secs(&self) -> Option<f64> {
        Some(self.period_secs)
    }
    fn on_outputs(&mut self, _: &GearboxModel, t: f64, o: &[f64]) {
        self.times.push(t);
        self.outputs.push(o.to_vec());
    }
}

#[test]
fn issue12_propagated_outputs_equal_the_outputs_of_the_sampled_states() {
    // The output propagators `C exp(A j p)` give what the state sampler's
    // states give through the outputs' definition, at 51.2 kHz and at a
    // period that does not divide the substep (off-grid windows), with a
    // tooth crack and gravity (harmonic forcing) on.
    for (name, rate, overrides) in [
        ("paper", 51_200.0, &[][..]),
        ("planets4", 51_200.0, &["planets.count:=4"][..]),
        (
            "crack, 3 kHz",
            3_000.0,
            &[
                "faults.c.kind:=crack",
                "faults.c.gear:=sun",
                "faults.c.tooth:=0",
                "faults.c.severity:=0.4",
            ][..],
        ),
        ("aero, 2 kHz", 2_000.0, &["aero.enabled:=true"][..]),
    ] {
        let cfg = config(overrides);
        let secs = 0.05;
        let (rec, states_sim) = sampled(&cfg, rate, secs);
        let mut sim = Simulation::new(&cfg).unwrap();
        let mut out = OutputRecorder {
            period_secs: 1.0 / rate,
            times: Vec::new(),
            outputs: Vec::new(),
        };
        for _ in 0..(secs * cfg.simulation.tick_rate_hz).round() as u64 {
            sim.advance_tick(&mut out).unwrap();
        }
        assert_eq!(out.times, rec.times, "{name}: the same sample times");
        let model = states_sim.model();
        let mut o = vec![0.0; model.output_count()];
        let mut scale = vec![0.0f64; o.len()];
        let mut worst = vec![0.0f64; o.len()];
        let mut model = model.clone();
        for ((y, a), (&t, got)) in rec
            .states
            .iter()
            .zip(&rec.accels)
            .zip(out.times.iter().zip(&out.outputs))
        {
            // The stiffness of the interval just before `t`, as the window there has it.
            model.prepare_interval(t - 1e-9, t);
            model.outputs_from_state(y, a, &mut o);
            for i in 0..o.len() {
                scale[i] = scale[i].max(o[i].abs());
                worst[i] = worst[i].max((got[i] - o[i]).abs());
            }
        }
        let rel: Vec<f64> = worst.iter().zip(&scale).map(|(w, s)| w / s.max(1e-300)).collect();
        eprintln!(
            "{name}: outputs off by {:.1e} of their largest (worst)",
            rel.iter().fold(0.0f64, |m, v| m.max(*v))
        );
        for (i, r) in rel.iter().enumerate() {
            assert!(scale[i] > 0.0, "{name}: output {i} is never zero throughout");
            assert!(*r < 1e-7, "{name}: output {i} off by {r:e} of its largest");
        }
    }
}
