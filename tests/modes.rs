//! Issue 2: Table 3 of the paper, natural frequencies of the example.

mod common;
use gearbox_sim::model::{GearboxModel, ModeKind};

/// Table 3, with translational frequencies listed twice (degenerate pairs).
const TABLE3: [(f64, ModeKind); 18] = {
    use ModeKind::{Rotational as R, Translational as T};
    [
        (42.202, T),
        (42.202, T),
        (69.491, R),
        (301.46, R),
        (305.59, T),
        (305.59, T),
        (700.06, T),
        (700.06, T),
        (1022.4, R),
        (1134.4, T),
        (1134.4, T),
        (1257.0, R),
        (1830.2, T),
        (1830.2, T),
        (1983.0, R),
        (2431.2, T),
        (2431.2, T),
        (2769.9, R),
    ]
};

#[test]
fn table3_every_frequency_within_one_percent_with_the_right_kind() {
    let cfg = common::config_with(&[]);
    let model = GearboxModel::new(cfg.model);
    let m = model.modes();
    let f: Vec<f64> = m.frequencies_hz().collect();
    assert_eq!(f.len(), 18);
    for (i, ((want, kind), (got, got_kind))) in TABLE3.iter().zip(f.iter().zip(&m.kinds)).enumerate() {
        let rel = (got - want).abs() / want;
        assert!(
            rel < 0.01,
            "mode {}: {got:.3} Hz vs Table 3 {want} Hz ({:.2}%)",
            i + 1,
            rel * 100.0
        );
        assert_eq!(got_kind, kind, "mode {} kind", i + 1);
    }
}

#[test]
fn mode_shapes_are_mass_normalised() {
    let model = GearboxModel::new(common::config_with(&[]).model);
    let u = &model.modes().shapes;
    let m = model.mass_diag();
    for a in 0..u.ncols() {
        for b in 0..u.ncols() {
            let s: f64 = (0..m.len()).map(|i| u[(i, a)] * m[i] * u[(i, b)]).sum();
            let want = if a == b { 1.0 } else { 0.0 };
            assert!((s - want).abs() < 1e-9, "U^T M U [{a},{b}] = {s}");
        }
    }
}

#[test]
fn four_equally_spaced_planets_have_planet_modes() {
    // Lin & Parker: N >= 4 adds planet modes (N - 3 per planet DOF set),
    // here 3 of them, with the central members at rest.
    let model = GearboxModel::new(common::config_with(&["planets.count:=4"]).model);
    let kinds = &model.modes().kinds;
    assert_eq!(kinds.len(), 21);
    assert_eq!(kinds.iter().filter(|k| **k == ModeKind::Planet).count(), 3);
    assert_eq!(kinds.iter().filter(|k| **k == ModeKind::Rotational).count(), 6);
    assert_eq!(kinds.iter().filter(|k| **k == ModeKind::Translational).count(), 12);
}

#[test]
fn modes_json_from_the_binary() {
    let out = common::bin().args(["modes", "--json"]).output().unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let a = v.as_array().unwrap();
    assert_eq!(a.len(), 18);
    let mut last = 0.0;
    for (i, m) in a.iter().enumerate() {
        assert_eq!(m["mode"].as_u64().unwrap() as usize, i + 1);
        let f = m["frequency_hz"].as_f64().unwrap();
        assert!(f >= last);
        last = f;
        assert!(matches!(m["kind"].as_str().unwrap(), "rotational" | "translational"));
    }
}

#[test]
fn modal_damping_is_diagonal_in_modal_coordinates() {
    let model = GearboxModel::new(common::config_with(&[]).model);
    let modes = model.modes();
    let m = model.mass_diag();
    let n = m.len();
    let xi = 0.02;
    let c_over_m = modes.damping_over_mass(xi, m);
    let u = &modes.shapes;
    // U^T C U with C = M (M^-1 C) must be diag(2 xi w).
    for a in 0..n {
        for b in 0..n {
            let mut s = 0.0;
            for i in 0..n {
                for j in 0..n {
                    s += u[(i, a)] * m[i] * c_over_m[i * n + j] * u[(j, b)];
                }
            }
            let want = if a == b {
                2.0 * xi * modes.omegas_rad_per_s[a]
            } else {
                0.0
            };
            assert!(
                (s - want).abs() < 1e-6 * (1.0 + want),
                "modal damping [{a},{b}] = {s}, want {want}"
            );
        }
    }
}
