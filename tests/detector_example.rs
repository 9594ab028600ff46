//! Issue 13, "a worked detector example": examples/detector_crack.py runs
//! the shipped sweep launch_configs/sweeps/detector_crack.yaml through this
//! binary (sweep, then export of every case), computes the spectrum line at
//! the sun fault frequency N f_m / Z_s and its harmonic per case, and the
//! feature must separate healthy from cracked runs as the severity grows.

mod common;

#[test]
fn issue13_detector_example_separates_cracked_from_healthy_runs() {
    let out = std::env::temp_dir().join(format!("gearbox-detector-example-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/detector_crack.py");
    let run = std::process::Command::new(common::test_python())
        .arg(script)
        .args(["--binary", env!("CARGO_BIN_EXE_gearbox-sim")])
        .arg("--out")
        .arg(&out)
        .arg("--plot")
        .arg(out.join("detector_example.png"))
        .output()
        .expect("python");
    let stdout = String::from_utf8_lossy(&run.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&run.stderr));
    assert!(run.status.success(), "examples/detector_crack.py failed");
    assert!(out.join("detector_example.png").is_file());
    let rows: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("features.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 20, "every case of the sweep");
    let at = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap();
    // The labels come from the export (faults topic), not from the script's inputs.
    let mut severities: Vec<f64> = rows.iter().map(|r| at(r, "severity")).collect();
    severities.sort_by(f64::total_cmp);
    severities.dedup();
    assert_eq!(severities, [0.0, 0.1, 0.2, 0.3, 0.4]);
    for r in rows {
        assert!((at(r, "fault_hz") - 6.375).abs() < 1e-9, "{r}");
        assert_eq!(r["carrier_turns"], 4, "{r}");
    }
    let feature = |s: f64| -> Vec<f64> {
        rows.iter()
            .filter(|r| at(r, "severity") == s)
            .map(|r| at(r, "line_feature_m_per_s2"))
            .collect()
    };
    let healthy_max = feature(0.0).into_iter().fold(0.0, f64::max);
    // Beyond the smallest severity every cracked run is above every healthy one.
    for &s in &severities[2..] {
        let min = feature(s).into_iter().fold(f64::INFINITY, f64::min);
        assert!(
            min > healthy_max,
            "severity {s}: smallest feature {min:.3e} not above the largest healthy {healthy_max:.3e}"
        );
    }
    // And the feature grows with the severity (median over torques and seeds).
    let median = |s: f64| {
        let mut v = feature(s);
        v.sort_by(f64::total_cmp);
        0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
    };
    let medians: Vec<f64> = severities.iter().map(|&s| median(s)).collect();
    assert!(
        medians.windows(2).all(|w| w[1] > w[0]),
        "not monotone in severity: {medians:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}
