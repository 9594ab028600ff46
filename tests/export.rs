//! `gearbox-sim export BAG --parquet OUT` (issue 13): the tables read by
//! pyarrow hold what `simulate --csv` wrote for the same run, at the right
//! times, with units in the column names.

mod common;

use std::path::{Path, PathBuf};

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-export-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `gearbox-sim export BAG --parquet OUT`, asserted to succeed; its stdout.
fn export(bag: &Path, out: &Path) -> String {
    let exp = common::bin()
        .arg("export")
        .arg(bag)
        .arg("--parquet")
        .arg(out)
        .output()
        .unwrap();
    assert!(exp.status.success(), "{}", String::from_utf8_lossy(&exp.stderr));
    String::from_utf8_lossy(&exp.stdout).into_owned()
}

/// Runs the pyarrow check `script` with `args`, asserted to pass.
fn pyarrow_check(script: &str, args: &[&Path]) {
    let py = std::process::Command::new(common::test_python())
        .args(["-c", script])
        .args(args)
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "pyarrow check failed:\n{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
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
    let stdout = export(&bag, &out);
    assert!(stdout.contains("ticks.parquet (300 rows)"), "{stdout}");
    pyarrow_check(CHECK, &[&out, &csv]);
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

const CHECK_SENSORS_FAULTS: &str = r#"
import sys, math
import pyarrow.parquet as pq
out = sys.argv[1]
RATE = 4096.0
# Accelerometers: one row per sample at k / rate, one column per channel.
acc = pq.read_table(f"{out}/accelerometers.parquet")
assert acc.schema.names == ["time_s", "sample_index", "side_m_per_s2", "top_m_per_s2"], acc.schema.names
assert str(acc.schema.field("sample_index").type) == "uint64"
a = acc.to_pydict()
n = acc.num_rows
assert abs(n - 9.0 * RATE) <= RATE / 100 + 1, n
i0 = a["sample_index"][0]
assert i0 in (0, 1), i0
for i in range(n):
    assert a["sample_index"][i] == i0 + i, (i, a["sample_index"][i])
    assert abs(a["time_s"][i] - (i0 + i) / RATE) < 1e-12, i
assert all(math.isfinite(x) for x in a["top_m_per_s2"])
assert max(abs(x) for x in a["side_m_per_s2"]) > 0
assert b"gearbox_sim.accelerometers" in acc.schema.metadata
# Tacho: the true carrier angle per recorded tick (100 Hz), wrapped, as in ticks.
ticks = pq.read_table(f"{out}/ticks.parquet").to_pydict()
tach = pq.read_table(f"{out}/tacho.parquet").to_pydict()
assert len(tach["time_s"]) == len(ticks["time_s"]) == 900, (len(tach["time_s"]), len(ticks["time_s"]))
w = tach["carrier_speed_rad_per_s"][0]
assert abs(w - 2 * math.pi * 34.0 / 68) < 1e-9, w
for k in range(0, 900, 50):
    assert abs(tach["time_s"][k] - ticks["time_s"][k]) < 1e-12
    d = (tach["carrier_angle_rad"][k] - ticks["carrier_angle_rad"][k]) % (2 * math.pi)
    assert min(d, 2 * math.pi - d) < 1e-9, (k, d)
    assert 0 <= tach["carrier_angle_rad"][k] < 2 * math.pi
# Pulses: once per carrier turn (2 s) where the angle passes the mark (0), and per sun turn.
pul = pq.read_table(f"{out}/tacho_pulses.parquet").to_pydict()
car = [t for t, s in zip(pul["time_s"], pul["shaft"]) if s == "carrier"]
sun = [t for t, s in zip(pul["time_s"], pul["shaft"]) if s == "sun"]
assert len(car) == 4, car
for t in car:
    turns = w * t / (2 * math.pi)
    assert abs(turns - round(turns)) < 1e-6, (t, turns)
assert tach["carrier_revolutions"][-1] == 4
ratio = 1 + 68 / 16
assert len(sun) == math.floor(9.0 * w * ratio / (2 * math.pi)), (len(sun), sun[:3])
# Faults: the scenario's crack from 1 s at 0.1, growing to 0.5 over 2..8 s, as recorded.
fl = pq.read_table(f"{out}/faults.parquet").to_pydict()
crack = [(t, s, on, act) for t, nm, s, on, act in
         zip(fl["time_s"], fl["name"], fl["severity"], fl["onset_s"], fl["active"]) if nm == "sun_crack"]
assert {k for k, nm in zip(fl["kind"], fl["name"]) if nm == "sun_crack"} == {"crack"}
assert all(g == "sun" and t == 3 for g, t, nm in zip(fl["gear"], fl["tooth"], fl["name"]) if nm == "sun_crack")
assert crack[0][0] == 0.0 and crack[0][1] == 0.1 and crack[0][2] == 1.0 and crack[0][3] is False, crack[0]
sev = [s for t, s, _, _ in crack]
assert sev == sorted(sev) and sev[-1] > 0.45, sev
assert len(crack) > 30, len(crack)
assert "carrier_ring_clearance" in fl["kind"], set(fl["kind"])
# Per-tick labels from the same topic: 0 before the onset, then 0.1, then growing.
lab = ticks["fault.sun_crack.severity"]
tt = ticks["time_s"]
for t, s, act in zip(tt, lab, ticks["faults.active_n"]):
    if t < 1.0 - 1e-9:
        assert s == 0.0 and act == 0, (t, s, act)
    elif t <= 2.0 + 1e-9:
        assert s == 0.1, (t, s)
assert lab == sorted(lab) and lab[-1] == sev[-1], (lab[-1], sev[-1])
assert ticks["faults.active_n"][-1] == 2
assert ticks["faults.max_severity"][-1] == max(lab[-1], ticks["fault.clearance.carrier_ring.severity"][-1])
# This scenario leaves the torque alone: the configured one.
assert all(x == 1.8e5 for x in ticks["carrier_torque_n_m"])
# Tooth contacts: indices within the tooth counts; one or two pairs.
for j in (1, 2, 3):
    s0 = ticks[f"planet_{j}.sun.pair_0.sun_tooth"]
    assert all(0 <= x < 16 for x in s0)
    assert all(0 <= x < 26 for x in ticks[f"planet_{j}.ring.pair_0.planet_tooth"])
    assert all(0 <= x < 68 for x in ticks[f"planet_{j}.ring.pair_0.ring_tooth"])
    two = ticks[f"planet_{j}.sun.pair_1.sun_tooth"]
    assert any(x is None for x in two) and any(x is not None for x in two)
print("sensors and faults ok")
"#;

#[test]
fn export_has_accelerometers_tacho_fault_labels_and_tooth_contacts() {
    let d = tempdir("sensors");
    let (bag, out) = (d.join("bag"), d.join("tables"));
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/launch_configs/scenarios/fault_growth.yaml"
    );
    let run = common::bin()
        .args([
            "simulate",
            "--duration",
            "9",
            "--record-rate-hz",
            "100",
            "--scenario",
            scenario,
        ])
        .arg("--output")
        .arg(&bag)
        .args([
            "--ros-args",
            "-p",
            "simulation.vibration_sample_rate_hz:=4096.0",
            "-p",
            "sensors.accelerometers.top.angle_deg:=90.0",
            "-p",
            "sensors.accelerometers.side.angle_deg:=0.0",
            "-p",
            "sensors.accelerometers.side.direction:=tangential",
            "-p",
            "sensors.tacho.sun_pulses:=true",
        ])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = export(&bag, &out);
    for t in [
        "accelerometers",
        "tacho",
        "tacho_pulses",
        "faults",
        "ticks",
        "vibration",
    ] {
        assert!(stdout.contains(&format!("{t}.parquet")), "{t}: {stdout}");
    }
    pyarrow_check(CHECK_SENSORS_FAULTS, &[&out]);
    let _ = std::fs::remove_dir_all(&d);
}
