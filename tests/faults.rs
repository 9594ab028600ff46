//! Issue 12: faults in the model. Tooth-index kinematics against the gear
//! ratios, crack and spall as located stiffness switches, distributed
//! faults at their onset, validation that refuses and changes nothing.

mod common;
use gearbox_sim::config::{Config, IntegratorSettings};
use gearbox_sim::integrate::OdeSystem;
use gearbox_sim::model::statics::{self, StaticOptions};
use gearbox_sim::model::{
    BearingForce, Fault, FaultError, FaultKind, GearRef, GearboxModel, MeshForce, MeshRef, StiffnessMode,
};
use gearbox_sim::sim::{NoHandler, Simulation};
use gearbox_sim::telemetry::Sample;

fn fault(name: &str, kind: FaultKind, severity: f64, onset_secs: f64) -> Fault {
    Fault {
        name: name.into(),
        kind,
        severity,
        onset_secs,
    }
}

fn crack(gear: GearRef, tooth: usize, severity: f64, onset_secs: f64) -> Fault {
    fault("crack", FaultKind::Crack { gear, tooth }, severity, onset_secs)
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// Runs `ticks` ticks; every tick's tooth forces, and the final state.
fn run(cfg: &Config, faults: &[Fault], ticks: usize) -> (Vec<f64>, Vec<f64>, Simulation) {
    let mut cfg = cfg.clone();
    cfg.faults = faults.to_vec();
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut s = Sample::for_model(sim.model());
    let mut forces = Vec::new();
    for _ in 0..ticks {
        sim.advance_tick(&mut NoHandler).unwrap();
        sim.fill_sample(&mut s);
        forces.extend(s.meshes.iter().flat_map(|m| [m.drive_n, m.back_n]));
    }
    let y = sim.state().to_vec();
    (forces, y, sim)
}

#[test]
fn faults_without_effect_are_bit_identical_for_every_integrator() {
    let none = [
        crack(GearRef::Sun, 3, 0.0, 0.0),
        fault(
            "planet crack later",
            FaultKind::Crack {
                gear: GearRef::Planet(1),
                tooth: 7,
            },
            0.0,
            0.1,
        ),
        fault(
            "flat spall",
            FaultKind::Spall {
                gear: GearRef::Ring,
                tooth: 11,
                depth_m: 0.0,
                length_fraction: 0.5,
            },
            0.0,
            0.2,
        ),
    ];
    for method in ["exact", "dopri5", "rk4"] {
        let cfg = common::config_with(&[&format!("integrator.method:={method}")]);
        let (_, healthy, _) = run(&cfg, &[], 500);
        let (_, faulted, sim) = run(&cfg, &none, 500);
        assert_eq!(sim.t_secs(), 0.5);
        assert_eq!(sim.model().faults().len(), 3);
        let same = healthy.iter().zip(&faulted).all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "{method}: the state after 0.5 s differs from the healthy run");
    }
}

#[test]
fn tooth_indices_follow_the_gear_ratios_over_a_hunting_cycle() {
    let model = GearboxModel::new(common::config_with(&[]).model);
    let p = model.params().clone();
    let (zs, zp, zr) = (
        p.geometry.sun_teeth as usize,
        p.geometry.planet_teeth as usize,
        p.geometry.ring_teeth as usize,
    );
    let fm = p.mesh_frequency_hz;
    // Speeds relative to the carrier with the ring fixed (Willis).
    let wc = p.carrier_speed_rad_per_s();
    let sun_rel = wc * (1.0 + zr as f64 / zs as f64) - wc;
    let planet_rel = wc * zr as f64 / zp as f64;
    let ring_rel = wc;
    let tau = std::f64::consts::TAU;
    for (e, mt) in model.mesh_teeth().iter().enumerate() {
        let zc = if e % 2 == 0 { zs } else { zr };
        let central_rel = if e % 2 == 0 { sun_rel } else { ring_rel };
        let hunting = zc * zp / gcd(zc, zp);
        let mut per_central = vec![0usize; zc];
        let mut per_planet = vec![0usize; zp];
        let mut first_pair = None;
        let mut last_entry = vec![f64::NAN; zc];
        let mut last_planet_entry = vec![f64::NAN; zp];
        for k in 0..(2 * hunting) as i64 {
            // Middle of the one-pair stretch of cycle k: pair k alone.
            let s = mt.phase_cycles + k as f64 + 0.5 * (1.0 + mt.two_pair_fraction);
            let c = model.teeth_in_contact(e, s / fm);
            assert_eq!(c.count, 1, "mesh {e} cycle {k}");
            let pair = c.pairs[0];
            assert_eq!(pair.pair, k);
            // Two pairs at the start of the cycle: the old one and pair k.
            let c2 = model.teeth_in_contact(e, (mt.phase_cycles + k as f64 + 0.5 * mt.two_pair_fraction) / fm);
            assert_eq!(c2.count, 2);
            let newer = c2.pairs[1];
            assert_eq!(
                (newer.pair, newer.central_tooth, newer.planet_tooth),
                (k, pair.central_tooth, pair.planet_tooth)
            );
            assert_eq!(c2.pairs[0].pair, k - 1);
            assert!(c2.pairs[0].progress > newer.progress);
            if (k as usize) < hunting {
                per_central[pair.central_tooth] += 1;
                per_planet[pair.planet_tooth] += 1;
                match first_pair {
                    None => first_pair = Some((pair.central_tooth, pair.planet_tooth)),
                    Some(f) if k > 0 => {
                        assert_ne!(
                            f,
                            (pair.central_tooth, pair.planet_tooth),
                            "mesh {e}: repeats after {k} < LCM"
                        );
                    }
                    _ => {}
                }
            } else if k as usize == hunting {
                assert_eq!(first_pair, Some((pair.central_tooth, pair.planet_tooth)));
            }
            // Entry time of this tooth, and the time since it last entered:
            // one revolution relative to the carrier.
            let entry = (mt.phase_cycles + k as f64) / fm;
            if last_entry[pair.central_tooth].is_finite() {
                let period = entry - last_entry[pair.central_tooth];
                assert!(
                    (period - tau / central_rel).abs() < 1e-9,
                    "mesh {e}: central period {period}"
                );
            }
            last_entry[pair.central_tooth] = entry;
            if last_planet_entry[pair.planet_tooth].is_finite() {
                let period = entry - last_planet_entry[pair.planet_tooth];
                assert!(
                    (period - tau / planet_rel).abs() < 1e-9,
                    "mesh {e}: planet period {period}"
                );
            }
            last_planet_entry[pair.planet_tooth] = entry;
        }
        // Every tooth equally often over the hunting cycle.
        let g = gcd(zc, zp);
        assert!(
            per_central.iter().all(|&n| n == hunting / zc),
            "mesh {e}: {per_central:?}"
        );
        assert!(
            per_planet.iter().all(|&n| n == hunting / zp),
            "mesh {e}: {per_planet:?}"
        );
        // Each central tooth meets exactly the planet teeth of its residue mod gcd.
        assert_eq!(hunting / zc, zp / g);
    }
    // The same sun tooth reaches planet j after the sun has turned psi_j
    // relative to the carrier: sun tooth 0 enters planet j's mesh
    // Z_s psi_j / 2 pi cycles after it entered planet 0's (pair 0 there).
    let sun0 = model.mesh_teeth()[0];
    let t0 = sun0.phase_cycles / fm;
    for (j, psi) in p.planet_angles_rad.iter().enumerate() {
        let t = t0 + psi / sun_rel;
        let c = model.teeth_in_contact(2 * j, t + 0.25 / fm);
        let newest = c.as_slice().last().unwrap();
        assert_eq!(newest.central_tooth, 0, "planet {j}: {c:?}");
        // The ring moves the other way: ring tooth 0 reaches planet j after
        // the carrier has turned 2 pi - psi_j.
        let ring0 = model.mesh_teeth()[1];
        let t = ring0.phase_cycles / fm + (tau - psi).rem_euclid(tau) / ring_rel;
        let c = model.teeth_in_contact(2 * j + 1, t + 0.25 / fm);
        assert_eq!(c.as_slice().last().unwrap().central_tooth, 0, "ring, planet {j}: {c:?}");
    }
    // A planet tooth meets the ring half a planet revolution after the sun.
    for j in 0..p.planet_count() {
        let (sun, ring) = (model.mesh_teeth()[2 * j], model.mesh_teeth()[2 * j + 1]);
        let t_sun = sun.phase_cycles / fm;
        let c = model.teeth_in_contact(2 * j + 1, t_sun + 0.5 * tau / planet_rel + 0.5 / fm);
        let near = c.as_slice().iter().any(|pair| pair.planet_tooth == 0)
            || model
                .teeth_in_contact(2 * j + 1, t_sun + 0.5 * tau / planet_rel + 1.5 / fm)
                .has_planet_tooth(0);
        assert!(near, "planet {j}: {c:?} ring {ring:?}");
    }
}

fn tight(cfg: &Config) -> Config {
    let mut c = cfg.clone();
    c.integrator = IntegratorSettings::Dopri5 {
        rel_tol: 1e-10,
        abs_tol_m: 1e-15,
        max_step_secs: 1e-4,
    };
    c
}

#[test]
fn exact_stepper_locates_crack_and_spall_switches() {
    let cfg = common::config_with(&["integrator.method:=exact"]);
    let nominal = cfg.model.nominal_mesh_load_n();
    let cases = [
        vec![crack(GearRef::Sun, 0, 0.3, 0.0123)],
        vec![
            fault(
                "spall",
                FaultKind::Spall {
                    gear: GearRef::Planet(0),
                    tooth: 2,
                    depth_m: 10e-6,
                    length_fraction: 0.5,
                },
                0.2,
                0.0,
            ),
            crack(GearRef::Ring, 5, 0.4, 0.05),
        ],
    ];
    for faults in cases {
        let (reference, _, _) = run(&tight(&cfg), &faults, 300);
        let (exact, _, sim) = run(&cfg, &faults, 300);
        let (healthy, _, _) = run(&cfg, &[], 300);
        let (rms, max) = common::rms_and_max_percent(&exact, &reference, nominal);
        let (effect, _) = common::rms_and_max_percent(&healthy, &reference, nominal);
        eprintln!(
            "{}: exact vs DOPRI5 1e-10 RMS {rms:.5}% max {max:.4}%; fault effect RMS {effect:.3}%",
            faults[0].name
        );
        assert!(rms < 0.05, "RMS {rms}%");
        assert!(
            effect > 20.0 * rms,
            "the fault changes little: {effect}% vs error {rms}%"
        );
        let gearbox_sim::sim::Engine::Exact(e) = sim.engine() else {
            panic!("not the exact stepper")
        };
        assert_eq!(e.piecewise_stats().fallback_steps, 0);
    }
}

#[test]
fn cracked_sun_tooth_unloads_its_mesh_only_while_in_contact() {
    // Four planets: with three and a floating sun the sun-mesh loads are
    // statically determinate and a softer mesh only deflects more (below).
    let overrides = ["gravity_enabled:=false", "planets.count:=4"];
    let mut cfg = common::config_with(&overrides);
    let healthy = GearboxModel::new(cfg.model.clone());
    let mut model = GearboxModel::new(cfg.model.clone());
    let tooth = 3;
    model.set_faults(&[crack(GearRef::Sun, tooth, 0.3, 0.0)]).unwrap();
    let opts = StaticOptions {
        stiffness: StiffnessMode::TimeVarying,
        ..Default::default()
    };
    let n_mesh = model.elements().meshes.len();
    let fm = cfg.model.mesh_frequency_hz;
    let (mut hits, mut misses) = (0, 0);
    let mut worst = 1.0f64;
    // Quasi-static over one sun revolution relative to the carrier (16
    // mesh cycles), 8 points per cycle, away from the switches.
    for i in 0..16 * 8 {
        let t = (i as f64 + 0.37) / 8.0 / fm;
        let a = statics::solve(&healthy, t, &opts, None).unwrap();
        let b = statics::solve(&model, t, &opts, None).unwrap();
        let (mut fa, mut fb) = (vec![MeshForce::default(); n_mesh], vec![MeshForce::default(); n_mesh]);
        healthy.mesh_forces(t, &a.x, &mut fa);
        model.mesh_forces(t, &b.x, &mut fb);
        let cracked: Vec<bool> = (0..n_mesh)
            .map(|e| e % 2 == 0 && model.teeth_in_contact(e, t).has_central_tooth(tooth))
            .collect();
        if cracked.iter().all(|c| !c) {
            // Not in contact anywhere: exactly the healthy gearbox.
            assert_eq!(a.x, b.x, "t = {t}");
            misses += 1;
            continue;
        }
        for e in 0..n_mesh {
            if cracked[e] {
                // Load moves to the other planets.
                let (a, b) = (fa[e].drive_n, fb[e].drive_n);
                assert!(b < 0.995 * a, "t = {t} mesh {e}: {b} vs {a}");
                worst = worst.min(b / a);
                hits += 1;
            }
        }
    }
    eprintln!("quasi-static: the cracked mesh carries down to {worst:.4} of its healthy load");
    // The tooth is in contact 1.6 of 16 cycles at each of 4 planets.
    assert!(hits > 20 && misses > 40, "{hits} {misses}");
    // And dynamically: the cracked meshes carry less while the tooth is in
    // contact than the healthy run does at the same ticks.
    cfg.faults = vec![crack(GearRef::Sun, tooth, 0.3, 0.0)];
    let mut sims = [
        Simulation::new(&common::config_with(&overrides)).unwrap(),
        Simulation::new(&cfg).unwrap(),
    ];
    let mut samples = [Sample::for_model(sims[0].model()), Sample::for_model(sims[1].model())];
    let (mut in_contact, mut n_in) = (0.0, 0);
    let (mut away, mut n_away) = (0.0, 0);
    for _ in 0..600 {
        for (s, sample) in sims.iter_mut().zip(samples.iter_mut()) {
            s.advance_tick(&mut NoHandler).unwrap();
            s.fill_sample(sample);
        }
        let t = sims[1].t_secs();
        for e in (0..n_mesh).step_by(2) {
            let c = sims[1].model().teeth_in_contact(e, t);
            // Well inside the contact interval.
            if c.as_slice()
                .iter()
                .any(|p| p.central_tooth == tooth && p.progress > 0.2 && p.progress < 0.8)
            {
                in_contact += samples[1].meshes[e].drive_n - samples[0].meshes[e].drive_n;
                n_in += 1;
            } else if !c.has_central_tooth(tooth) {
                away += samples[1].meshes[e].drive_n - samples[0].meshes[e].drive_n;
                n_away += 1;
            }
        }
    }
    let drop = -in_contact / n_in as f64;
    let elsewhere = -away / n_away as f64;
    eprintln!(
        "mean mesh-force drop while the cracked tooth is in contact: {drop:.0} N over {n_in} ticks; otherwise {elsewhere:.0} N"
    );
    assert!(
        n_in > 30 && drop > 0.005 * cfg.model.nominal_mesh_load_n(),
        "drop {drop} N"
    );
    assert!(drop > 10.0 * elsewhere.abs(), "drop {drop} N, otherwise {elsewhere} N");

    // Three planets, floating sun: same loads, more deflection while the
    // cracked tooth is the only pair of the mesh (stiffness 0.7 of healthy).
    let params = common::config_with(&["gravity_enabled:=false"]).model;
    let healthy = GearboxModel::new(params.clone());
    let mut model = GearboxModel::new(params);
    model.set_faults(&[crack(GearRef::Sun, tooth, 0.3, 0.0)]).unwrap();
    let mut checked = 0;
    for i in 0..16 * 16 {
        let t = (i as f64 + 0.37) / 16.0 / fm;
        let c = model.teeth_in_contact(0, t);
        if !(c.count == 1 && c.pairs[0].central_tooth == tooth) {
            continue;
        }
        let (a, b) = (
            statics::solve(&healthy, t, &opts, None).unwrap(),
            statics::solve(&model, t, &opts, None).unwrap(),
        );
        let (mut fa, mut fb) = (vec![MeshForce::default(); 6], vec![MeshForce::default(); 6]);
        healthy.mesh_forces(t, &a.x, &mut fa);
        model.mesh_forces(t, &b.x, &mut fb);
        assert!((fa[0].drive_n - fb[0].drive_n).abs() < 1e-6 * fa[0].drive_n);
        let ratio = fb[0].drive_deflection_m / fa[0].drive_deflection_m;
        assert!((ratio - 1.0 / 0.7).abs() < 1e-6, "deflection ratio {ratio}");
        checked += 1;
    }
    assert!(checked >= 4, "{checked}");
}

/// Is the error the one expected?
type IsRight = fn(&FaultError) -> bool;

#[test]
fn bad_faults_are_refused_and_change_nothing() {
    let cfg = common::config_with(&[]);
    let mut model = GearboxModel::new(cfg.model.clone());
    let good = crack(GearRef::Planet(2), 4, 0.2, 0.1);
    model.set_faults(std::slice::from_ref(&good)).unwrap();
    let y = gearbox_sim::sim::initial_state(&model).unwrap();
    let mut before = vec![0.0; y.len()];
    model.prepare_interval(0.3, 0.3);
    model.rhs(0.3, &y, &mut before);
    let bad: Vec<(Fault, IsRight)> = vec![
        (crack(GearRef::Sun, 99, 0.3, 0.0), |e| {
            matches!(
                e,
                FaultError::ToothOutOfRange {
                    tooth: 99,
                    teeth: 16,
                    gear: GearRef::Sun,
                    ..
                }
            )
        }),
        (
            crack(GearRef::Sun, 3, 1.0, 0.0),
            |e| matches!(e, FaultError::SeverityOutOfRange { severity, .. } if *severity == 1.0),
        ),
        (
            fault(
                "wear",
                FaultKind::PlanetBearingWear {
                    planet: 0,
                    clearance_m: -1e-5,
                },
                0.1,
                0.0,
            ),
            |e| {
                matches!(
                    e,
                    FaultError::NegativeLength {
                        field: "clearance_m",
                        ..
                    }
                )
            },
        ),
        (
            fault(
                "pin",
                FaultKind::PinError {
                    planet: 5,
                    tangential_m: 1e-5,
                    radial_m: 0.0,
                },
                0.1,
                0.0,
            ),
            |e| {
                matches!(
                    e,
                    FaultError::PlanetOutOfRange {
                        planet: 5,
                        planets: 3,
                        ..
                    }
                )
            },
        ),
        (crack(GearRef::Planet(3), 0, 0.3, 0.0), |e| {
            matches!(e, FaultError::PlanetOutOfRange { planet: 3, .. })
        }),
        (crack(GearRef::Ring, 1, 0.3, f64::NAN), |e| {
            matches!(e, FaultError::NonFinite { field: "onset_s", .. })
        }),
        (
            fault(
                "gap",
                FaultKind::RadialGap {
                    mesh: MeshRef::Ring(1),
                    gap_m: f64::INFINITY,
                },
                0.0,
                0.0,
            ),
            |e| matches!(e, FaultError::NonFinite { field: "gap_m", .. }),
        ),
    ];
    for (f, is_right) in bad {
        // Alone and after a good fault: all or nothing.
        for list in [vec![f.clone()], vec![crack(GearRef::Sun, 1, 0.1, 0.0), f.clone()]] {
            let err = model.set_faults(&list).unwrap_err();
            assert!(is_right(&err), "{:?}: got {err:?} ({err})", f.kind);
            assert_eq!(model.faults(), std::slice::from_ref(&good));
        }
    }
    let dup = [good.clone(), good.clone()];
    assert!(matches!(model.set_faults(&dup), Err(FaultError::DuplicateName { .. })));
    let mut after = vec![0.0; y.len()];
    model.prepare_interval(0.3, 0.3);
    model.rhs(0.3, &y, &mut after);
    assert_eq!(before, after);
    // The same through a Simulation.
    let mut sim = Simulation::new(&cfg).unwrap();
    assert!(sim.set_faults(&[crack(GearRef::Sun, 16, 0.3, 0.0)]).is_err());
    assert!(sim.model().faults().is_empty());
}

#[test]
fn config_faults_section_names_entry_and_field() {
    let cfg = common::config_with(&[
        "faults.c1.kind:=crack",
        "faults.c1.gear:=sun",
        "faults.c1.tooth:=3",
        "faults.c1.severity:=0.3",
        "faults.c1.onset_s:=1.5",
        "faults.w.kind:=planet_bearing_wear",
        "faults.w.planet:=1",
        "faults.w.clearance_mm:=0.05",
        "faults.w.severity:=0.5",
    ]);
    assert_eq!(
        cfg.faults,
        vec![
            crack(GearRef::Sun, 3, 0.3, 1.5).renamed("c1"),
            fault(
                "w",
                FaultKind::PlanetBearingWear {
                    planet: 1,
                    clearance_m: 0.05e-3
                },
                0.5,
                0.0
            ),
        ]
    );
    let cases: &[(&[&str], &str, &str)] = &[
        (
            &[
                "faults.x.kind:=crack",
                "faults.x.gear:=sun",
                "faults.x.tooth:=99",
                "faults.x.severity:=0.3",
            ],
            "faults.x.tooth",
            "16 teeth",
        ),
        (
            &[
                "faults.x.kind:=crack",
                "faults.x.gear:=sun",
                "faults.x.tooth:=1",
                "faults.x.severity:=1.0",
            ],
            "faults.x.severity",
            "[0, 1)",
        ),
        (
            &[
                "faults.x.kind:=pin_error",
                "faults.x.planet:=5",
                "faults.x.tangential_mm:=0.1",
                "faults.x.radial_mm:=0.0",
                "faults.x.severity:=0.1",
            ],
            "faults.x.planet",
            "has 3",
        ),
        (
            &[
                "faults.x.kind:=carrier_ring_clearance",
                "faults.x.clearance_mm:=-0.1",
                "faults.x.severity:=0.1",
            ],
            "faults.x.clearance_mm",
            ">= 0",
        ),
        (
            &["faults.x.kind:=crak", "faults.x.severity:=0.1"],
            "faults.x.kind",
            "must be one of",
        ),
        (
            &[
                "faults.x.kind:=crack",
                "faults.x.gear:=sun",
                "faults.x.tooth:=1",
                "faults.x.severity:=0.1",
                "faults.x.gap_mm:=0.1",
            ],
            "faults.x.gap_mm",
            "does not apply",
        ),
        (
            &[
                "faults.x.kind:=spall",
                "faults.x.gear:=sun",
                "faults.x.tooth:=1",
                "faults.x.severity:=0.1",
            ],
            "faults.x.depth_mm",
            "required",
        ),
    ];
    for (overrides, field, words) in cases {
        let err = gearbox_sim::config::ConfigSource {
            overrides: overrides.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        }
        .load()
        .unwrap_err()
        .to_string();
        assert!(err.contains(field) && err.contains(words), "{overrides:?}: {err}");
    }
    // Unknown keys are errors.
    let err = gearbox_sim::config::ConfigSource {
        overrides: vec!["faults.x.kind:=crack".into(), "faults.x.sevrity:=0.1".into()],
        ..Default::default()
    }
    .load()
    .unwrap_err()
    .to_string();
    assert!(err.contains("sevrity"), "{err}");
    assert!(gearbox_sim::config::spec::spec("faults.anything.tooth").is_some());
}

trait Renamed {
    fn renamed(self, name: &str) -> Self;
}
impl Renamed for Fault {
    fn renamed(mut self, name: &str) -> Self {
        self.name = name.into();
        self
    }
}

fn static_forces(model: &GearboxModel) -> (Vec<MeshForce>, Vec<BearingForce>) {
    let s = statics::solve(model, 0.0, &StaticOptions::default(), None).unwrap();
    let mut m = vec![MeshForce::default(); model.elements().meshes.len()];
    let mut b = vec![BearingForce::default(); model.params().planet_count() + 2];
    assert!(s.residual_n < 0.01);
    model.mesh_forces_with_mode(0.0, &s.x, StiffnessMode::Mean, &mut m);
    model.bearing_forces(&s.x, &mut b);
    (m, b)
}

#[test]
fn distributed_faults_change_what_they_should() {
    // Four planets: with three and a floating sun, a pin error moves the
    // sun and the sharing stays equal.
    let params = common::config_with(&["gravity_enabled:=false", "planets.count:=4"]).model;
    let healthy = GearboxModel::new(params.clone());
    let (hm, hb) = static_forces(&healthy);
    // Pin error: planet 0's pin sits 20 um along +u_c (behind, since the
    // drive pushes the carrier towards -u_c): its load sharing changes.
    let mut pin = GearboxModel::new(params.clone());
    let kind = FaultKind::PinError {
        planet: 0,
        tangential_m: 20e-6,
        radial_m: 0.0,
    };
    pin.set_faults(&[fault("pin", kind, 0.5, 0.0)]).unwrap();
    let (pm, _) = static_forces(&pin);
    let share = |m: &[MeshForce], j: usize| {
        4.0 * m[2 * j].drive_n / (m[0].drive_n + m[2].drive_n + m[4].drive_n + m[6].drive_n)
    };
    eprintln!(
        "pin error 20 um: load sharing {:.4} {:.4} {:.4} {:.4} (healthy {:.4})",
        share(&pm, 0),
        share(&pm, 1),
        share(&pm, 2),
        share(&pm, 3),
        share(&hm, 0)
    );
    assert!((share(&hm, 0) - 1.0).abs() < 1e-6);
    assert!(
        (share(&pm, 0) - share(&hm, 0)).abs() > 0.01,
        "{} vs {}",
        share(&pm, 0),
        share(&hm, 0)
    );
    // Bearing wear: planet 1's bearing deflects by its new clearance more.
    let mut wear = GearboxModel::new(params.clone());
    let kind = FaultKind::PlanetBearingWear {
        planet: 1,
        clearance_m: 50e-6,
    };
    wear.set_faults(&[fault("wear", kind, 0.3, 0.0)]).unwrap();
    let (_, wb) = static_forces(&wear);
    let extra = wb[1].deflection_m - hb[1].deflection_m;
    eprintln!(
        "bearing wear 50 um: planet 1 bearing deflects {:.1} um more",
        extra * 1e6
    );
    assert!(extra > 30e-6 && extra < 52e-6, "extra deflection {extra}");

    // In time: each takes effect at its onset exactly, the run before it
    // is bit-identical to the healthy one, and after it differs.
    let cfg = common::config_with(&[]);
    let onset = 0.1005; // between ticks (1 kHz)
    let cases = [
        fault(
            "carrier-ring",
            FaultKind::CarrierRingClearance { clearance_m: 0.0 },
            0.4,
            onset,
        ),
        fault(
            "pin",
            FaultKind::PinError {
                planet: 2,
                tangential_m: -30e-6,
                radial_m: 10e-6,
            },
            0.4,
            onset,
        ),
        fault(
            "wear",
            FaultKind::PlanetBearingWear {
                planet: 0,
                clearance_m: 40e-6,
            },
            0.4,
            onset,
        ),
        fault(
            "gap",
            FaultKind::RadialGap {
                mesh: MeshRef::Sun(0),
                gap_m: 0.1e-3,
            },
            0.4,
            onset,
        ),
    ];
    for method in ["exact", "dopri5"] {
        let cfg = common::config_with(&[&format!("integrator.method:={method}")]);
        let (base, _, _) = run(&cfg, &[], 200);
        for f in &cases {
            let (forces, _, sim) = run(&cfg, std::slice::from_ref(f), 200);
            let per_tick = 2 * sim.model().elements().meshes.len();
            let split = 100 * per_tick;
            assert_eq!(
                &forces[..split],
                &base[..split],
                "{method} {}: differs before onset",
                f.name
            );
            let (d, _) = common::rms_and_max_percent(&forces[split..], &base[split..], cfg.model.nominal_mesh_load_n());
            eprintln!(
                "{method} {}: tooth forces after onset differ by RMS {d:.3}% of nominal",
                f.name
            );
            assert!(d > 0.05, "{method} {}: no effect after onset ({d}%)", f.name);
            let mut s = Sample::for_model(sim.model());
            sim.fill_sample(&mut s);
            match f.kind {
                FaultKind::CarrierRingClearance { .. } => {
                    // Closed clearance: the bearing now carries load.
                    assert!(s.bearings[3].magnitude_n > 1.0, "{:?}", s.bearings[3]);
                }
                FaultKind::RadialGap { mesh, gap_m } => assert_eq!(s.meshes[mesh.index()].radial_gap_m, gap_m),
                _ => {}
            }
        }
    }
    let _ = cfg;
}

#[test]
fn simulation_set_faults_acts_from_now_and_onsets_passed_apply_at_once() {
    let cfg = common::config_with(&[]);
    let mut sim = Simulation::new(&cfg).unwrap();
    for _ in 0..50 {
        sim.advance_tick(&mut NoHandler).unwrap();
    }
    let y = sim.state().to_vec();
    let late = fault(
        "carrier-ring",
        FaultKind::CarrierRingClearance { clearance_m: 0.0 },
        0.4,
        0.01,
    );
    sim.set_faults(std::slice::from_ref(&late)).unwrap();
    // State untouched; the change is in the elements.
    assert_eq!(sim.state(), &y[..]);
    assert_eq!(sim.model().elements().carrier_ring.clearance_m(), 0.0);
    sim.advance_tick(&mut NoHandler).unwrap();
    sim.set_faults(&[]).unwrap();
    assert_eq!(
        sim.model().elements().carrier_ring.clearance_m(),
        cfg.model.carrier_ring_bearing.clearance_m
    );
}

/// Issue 12 (`run` with a tooth fault injected mid-run): regimes built by a
/// regime-less copy that ran ahead on another thread, then adopted, give
/// the live run exactly the trajectory it would have had building them
/// itself, sensors' exact samples included, and spare it the building.
#[test]
fn issue12_regimes_built_ahead_on_another_thread_change_nothing() {
    let cfg = common::config_with(&[
        "sensors.sample_rate_hz:=51200.0",
        "simulation.vibration_sample_rate_hz:=51200.0",
        "sensors.accelerometers.top.angle_deg:=90.0",
    ]);
    // As `run` has it: the exact samples' period is the warm-up's too.
    let period = Some(1.0 / (cfg.sensors.sample_rate_hz * cfg.sensors.anti_alias_oversampling as f64));
    let mut own = Simulation::new(&cfg).unwrap();
    let mut warmed = Simulation::new(&cfg).unwrap();
    let mut sample_own = gearbox_sim::sensors::Sensors::new(&cfg.sensors, own.model(), 1e-3);
    let mut sample_warmed = gearbox_sim::sensors::Sensors::new(&cfg.sensors, warmed.model(), 1e-3);
    for _ in 0..20 {
        own.advance_tick(&mut sample_own).unwrap();
        warmed.advance_tick(&mut sample_warmed).unwrap();
        sample_own.clear();
        sample_warmed.clear();
    }
    // The crack appears now, in both.
    let c = crack(GearRef::Sun, 0, 0.3, 0.0);
    own.set_faults(std::slice::from_ref(&c)).unwrap();
    warmed.set_faults(std::slice::from_ref(&c)).unwrap();
    let mut copy = warmed.fresh_copy().expect("the default stepper is exact");
    let mut copy = std::thread::spawn(move || {
        copy.prewarm(0.5, period).unwrap();
        copy
    })
    .join()
    .unwrap();
    let adopted = warmed.adopt_regimes(&mut copy);
    assert!(adopted > 20, "only {adopted} regimes adopted");
    // A second adoption finds nothing new.
    assert_eq!(warmed.adopt_regimes(&mut copy), 0);
    let (built_own, built_warmed) = (own.regimes_built(), warmed.regimes_built());
    for tick in 0..500 {
        own.advance_tick(&mut sample_own).unwrap();
        warmed.advance_tick(&mut sample_warmed).unwrap();
        assert!(own.state() == warmed.state(), "states differ at tick {tick}");
        assert!(
            sample_own.batch() == sample_warmed.batch(),
            "samples differ at tick {tick}"
        );
        sample_own.clear();
        sample_warmed.clear();
    }
    let (new_own, new_warmed) = (own.regimes_built() - built_own, warmed.regimes_built() - built_warmed);
    assert!(
        new_warmed < new_own,
        "the warmed run built {new_warmed} regimes itself, the other {new_own}"
    );
}

/// Regression: a prewarm that crossed a distributed fault's onset kept no
/// regime (the stepper is rebuilt at the onset, and again when the prewarm
/// goes back before it), so `run` met every regime of its first seconds
/// between ticks. It now stops short of the onset and keeps what it built.
#[test]
fn a_prewarm_stops_short_of_a_distributed_onset_and_keeps_its_regimes() {
    let cfg = common::config_with(&[]);
    let mut sim = Simulation::new(&cfg).unwrap();
    let pin = FaultKind::PinError {
        planet: 0,
        tangential_m: 20e-6,
        radial_m: 0.0,
    };
    sim.set_faults(&[fault("pin", pin, 0.5, 0.3)]).unwrap();
    sim.prewarm(2.0, None).unwrap();
    let built = sim.regimes_built();
    assert!(built > 10, "{built} regimes built ahead");
    // The same path up to just before the onset: every regime known.
    for _ in 0..290 {
        sim.advance_tick(&mut NoHandler).unwrap();
    }
    assert_eq!(sim.regimes_built(), built, "regimes built again before the onset");
    // Past it, the pin error is in (the structure changed).
    for _ in 0..20 {
        sim.advance_tick(&mut NoHandler).unwrap();
    }
    assert!(sim.regimes_built() > built);
}

/// Issue 12 (growing faults): a change of the fault list keeps the regimes
/// whose systems it leaves exactly as they were (a crack's growth leaves
/// every regime without the cracked tooth in contact), and the run goes on
/// exactly as one that built every regime afresh, sensors' exact samples
/// included; so does one after a pin error, which changes the structure.
#[test]
fn issue12_a_fault_change_keeps_only_the_regimes_it_leaves_unchanged() {
    let cfg = common::config_with(&[
        "sensors.sample_rate_hz:=51200.0",
        "simulation.vibration_sample_rate_hz:=51200.0",
        "sensors.accelerometers.top.angle_deg:=90.0",
    ]);
    let kept = |sim: &Simulation| match sim.engine() {
        gearbox_sim::sim::Engine::Exact(e) => e.piecewise_stats().regimes_kept,
        gearbox_sim::sim::Engine::Generic(_) => 0,
    };
    let mut own = Simulation::new(&cfg).unwrap();
    own.set_faults(&[crack(GearRef::Sun, 0, 0.3, 0.0)]).unwrap();
    let mut sample_own = gearbox_sim::sensors::Sensors::new(&cfg.sensors, own.model(), 1e-3);
    // Long enough to meet the cracked tooth at every planet.
    for _ in 0..400 {
        own.advance_tick(&mut sample_own).unwrap();
        sample_own.clear();
    }
    let mut afresh = own.fresh_copy().expect("the default stepper is exact");
    let mut sample_afresh = gearbox_sim::sensors::Sensors::new(&cfg.sensors, afresh.model(), 1e-3);
    let pin = FaultKind::PinError {
        planet: 1,
        tangential_m: 20e-6,
        radial_m: 5e-6,
    };
    let changes = [
        vec![crack(GearRef::Sun, 0, 0.35, 0.0)],
        vec![crack(GearRef::Sun, 0, 0.35, 0.0), fault("pin", pin, 0.5, 0.0)],
    ];
    for (c, faults) in changes.iter().enumerate() {
        let before = kept(&own);
        own.set_faults(faults).unwrap();
        afresh.set_faults(faults).unwrap();
        let (built_own, built_afresh) = (own.regimes_built(), afresh.regimes_built());
        for tick in 0..300 {
            own.advance_tick(&mut sample_own).unwrap();
            afresh.advance_tick(&mut sample_afresh).unwrap();
            assert!(
                own.state() == afresh.state(),
                "change {c}: states differ at tick {tick}"
            );
            assert!(
                sample_own.batch().data == sample_afresh.batch().data
                    && sample_own.batch().ring_x_m_per_s2 == sample_afresh.batch().ring_x_m_per_s2,
                "change {c}: samples differ at tick {tick}"
            );
            sample_own.clear();
            sample_afresh.clear();
        }
        // Kept regimes are checked when the run meets them.
        let kept_now = kept(&own) - before;
        let (new_own, new_afresh) = (own.regimes_built() - built_own, afresh.regimes_built() - built_afresh);
        if c == 0 {
            assert!(kept_now > 0, "the crack's growth kept no regime");
            assert_eq!(new_own + kept_now, new_afresh, "kept {kept_now}, built {new_own}");
        }
        // The next change again against a copy with no regimes.
        afresh = own.fresh_copy().unwrap();
        eprintln!("change {c}: kept {kept_now}, built {new_own} against {new_afresh} afresh");
    }
}
