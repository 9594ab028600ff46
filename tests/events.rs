//! Issue 9: the exact stepper cannot miss a contact that opens and closes
//! inside one substep. A one-degree-of-freedom oscillator whose apex pokes
//! 0.1% past a stiff stop in the middle of a 100 us substep whose two ends
//! are both clear of it: it touches 14 us before the apex and bounces off
//! 40 us later (half a period of the stop's 12.5 kHz).

use gearbox_sim::integrate::piecewise::{first_dip, Guard, HarmonicForcing, PiecewiseLinear};
use gearbox_sim::integrate::{Dopri5, Dopri5Options, NoHandler, OdeSystem, PiecewiseExact, PiecewiseOptions};
use gearbox_sim::integrate::{Rk4, Stepper};
use std::f64::consts::{PI, TAU};

/// `x'' = -w0^2 x - k_c <x - gap>`: a spring-mass that may hit a stop.
struct Stop {
    w0_sq: f64,
    k_c: f64,
    gap_m: f64,
    forcing: HarmonicForcing,
}

impl Stop {
    fn new(f0_hz: f64, stop_ratio: f64, gap_m: f64) -> Self {
        let w0_sq = (TAU * f0_hz).powi(2);
        Stop {
            w0_sq,
            k_c: stop_ratio * w0_sq,
            gap_m,
            forcing: HarmonicForcing {
                constant: vec![0.0],
                ..Default::default()
            },
        }
    }
}

impl OdeSystem for Stop {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        dy[0] = y[1];
        dy[1] = -self.w0_sq * y[0] - self.k_c * (y[0] - self.gap_m).max(0.0);
    }
}

impl PiecewiseLinear for Stop {
    fn dofs(&self) -> usize {
        1
    }
    fn regime(&self, x: &[f64]) -> Option<u128> {
        self.regime_from_probe(x)
    }
    fn regime_system(&self, key: u128, k: &mut [f64], c: &mut [f64]) {
        let touching = key == 1;
        k[0] = self.w0_sq + if touching { self.k_c } else { 0.0 };
        c[0] = if touching { self.k_c * self.gap_m } else { 0.0 };
    }
    fn inv_mass(&self) -> &[f64] {
        &[1.0]
    }
    fn damping_over_mass(&self) -> &[f64] {
        &[]
    }
    fn forcing(&self) -> &HarmonicForcing {
        &self.forcing
    }
    fn probe(&self) -> &[f64] {
        &[1.0]
    }
    fn probe_rows(&self) -> usize {
        1
    }
    fn regime_from_probe(&self, d: &[f64]) -> Option<u128> {
        Some((d[0] > self.gap_m) as u128)
    }
    fn guards(&self, key: u128, _d: &[f64], out: &mut Vec<Guard>) {
        out.push(Guard::Linear {
            row: 0,
            sign: if key == 1 { 1.0 } else { -1.0 },
            offset_m: self.gap_m,
        });
    }
    fn frequency_bound_rad_per_s(&self) -> f64 {
        (self.w0_sq + self.k_c).sqrt()
    }
}

const F0_HZ: f64 = 500.0;
const AMPLITUDE_M: f64 = 1e-3;
/// Apex at 1.05 ms, the middle of the substep [1.0, 1.1] ms.
const APEX_SECS: f64 = 1.05e-3;

/// A stop 0.1% inside the amplitude (the free motion would be past it for
/// `2 acos(0.999) / w0` = 28.5 us), 625 times stiffer than the spring.
fn system() -> Stop {
    Stop::new(F0_HZ, 625.0, 0.999 * AMPLITUDE_M)
}

fn start() -> [f64; 2] {
    // x = A cos(w0 (t - apex)).
    let w0 = TAU * F0_HZ;
    [
        AMPLITUDE_M * (w0 * APEX_SECS).cos(),
        AMPLITUDE_M * w0 * (w0 * APEX_SECS).sin(),
    ]
}

fn exact(watch_guards: bool, t_end: f64) -> PiecewiseExact {
    let sys = system();
    let y0 = start();
    let fallback = Dopri5::new(
        Dopri5Options {
            rel_tol: 1e-10,
            abs_tol: vec![1e-15, 1e-12],
            initial_step_secs: 1e-6,
            max_step_secs: 1e-4,
            min_step_secs: 1e-14,
        },
        0.0,
        &y0,
    );
    let opts = PiecewiseOptions {
        substep_secs: 1e-4,
        watch_guards,
        ..Default::default()
    };
    let mut sys = sys;
    let mut e = PiecewiseExact::new(&sys, opts, fallback, 0.0, &y0);
    while e.t() < t_end {
        e.step(&mut sys, t_end, &mut NoHandler).unwrap();
    }
    e
}

fn reference(t_end: f64) -> Vec<f64> {
    let mut sys = system();
    let mut rk = Rk4::new(1e-8, 0.0, &start());
    rk.advance_to(&mut sys, t_end, &mut NoHandler).unwrap();
    rk.y().to_vec()
}

#[test]
fn issue9_substep_ends_are_both_clear_of_the_stop() {
    // The premise of the test: a check at substep ends sees nothing.
    let w0 = TAU * F0_HZ;
    for t in [1.0e-3, 1.1e-3] {
        let x = AMPLITUDE_M * (w0 * (t - APEX_SECS)).cos();
        assert!(x < system().gap_m, "x({t}) = {x}");
    }
}

#[test]
fn issue9_contact_inside_one_substep_is_found() {
    let t_end = 2e-3;
    let want = reference(t_end);
    let found = exact(true, t_end);
    let missed = exact(false, t_end);
    let err = |y: &[f64]| (y[0] - want[0]).abs() / AMPLITUDE_M;
    let p = found.piecewise_stats();
    eprintln!(
        "with guards: {} events ({} hidden), error {:.2e} of the amplitude; without: {} events, error {:.2e}",
        p.events_located,
        p.hidden_events,
        err(found.y()),
        missed.piecewise_stats().events_located,
        err(missed.y())
    );
    // Without the guard check the contact is never seen, and the bounce is lost.
    assert_eq!(missed.piecewise_stats().events_located, 0);
    assert!(err(missed.y()) > 1e-3);
    // With it, both the closing and the opening are located and the motion
    // after the bounce agrees with a converged fixed-step solution (events
    // are placed to 100 us / 2^8, which bounds the agreement): 3,000 times
    // closer than without the guards.
    assert_eq!(p.events_located, 2, "{p:?}");
    assert!(p.hidden_events >= 1, "{p:?}");
    assert!(err(found.y()) < 1e-5, "error {:.3e}", err(found.y()));
}

#[test]
fn issue9_guard_check_on_shallower_and_shorter_pokes() {
    // Ever shallower pokes, down to 1e-5 of the amplitude (3 us past the
    // stop): each is found.
    for depth in [1e-2, 1e-3, 1e-4, 1e-5] {
        let w0 = TAU * F0_HZ;
        let gap = (1.0 - depth) * AMPLITUDE_M;
        let (a, b) = (APEX_SECS - 5e-5, APEX_SECS + 5e-5);
        let jet = |t: f64| {
            let ph = w0 * (t - APEX_SECS);
            // g = gap - x (positive while clear), with its rates.
            [
                gap - AMPLITUDE_M * ph.cos(),
                AMPLITUDE_M * w0 * ph.sin(),
                AMPLITUDE_M * w0 * w0 * ph.cos(),
            ]
        };
        let f = first_dip(jet(a), jet(b), b - a, w0, 4.0);
        let f = f.unwrap_or_else(|| panic!("a poke of {depth} of the amplitude was not flagged"));
        assert!(f * (b - a) <= 5e-5, "flagged after the apex: {f}");
    }
}

#[test]
fn issue9_guard_check_clears_a_clean_window() {
    // Far from the stop, nothing is flagged: the check costs no extra steps.
    let w0 = TAU * F0_HZ;
    let jet = |t: f64| {
        let ph = w0 * t;
        [
            2.0 * AMPLITUDE_M - AMPLITUDE_M * ph.cos(),
            AMPLITUDE_M * w0 * ph.sin(),
            AMPLITUDE_M * w0 * w0 * ph.cos(),
        ]
    };
    assert_eq!(first_dip(jet(0.0), jet(1e-4), 1e-4, w0, 4.0), None);
    // A half period in one window, reaching within 2% of zero: flagged.
    let (a, b) = (-0.5 / F0_HZ / 2.0, 0.5 / F0_HZ / 2.0);
    let close = |t: f64| {
        let ph = w0 * t + PI;
        [
            1.02 * AMPLITUDE_M + AMPLITUDE_M * ph.cos(),
            -AMPLITUDE_M * w0 * ph.sin(),
            -AMPLITUDE_M * w0 * w0 * ph.cos(),
        ]
    };
    assert!(first_dip(close(a), close(b), b - a, w0, 4.0).is_some());
}

#[test]
fn issue9_summary_peaks_include_the_level_after_a_stiffness_switch() {
    // Paper example: the summary's maxima come from every integrator step,
    // so they can never be below a force sampled at a tick. Before the fix
    // the planet-1 ring mesh read 520 kN while its tick samples showed
    // 547 kN at t = 2.500 s, a one-to-two-pair switch.
    use gearbox_sim::sim::summary::SummaryAccumulator;
    use gearbox_sim::sim::Simulation;
    use gearbox_sim::telemetry::Sample;
    let cfg = gearbox_sim::config::ConfigSource::default().load().unwrap();
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut acc = SummaryAccumulator::new(sim.model());
    let mut s = Sample::for_model(sim.model());
    let mut sampled = vec![0.0f64; s.meshes.len()];
    for _ in 0..2600 {
        sim.advance_tick(&mut acc).unwrap();
        sim.fill_sample(&mut s);
        for (m, v) in s.meshes.iter().zip(sampled.iter_mut()) {
            *v = v.max(m.drive_n);
        }
    }
    let summary = acc.finish();
    for (m, &v) in summary.meshes.iter().zip(&sampled) {
        eprintln!(
            "planet {} {}: summary max {:.1} kN, tick samples max {:.1} kN",
            m.planet,
            m.gear,
            m.max_drive_force_n / 1e3,
            v / 1e3
        );
        assert!(
            m.max_drive_force_n >= v * (1.0 - 1e-9),
            "planet {} {} summary max {} below a sampled {}",
            m.planet,
            m.gear,
            m.max_drive_force_n,
            v
        );
    }
}

/// Tooth forces at every tick for `secs`, with the integrator of `method`
/// at the embedded defaults (or the tight reference).
fn matrix_forces(overrides: &[&str], method: Option<&str>, secs: f64) -> (Vec<f64>, f64) {
    use gearbox_sim::config::{ConfigSource, IntegratorSettings};
    use gearbox_sim::sim::{NoHandler, Simulation};
    use gearbox_sim::telemetry::Sample;
    let mut all: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    if let Some(m) = method {
        all.push(format!("integrator.method:={m}"));
    }
    let mut cfg = ConfigSource {
        overrides: all,
        ..Default::default()
    }
    .load()
    .unwrap();
    if method.is_none() {
        cfg.integrator = IntegratorSettings::Dopri5 {
            rel_tol: 1e-11,
            abs_tol_m: 1e-15,
            max_step_secs: 1e-4,
        };
    }
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut s = Sample::for_model(sim.model());
    let mut out = Vec::new();
    for _ in 0..(secs * cfg.simulation.tick_rate_hz).round() as usize {
        sim.advance_tick(&mut NoHandler).unwrap();
        sim.fill_sample(&mut s);
        out.extend(s.meshes.iter().flat_map(|m| [m.drive_n, m.back_n]));
    }
    (out, cfg.model.nominal_mesh_load_n())
}

#[test]
fn issue9_defaults_hold_on_rows_of_the_speed_matrix() {
    // A few rows of `cargo bench --bench speed`, on short runs: every
    // family's default within 0.5% RMS of nominal (the issue's bar), and the
    // exact stepper, which the defaults rely on, within 0.05% and 1% at
    // worst (it measures 0.001% on the full matrix; a missed contact event
    // costs whole percents).
    let rows: &[(&str, &[&str], f64)] = &[
        ("4 planets", &["planets.count:=4"], 0.4),
        ("mesh frequency 5x", &["operating.mesh_frequency_hz:=170.0"], 0.4),
        ("unequal spacing", &["planets.angles_deg:=[0.0, 115.0, 245.0]"], 0.4),
        // Parts from a tighter reference after ~0.23 s (rattling).
        ("half torque", &["operating.carrier_torque_n_m:=90000.0"], 0.2),
    ];
    for (name, overrides, secs) in rows {
        let (reference, nominal) = matrix_forces(overrides, None, *secs);
        for method in ["exact", "dopri5", "rk4"] {
            let (f, _) = matrix_forces(overrides, Some(method), *secs);
            let sq: f64 = f.iter().zip(&reference).map(|(a, b)| ((a - b) / nominal).powi(2)).sum();
            let rms = (sq / f.len() as f64).sqrt() * 100.0;
            let max = f
                .iter()
                .zip(&reference)
                .map(|(a, b)| ((a - b) / nominal).abs() * 100.0)
                .fold(0.0, f64::max);
            eprintln!("{name}, {method}: RMS {rms:.4}% max {max:.3}% of nominal");
            assert!(rms < 0.5, "{name}, {method}: RMS {rms}%");
            if method == "exact" {
                assert!(rms < 0.05 && max < 1.0, "{name}, exact: RMS {rms}% max {max}%");
            }
        }
    }
}
