//! Issue 2: the paper's dynamic findings at 34 Hz, over one carrier cycle
//! (2 s), and the symmetry of the dynamic equations.

mod common;
use gearbox_sim::config::Config;
use gearbox_sim::sim::batch::simulate_with;
use gearbox_sim::sim::summary::RunSummary;

fn one_cycle(cfg: &Config) -> RunSummary {
    simulate_with(
        cfg,
        cfg.model.carrier_period_secs(),
        &mut gearbox_sim::sim::NoHandler,
        |_, _| Ok::<_, gearbox_sim::sim::SimError>(()),
        |_, _| {},
    )
    .expect("simulate")
    .summary
}

#[test]
fn gravity_causes_wedging_at_the_sun_planet_meshes() {
    // Paper: gravity alone (constant stiffness) wedges the 1st sun-planet
    // mesh over about a quarter of a carrier cycle.
    let s = one_cycle(&common::config_with(&["mesh_stiffness.variation:=constant"]));
    for m in s.meshes.iter().filter(|m| m.gear == "sun") {
        assert!(
            (0.15..0.40).contains(&m.wedged_fraction),
            "planet {} sun mesh wedged {:.3} of the cycle",
            m.planet,
            m.wedged_fraction
        );
        // Wedging raises the drive load well above nominal (paper: ~2x).
        assert!(m.max_drive_force_n > 1.6 * 113.9e3, "{}", m.max_drive_force_n);
    }
}

#[test]
fn aerodynamic_loads_alone_do_not_wedge() {
    let s = one_cycle(&common::config_with(&[
        "gravity_enabled:=false",
        "aero.enabled:=true",
        "mesh_stiffness.variation:=constant",
    ]));
    for m in &s.meshes {
        assert_eq!(m.wedged_fraction, 0.0, "planet {} {}", m.planet, m.gear);
        assert_eq!(m.wedging_events, 0);
        // ...and the tooth loads stay close to nominal.
        assert!(m.max_drive_force_n < 1.25 * 113.9e3 && (m.mean_drive_force_n - 113.87e3).abs() < 0.01 * 113.9e3);
    }
}

#[test]
fn mesh_stiffness_variation_alone_does_not_wedge() {
    let s = one_cycle(&common::config_with(&["gravity_enabled:=false"]));
    for m in &s.meshes {
        assert_eq!(m.wedged_fraction, 0.0, "planet {} {}", m.planet, m.gear);
        assert_eq!(m.separated_fraction, 0.0);
        assert!(m.max_drive_force_n < 1.5 * 113.9e3);
    }
}

#[test]
fn without_gravity_planets_share_a_torque_step_equally_at_every_tick() {
    let cfg = common::config_with(&["gravity_enabled:=false", "mesh_stiffness.variation:=constant"]);
    let mut sim = gearbox_sim::sim::Simulation::new(&cfg).unwrap();
    let mut loads = sim.model().loads().clone();
    loads.carrier_torque_n_m *= 1.5;
    sim.set_loads(loads);
    let mut sample = gearbox_sim::telemetry::Sample::for_model(sim.model());
    let mut max_dev = 0.0f64;
    let mut max_drive = 0.0f64;
    for _ in 0..200 {
        sim.advance_tick(&mut gearbox_sim::sim::NoHandler).unwrap();
        sim.fill_sample(&mut sample);
        for j in 1..3 {
            for g in 0..2 {
                max_dev = max_dev.max((sample.meshes[2 * j + g].drive_n - sample.meshes[g].drive_n).abs());
            }
        }
        max_drive = max_drive.max(sample.meshes[0].drive_n);
    }
    assert!(
        max_drive > 1.5 * 113.87e3,
        "the step loaded the meshes dynamically: {max_drive}"
    );
    assert!(max_dev < 1e-6 * max_drive, "planets differ by {max_dev} N");
}

#[test]
fn simulate_summary_json_from_the_binary() {
    let dir = std::env::temp_dir().join(format!("gearbox-sim-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("summary.json");
    let csv = dir.join("ticks.csv");
    let out = common::bin()
        .args([
            "simulate",
            "--duration",
            "0.2",
            "--summary-json",
            json.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("planet_1.sun") && text.contains("integrator:"), "{text}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["ticks"], 200);
    assert_eq!(v["summary"]["meshes"].as_array().unwrap().len(), 6);
    assert!(v["integrator"]["accepted_steps"].as_u64().unwrap() >= 200);
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count();
    assert_eq!(rows, 201);
    std::fs::remove_dir_all(&dir).ok();
}
