//! The paper's parameter studies (issue 13, docs/PAPER_STUDIES.md): the
//! sweep-file features they need (linked grid axes, durations in carrier
//! cycles), and a reduced Figure 12 through the real `gearbox-sim sweep`
//! and the study script, checked for the paper's shape.

mod common;

use gearbox_sim::sweep::Plan;
use std::path::{Path, PathBuf};

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-paper-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn linked_axes_move_together_and_durations_follow_the_carrier_speed() {
    let dir = tempdir("plan");
    let f = dir.join("s.yaml");
    std::fs::write(
        &f,
        "duration_s: 1.0
duration_carrier_cycles: 2.0
grid:
  operating.mesh_frequency_hz: [10.0, 34.0]
  gap:
    - {sun_mesh.radial_gap_mm: 0.5, sun_mesh.backlash_mm: 0.53}
    - {sun_mesh.backlash_mm: 0.80, sun_mesh.radial_gap_mm: 0.75}
    - {sun_mesh.radial_gap_mm: 0.9, sun_mesh.backlash_mm: 0.96}
",
    )
    .unwrap();
    let plan = Plan::load(&f).unwrap();
    let names: Vec<&str> = plan.parameters.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "operating.mesh_frequency_hz",
            "sun_mesh.radial_gap_mm",
            "sun_mesh.backlash_mm"
        ]
    );
    assert_eq!(plan.cases.len(), 6);
    // The last axis fastest; a linked entry's values stay together, whatever their key order.
    let overrides = plan.overrides(&plan.cases[1]);
    assert_eq!(
        overrides,
        [
            "operating.mesh_frequency_hz:=10.0",
            "sun_mesh.radial_gap_mm:=0.75",
            "sun_mesh.backlash_mm:=0.8"
        ]
    );
    assert_eq!(plan.overrides(&plan.cases[5])[0], "operating.mesh_frequency_hz:=34.0");
    // 1 s settling plus two carrier revolutions of Z_r / f_m = 68 / 10 Hz.
    let cfg = common::config_with(&["operating.mesh_frequency_hz:=10.0"]);
    assert!((plan.case_duration_secs(&cfg) - (1.0 + 2.0 * 6.8)).abs() < 1e-9);

    let refused = |text: &str, needle: &str| {
        let g = dir.join("bad.yaml");
        std::fs::write(&g, text).unwrap();
        let e = format!("{}", Plan::load(&g).expect_err(text));
        assert!(e.contains(needle), "{e}");
        assert!(e.contains("bad.yaml"), "{e}");
    };
    refused(
        "duration_s: 1.0\ngrid:\n  gap:\n    - {sun_mesh.radial_gap_mm: 0.5}\n    - {sun_mesh.backlash_mm: 0.5}\n",
        "grid.gap[1]",
    );
    refused(
        "duration_s: 1.0\ngrid:\n  sun_mesh.radial_gap_mm: [0.5]\n  gap:\n    - {sun_mesh.radial_gap_mm: 0.5}\n",
        "which another axis of the grid sweeps already",
    );
    refused(
        "duration_s: 1.0\ngrid:\n  gap:\n    - {sun_mesh.radial_gapp_mm: 0.5}\n",
        "no such parameter",
    );
    refused(
        "duration_s: 0.0\nduration_carrier_cycles: -1\ngrid:\n  sun_mesh.radial_gap_mm: [0.5]\n",
        "duration_carrier_cycles",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Figure 12, coarse: 3 clearances x 3 radial gaps (backlash tied to the
/// gap as in the paper), one settling and one analysed carrier cycle at
/// 34 Hz, through `gearbox-sim sweep` and examples/paper_studies. About
/// 5 s of CPU.
#[test]
fn fig12_reduced_has_the_papers_shape() {
    let dir = tempdir("fig12");
    let shipped = repo().join("launch_configs/sweeps/paper/fig12_wedging_vs_clearance.yaml");
    let text = std::fs::read_to_string(&shipped).unwrap();
    // The shipped file with fewer clearances and only the tied gaps.
    let mut doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
    doc["base_config"] = repo()
        .join("launch_configs/paper_example.yaml")
        .display()
        .to_string()
        .into();
    doc["grid"]["carrier_ring_bearing.clearance_mm"] = serde_yaml_ng::from_str("[0.0, 1.0, 5.0]").unwrap();
    let gaps = doc["grid"]["gap"].as_sequence_mut().unwrap();
    gaps.truncate(3);
    let reduced = dir.join("fig12_reduced.yaml");
    std::fs::write(&reduced, serde_yaml_ng::to_string(&doc).unwrap()).unwrap();

    let figures = dir.join("figures");
    let out = std::process::Command::new(common::test_python())
        .arg(repo().join("examples/paper_studies/paper_studies.py"))
        .args([
            "--only",
            "fig12",
            "--jobs",
            "2",
            "--bin",
            env!("CARGO_BIN_EXE_gearbox-sim"),
        ])
        .arg(format!("--sweep=fig12={}", reduced.display()))
        .arg(format!("--out={}", dir.join("out").display()))
        .arg(format!("--figures={}", figures.display()))
        .output()
        .expect("run the study script");
    eprintln!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "paper_studies.py failed");
    assert!(figures.join("fig12_wedging_vs_clearance.png").metadata().unwrap().len() > 10_000);
    let numbers: serde_json::Value =
        serde_json::from_slice(&std::fs::read(figures.join("paper_studies_numbers.json")).unwrap()).unwrap();
    let curves = &numbers["fig12"]["curves"];
    // Mean over the six meshes of the share of the analysed cycle wedged, per clearance.
    let pct = |gap: &str| -> Vec<f64> {
        curves[format!("tied gap {gap} mm")]["points"]
            .as_array()
            .unwrap_or_else(|| panic!("no curve for {gap}: {curves}"))
            .iter()
            .map(|p| p["mean_mesh_pct"].as_f64().unwrap())
            .collect()
    };
    let (small, mid, large) = (pct("0.05"), pct("0.50"), pct("0.75"));
    eprintln!("wedged % at clearances 0, 1, 5 mm: 0.05 {small:?}, 0.50 {mid:?}, 0.75 {large:?}");
    for c in [&small, &mid, &large] {
        // Below L (a carrier-ring bearing always in contact): no wedging.
        assert!(c[0] < 0.5, "{c:?}");
        // Beyond H: wedging, on a plateau.
        assert!(c[1] > 10.0 && c[2] > 10.0, "{c:?}");
        assert!((c[2] - c[1]).abs() < 3.0, "no plateau: {c:?}");
    }
    // More wedging for smaller radial gaps.
    for k in 1..3 {
        assert!(
            small[k] > mid[k] + 5.0 && mid[k] > large[k],
            "gap ordering at clearance {k}: {small:?} {mid:?} {large:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
