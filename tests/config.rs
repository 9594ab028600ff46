//! Issue 2: configuration. Bad input exits non-zero and names the field
//! and the constraint; the embedded default is the paper example.

mod common;
use gearbox_sim::model::GearboxParams;

#[test]
fn embedded_default_is_the_paper_example_preset() {
    let cfg = common::config_with(&[]);
    assert_eq!(cfg.model, GearboxParams::paper_example());
}

#[test]
fn shipped_yaml_file_equals_the_embedded_default() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_configs/paper_example.yaml");
    let from_file = gearbox_sim::config::ConfigSource {
        file: Some(path.into()),
        ..Default::default()
    }
    .load()
    .unwrap();
    assert_eq!(from_file, common::config_with(&[]));
}

/// Runs `config --json` with overrides; returns (success, stderr).
fn run(args: &[&str]) -> (bool, String) {
    let mut cmd = common::bin();
    cmd.args(["config", "--json", "--ros-args"]);
    for a in args {
        cmd.args(["-p", a]);
    }
    let out = cmd.output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn each_bad_value_names_its_field_and_constraint() {
    let cases: &[(&str, &str, &str)] = &[
        ("sun.mass_kg:=-5.0", "sun.mass_kg", "must be > 0"),
        ("planet.mass_kg:=.nan", "planet.mass_kg", "finite"),
        ("planets.count:=1", "planets.count", "must be in [2, 32]"),
        ("planets.count:=4294967296", "planets.count", "must be in [2, 32]"),
        (
            "carrier_ring_bearing.clearance_mm:=-0.1",
            "carrier_ring_bearing.clearance_mm",
            ">= 0",
        ),
        ("sun_mesh.contact_ratio:=2.5", "sun_mesh.contact_ratio", "[1, 2]"),
        ("ring_mesh.contact_ratio:=0.9", "ring_mesh.contact_ratio", "[1, 2]"),
        ("planets.count:=6", "planets.count", "planets overlap"),
        (
            "planets.angles_deg:=[0.0, 30.0, 200.0]",
            "planets.angles_deg",
            "planets overlap",
        ),
        (
            "planets.angles_deg:=[0.0, 180.0]",
            "planets.angles_deg",
            "exactly planets.count",
        ),
        (
            "mesh_stiffness.variation:=square",
            "mesh_stiffness.variation",
            "rectangular",
        ),
        (
            "integrator.method:=euler",
            "integrator.method",
            "`exact`, `dopri5` or `rk4`",
        ),
        (
            "operating.mesh_frequency_hz:=.inf",
            "operating.mesh_frequency_hz",
            "finite",
        ),
        ("teeth.ring:=70", "teeth.ring", "teeth.sun + 2 teeth.planet"),
    ];
    for (arg, field, constraint) in cases {
        let (ok, err) = run(&[arg]);
        assert!(!ok, "{arg} was accepted");
        assert!(
            err.contains(field) && err.contains(constraint),
            "{arg}: message does not name `{field}` and `{constraint}`:\n{err}"
        );
    }
}

#[test]
fn every_problem_is_reported_at_once() {
    let (ok, err) = run(&["sun.mass_kg:=-5.0", "ring.mass_kg:=0.0"]);
    assert!(!ok);
    assert!(
        err.contains("2 problems") && err.contains("sun.mass_kg") && err.contains("ring.mass_kg"),
        "{err}"
    );
}

#[test]
fn unknown_key_and_wrong_type_are_errors() {
    let (ok, err) = run(&["sun.mas_kg:=5.0"]);
    assert!(!ok && err.contains("sun") && err.contains("mas_kg"), "{err}");
    let (ok, err) = run(&["sun.mass_kg:=heavy"]);
    assert!(!ok && err.contains("sun.mass_kg") && err.contains("f64"), "{err}");
}

#[test]
fn missing_field_in_a_file_is_named() {
    let dir = std::env::temp_dir().join(format!("gearbox-sim-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("missing.yaml");
    let text = gearbox_sim::config::PAPER_EXAMPLE_YAML.replace(
        "      backlash_mm: 0.482\n      radial_gap_mm: 0.562\n    ring_mesh:",
        "      radial_gap_mm: 0.562\n    ring_mesh:",
    );
    assert_ne!(text, gearbox_sim::config::PAPER_EXAMPLE_YAML);
    std::fs::write(&path, text).unwrap();
    let out = common::bin()
        .args(["modes", "--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("sun_mesh") && err.contains("missing field `backlash_mm`"),
        "{err}"
    );
    // A file with no parameters for our node says which keys it has.
    std::fs::write(&path, "other_node:\n  ros__parameters:\n    x: 1\n").unwrap();
    let out = common::bin()
        .args(["modes", "--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("gearbox_sim") && err.contains("other_node"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn overrides_and_params_files_apply_in_ros_order() {
    let dir = std::env::temp_dir().join(format!("gearbox-sim-pf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pf = dir.join("over.yaml");
    std::fs::write(
        &pf,
        "/**:\n  ros__parameters:\n    gravity_enabled: false\n    operating:\n      carrier_torque_n_m: 100000.0\n",
    )
    .unwrap();
    let out = common::bin()
        .args([
            "config",
            "--json",
            "--ros-args",
            "--params-file",
            pf.to_str().unwrap(),
            "-p",
            "operating.carrier_torque_n_m:=120000.0",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["model"]["gravity_enabled"], false);
    assert_eq!(v["model"]["carrier_torque_n_m"], 120000.0);
    // SI inside: mm in, m out.
    assert!((v["model"]["sun_mesh"]["backlash_m"].as_f64().unwrap() - 0.482e-3).abs() < 1e-12);
    std::fs::remove_dir_all(&dir).ok();
}
