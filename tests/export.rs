//! `gearbox-sim export BAG --parquet OUT` (issue 13): the tables read by
//! pyarrow hold what `simulate --csv` wrote for the same run, at the right
//! times, with units in the column names.

mod common;

use std::path::PathBuf;

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-export-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const CHECK: &str = r#"
import sys, csv, json, math
import pyarrow.parquet as pq
out, csv_path = sys.argv[1], sys.argv[2]
ticks = pq.read_table(f"{out}/ticks.parquet")
vib = pq.read_table(f"{out}/vibration.parquet")
rows = list(csv.DictReader(open(csv_path)))
assert ticks.num_rows == len(rows) == 300, (ticks.num_rows, len(rows))
names = ticks.schema.names
for n in ["time_s", "carrier_angle_rad", "carrier_torque_n_m",
          "planet_1.sun.drive_n", "planet_3.ring.back_n", "planet_2.sun.state",
          "planet_1.ring.radial_gap_closed", "planet_1.sun.radial_closure_m",
          "planet_1.load_sharing", "planet_2.bearing_radial_n", "planet_3.bearing_contact_angle_rad",
          "carrier_ring.bearing_magnitude_n", "sun_ring.bearing_x_n",
          "carrier.x.position_m", "planet_3.u.velocity_m_per_s"]:
    assert n in names, (n, names)
assert str(ticks.schema.field("planet_2.sun.state").type) == "string"
assert str(ticks.schema.field("planet_1.ring.radial_gap_closed").type) == "bool"
t = ticks.to_pydict()
# Ticks at k / 1 kHz, k = 1..300.
for k, ts in enumerate(t["time_s"]):
    assert abs(ts - (k + 1) * 1e-3) < 1e-12, (k, ts)
assert all(x == 1.8e5 for x in t["carrier_torque_n_m"])
# The same numbers as simulate --csv (3 decimals there), and the same states.
worst = 0.0
for k, r in enumerate(rows):
    assert abs(float(r["t_secs"]) - t["time_s"][k]) < 1e-6
    assert abs(float(r["carrier_angle_rad"]) - t["carrier_angle_rad"][k]) < 1e-6
    for j in (1, 2, 3):
        for g in ("sun", "ring"):
            for c in ("drive_n", "back_n"):
                name = f"planet_{j}.{g}.{c}"
                worst = max(worst, abs(float(r[name]) - t[name][k]))
            assert r[f"planet_{j}.{g}.state"] == t[f"planet_{j}.{g}.state"][k]
        assert abs(float(r[f"planet_{j}.bearing_radial_n"]) - t[f"planet_{j}.bearing_radial_n"][k]) < 1e-3
        assert abs(float(r[f"planet_{j}.load_sharing"]) - t[f"planet_{j}.load_sharing"][k]) < 1e-6
    assert abs(float(r["carrier_ring.bearing_n"]) - t["carrier_ring.bearing_magnitude_n"][k]) < 1e-3
assert worst < 1e-3, worst
# A loaded gearbox: the mean sun-mesh force is tens of kN, not zero.
mean = sum(t["planet_1.sun.drive_n"]) / len(rows)
assert 1e4 < mean < 1e6, mean
# Vibration: 10 kHz samples at exact times over the run, finite.
v = vib.to_pydict()
assert vib.schema.names == ["time_s", "accel_x_m_per_s2", "accel_y_m_per_s2"], vib.schema.names
n = vib.num_rows
assert 2990 <= n <= 3000, n
for i in range(1, n):
    assert abs(v["time_s"][i] - v["time_s"][i - 1] - 1e-4) < 1e-12, i
assert all(math.isfinite(x) for x in v["accel_x_m_per_s2"])
assert max(abs(x) for x in v["accel_y_m_per_s2"]) > 0
# The footer says where the data came from.
meta = ticks.schema.metadata
cfg = json.loads(meta[b"gearbox_sim.config_json"])
assert cfg["model"]["carrier_torque_n_m"] == 1.8e5
assert meta[b"gearbox_sim.seed"] == b"11"
assert meta[b"gearbox_sim.version"].startswith(b"gearbox-sim ")
print("export ok")
"#;

#[test]
fn export_matches_the_simulate_csv_of_the_same_run() {
    let d = tempdir("csv");
    let (bag, csv, out) = (d.join("bag"), d.join("ticks.csv"), d.join("tables"));
    let run = common::bin()
        .args(["simulate", "--duration", "0.3", "--seed", "11", "--csv"])
        .arg(&csv)
        .arg("--output")
        .arg(&bag)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let exp = common::bin()
        .arg("export")
        .arg(&bag)
        .arg("--parquet")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&exp.stdout);
    assert!(exp.status.success(), "{}", String::from_utf8_lossy(&exp.stderr));
    assert!(stdout.contains("ticks.parquet (300 rows)"), "{stdout}");
    let py = std::process::Command::new(common::test_python())
        .args(["-c", CHECK])
        .arg(&out)
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "pyarrow check failed:\n{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn export_of_a_bag_without_telemetry_says_what_it_has() {
    let d = tempdir("empty");
    let bag = d.join("bag");
    // Only /clock recorded.
    let run = common::bin()
        .args(["simulate", "--duration", "0.05", "--include", "/clock", "--output"])
        .arg(&bag)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let exp = common::bin()
        .arg("export")
        .arg(&bag)
        .arg("--parquet")
        .arg(d.join("t"))
        .output()
        .unwrap();
    assert!(!exp.status.success());
    let err = String::from_utf8_lossy(&exp.stderr);
    assert!(
        err.contains("no topic to export") && err.contains("/clock (rosgraph_msgs/msg/Clock)"),
        "{err}"
    );
    let missing = common::bin()
        .args(["export", "/nonexistent/bag", "--parquet"])
        .arg(d.join("u"))
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/bag"));
    let _ = std::fs::remove_dir_all(&d);
}
