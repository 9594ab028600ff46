//! `gearbox-sim sweep` and `sweep-merge` (issue 13): shards give the same
//! manifest as one run, a rerun resumes, a failing case is recorded and the
//! rest complete, random samples are deterministic per seed; the Parquet
//! manifest read back with pyarrow.

mod common;

use gearbox_sim::sweep::{Plan, Shard};
use std::path::{Path, PathBuf};
use std::process::Output;

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-sweep-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(path: &Path, text: &str) -> PathBuf {
    std::fs::write(path, text).unwrap();
    path.into()
}

fn run(args: &[&str]) -> Output {
    let out = common::bin().args(args).output().expect("run gearbox-sim");
    eprintln!(
        "$ gearbox-sim {}\n{}{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(out.status.success(), "gearbox-sim {args:?} failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

const GRID: &str = "duration_s: 0.2
seed: 3
grid:
  operating.carrier_torque_n_m: [9.0e4, 1.8e5]
  mesh_stiffness.variation: [rectangular, constant]
  sun_mesh.backlash_mm: [0.3, 0.482]
";

/// The manifest's header and rows as text, without the wall time column.
fn rows(csv_path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(csv_path).unwrap_or_else(|e| panic!("{}: {e}", csv_path.display()));
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let wall = header
        .iter()
        .position(|h| h == "wall_time_s")
        .expect("wall_time_s column");
    let mut out = vec![header];
    for rec in r.records() {
        out.push(rec.unwrap().iter().map(String::from).collect());
    }
    for row in &mut out {
        row.remove(wall);
    }
    out
}

#[test]
fn two_shards_merge_to_the_unsharded_manifest() {
    let d = tempdir("shards");
    let file = write(&d.join("grid.yaml"), GRID);
    let (one, sharded) = (d.join("one"), d.join("sharded"));
    let f = file.to_str().unwrap();
    ok(&["sweep", f, "--output", one.to_str().unwrap(), "--jobs", "2"]);
    for i in 0..2 {
        ok(&[
            "sweep",
            f,
            "--output",
            sharded.to_str().unwrap(),
            "--jobs",
            "1",
            "--shard",
            &format!("{i}/2"),
        ]);
    }
    // Case k is in shard k mod 2.
    let shard0 = rows(&sharded.join("manifest.shard-0-of-2.csv"));
    let cases0: Vec<&str> = shard0[1..].iter().map(|r| r[0].as_str()).collect();
    assert_eq!(cases0, ["0", "2", "4", "6"]);
    ok(&["sweep-merge", sharded.to_str().unwrap()]);
    let (a, b) = (rows(&one.join("manifest.csv")), rows(&sharded.join("manifest.csv")));
    assert_eq!(a.len(), 9, "header and 8 cases");
    assert_eq!(a, b);
    assert_eq!(
        a[0],
        [
            "case",
            "operating.carrier_torque_n_m",
            "mesh_stiffness.variation",
            "sun_mesh.backlash_mm",
            "seed",
            "bag",
            "status",
            "error",
            "wedging_events",
            "faults",
            "scenario",
            "sweep_sha256",
            "sweep_cases"
        ]
    );
    // Grid order: the last parameter fastest.
    assert_eq!(a[2][1..4], ["90000.0", "rectangular", "0.482"]);
    assert_eq!(a[5][1..4], ["180000.0", "rectangular", "0.3"]);
    for r in &a[1..] {
        assert_eq!(r[6], "ok", "{r:?}");
        let bag = one.join(&r[5]);
        assert!(bag.join("metadata.yaml").is_file(), "{}", bag.display());
    }
    // Each bag has the case's parameters and seed.
    let info = run(&["info", one.join("bags/case_00005").to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["seed"].as_str(), Some(a[6][4].as_str()));
    let cfg = std::fs::read_to_string(one.join("bags/case_00005/metadata.yaml")).unwrap();
    assert!(cfg.contains("\\\"carrier_torque_n_m\\\":180000.0"), "{cfg}");

    // The merge refuses duplicates, gaps and other sweeps.
    let dup = run(&[
        "sweep-merge",
        one.join("manifest.csv").to_str().unwrap(),
        sharded.join("manifest.shard-0-of-2.csv").to_str().unwrap(),
        "--output",
        d.join("dup").to_str().unwrap(),
    ]);
    assert!(!dup.status.success());
    assert!(String::from_utf8_lossy(&dup.stderr).contains("case 0 is in both"));
    let gap = run(&[
        "sweep-merge",
        sharded.join("manifest.shard-1-of-2.csv").to_str().unwrap(),
        "--output",
        d.join("gap").to_str().unwrap(),
    ]);
    assert!(!gap.status.success());
    assert!(String::from_utf8_lossy(&gap.stderr).contains("4 of 8 cases missing (cases 0, 2, 4, 6)"));
    let other = write(&d.join("other.yaml"), &GRID.replace("seed: 3", "seed: 4"));
    let o = d.join("other");
    ok(&[
        "sweep",
        other.to_str().unwrap(),
        "--output",
        o.to_str().unwrap(),
        "--shard",
        "0/2",
    ]);
    let mixed = run(&[
        "sweep-merge",
        sharded.join("manifest.shard-1-of-2.csv").to_str().unwrap(),
        o.join("manifest.shard-0-of-2.csv").to_str().unwrap(),
        "--output",
        d.join("mixed").to_str().unwrap(),
    ]);
    assert!(!mixed.status.success());
    assert!(String::from_utf8_lossy(&mixed.stderr).contains("is from another sweep"));
    // Nor does a sweep run into the directory of another.
    let into = run(&["sweep", other.to_str().unwrap(), "--output", one.to_str().unwrap()]);
    assert!(!into.status.success());
    assert!(String::from_utf8_lossy(&into.stderr).contains("holds another sweep"));

    // The Parquet manifest, read by pyarrow, holds the CSV's rows with typed columns.
    let script = r#"
import sys, csv, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1])
rows = list(csv.DictReader(open(sys.argv[2])))
assert t.num_rows == len(rows) == 8, t.num_rows
s = t.schema
assert str(s.field("operating.carrier_torque_n_m").type) == "double", s
assert str(s.field("mesh_stiffness.variation").type) == "string", s
assert str(s.field("seed").type) == "uint64", s
assert str(s.field("case").type) == "int64", s
d = t.to_pydict()
for i, r in enumerate(rows):
    assert d["case"][i] == int(r["case"])
    assert d["operating.carrier_torque_n_m"][i] == float(r["operating.carrier_torque_n_m"])
    assert d["mesh_stiffness.variation"][i] == r["mesh_stiffness.variation"]
    assert d["seed"][i] == int(r["seed"]), (d["seed"][i], r["seed"])
    assert d["bag"][i] == r["bag"] and d["status"][i] == "ok"
    assert d["wedging_events"][i] == int(r["wedging_events"])
assert t.schema.metadata[b"gearbox_sim.sweep_sha256"].decode() == rows[0]["sweep_sha256"]
print("parquet manifest ok")
"#;
    for dir in [&one, &sharded] {
        let out = std::process::Command::new(common::test_python())
            .args(["-c", script])
            .arg(dir.join("manifest.parquet"))
            .arg(dir.join("manifest.csv"))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "pyarrow: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_rerun_skips_completed_cases_and_redoes_cut_ones() {
    let d = tempdir("resume");
    let file = write(
        &d.join("grid.yaml"),
        "duration_s: 0.2\ngrid:\n  operating.carrier_torque_n_m: [9.0e4, 1.2e5, 1.5e5, 1.8e5]\n",
    );
    let out = d.join("out");
    let args = [
        "sweep",
        file.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ];
    ok(&args);
    let first = rows(&out.join("manifest.csv"));
    let mtime = |p: PathBuf| std::fs::metadata(p).unwrap().modified().unwrap();
    let bag1 = out.join("bags/case_00001/case_00001_0.mcap");
    let before = mtime(bag1.clone());
    let err = ok(&args);
    assert!(err.contains("4 cases, 0 to run (4 done before)"), "{err}");
    assert_eq!(mtime(bag1.clone()), before, "a completed case ran again");
    assert_eq!(rows(&out.join("manifest.csv")), first);
    // As a kill leaves it: case 2 half recorded, case 3 recorded but without its row.
    std::fs::remove_dir_all(out.join("bags/case_00002")).unwrap();
    std::fs::remove_file(out.join("rows/case_00002.json")).unwrap();
    std::fs::create_dir_all(out.join(".partial/case_00002")).unwrap();
    std::fs::write(out.join(".partial/case_00002/case_00002_0.mcap"), b"\x89MCAP0\r\n cut").unwrap();
    std::fs::remove_file(out.join("rows/case_00003.json")).unwrap();
    let err = ok(&args);
    assert!(err.contains("4 cases, 2 to run (2 done before)"), "{err}");
    assert_eq!(mtime(bag1), before);
    assert!(!out.join(".partial/case_00002").exists());
    assert_eq!(rows(&out.join("manifest.csv")), first);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_failing_case_is_recorded_and_the_others_complete() {
    let d = tempdir("failing");
    // contact_ratio must be in [1, 2]: the middle case is invalid.
    let file = write(
        &d.join("grid.yaml"),
        "duration_s: 0.2\ngrid:\n  sun_mesh.contact_ratio: [1.5, 2.5, 1.7]\n",
    );
    let out = d.join("out");
    let r = run(&[
        "sweep",
        file.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    assert!(!r.status.success(), "a sweep with a failed case exits non-zero");
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(stderr.contains("2 of 3 cases ok, 1 failed"), "{stderr}");
    let m = rows(&out.join("manifest.csv"));
    let col = |name: &str| m[0].iter().position(|h| h == name).unwrap();
    assert_eq!(m.len(), 4);
    for (i, r) in m[1..].iter().enumerate() {
        if i == 1 {
            assert_eq!(r[col("status")], "failed", "{r:?}");
            assert_eq!(r[col("bag")], "");
            assert!(
                r[col("error")].contains("sun_mesh.contact_ratio = 2.5: must be in [1, 2]"),
                "the error names the field and the bound: {r:?}"
            );
            assert!(!out.join("bags/case_00001").exists());
        } else {
            assert_eq!(r[col("status")], "ok", "{r:?}");
            assert_eq!(r[col("error")], "");
            assert!(out.join(&r[col("bag")]).join("metadata.yaml").is_file());
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

const RANDOM: &str = "duration_s: 0.2
seed: SEED
random:
  cases: 20
  parameters:
    operating.carrier_torque_n_m: {uniform: [9.0e4, 1.8e5]}
    sun_mesh.mean_stiffness_n_per_m: {log_uniform: [2.0e9, 6.0e9]}
    mesh_stiffness.variation: {choice: [rectangular, constant]}
";

#[test]
fn a_random_sample_is_deterministic_per_seed() {
    let d = tempdir("random");
    let load = |seed: u64, name: &str| {
        let p = write(&d.join(name), &RANDOM.replace("SEED", &seed.to_string()));
        Plan::load(&p).unwrap()
    };
    let (a, b, c) = (load(7, "a.yaml"), load(7, "b.yaml"), load(8, "c.yaml"));
    assert_eq!(a.cases, b.cases);
    assert_ne!(a.cases, c.cases);
    assert_eq!(a.sha256, b.sha256);
    assert_ne!(a.sha256, c.sha256);
    let num = |v: &serde_yaml_ng::Value| v.as_f64().unwrap();
    let mut kinds = std::collections::BTreeSet::new();
    for case in &a.cases {
        assert!((9.0e4..=1.8e5).contains(&num(&case.values[0])));
        assert!((2.0e9..=6.0e9).contains(&num(&case.values[1])));
        kinds.insert(case.values[2].as_str().unwrap().to_string());
    }
    assert_eq!(kinds.len(), 2, "both choices drawn in 20 cases");
    // Log-uniform: about half the draws below the geometric mean.
    let below = a
        .cases
        .iter()
        .filter(|c| num(&c.values[1]) < (2.0e9f64 * 6.0e9).sqrt())
        .count();
    assert!((4..=16).contains(&below), "{below} of 20 below the geometric mean");
    // A case does not depend on how many there are.
    let more = write(
        &d.join("more.yaml"),
        &RANDOM.replace("SEED", "7").replace("cases: 20", "cases: 30"),
    );
    assert_eq!(Plan::load(&more).unwrap().cases[..20], a.cases[..]);
    // The sample is fixed by the seed, on every machine (ChaCha8, splitmix64 case seeds).
    assert_eq!(
        gearbox_sim::sweep::plan::yaml_text(&a.cases[0].values[0]),
        "136595.3327376276",
        "the seeded sample changed: datasets made before are no longer reproducible"
    );
    // The run: the manifest holds the drawn values as the bag recorded them.
    let out = d.join("out");
    let p = d.join("a.yaml");
    let few = write(&p, &RANDOM.replace("SEED", "7").replace("cases: 20", "cases: 2"));
    ok(&["sweep", few.to_str().unwrap(), "--output", out.to_str().unwrap()]);
    let m = rows(&out.join("manifest.csv"));
    let plan = Plan::load(&few).unwrap();
    for (r, case) in m[1..].iter().zip(&plan.cases) {
        assert_eq!(r[1], gearbox_sim::sweep::plan::yaml_text(&case.values[0]));
        let meta = std::fs::read_to_string(out.join(&r[5]).join("metadata.yaml")).unwrap();
        let torque = format!("\\\"carrier_torque_n_m\\\":{}", r[1]);
        assert!(meta.contains(&torque), "{torque} not in the bag's config");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_sweep_files_are_refused_naming_the_field() {
    let d = tempdir("bad");
    let cases = [
        (
            "duration_s: 0.2\ngrid:\n  operating.torque_n_m: [1.0]\n",
            "`grid.operating.torque_n_m` no such parameter",
        ),
        (
            "duration_s: -1\ngrid:\n  operating.carrier_torque_n_m: [1.0]\n",
            "`duration_s` -1 must be a positive",
        ),
        ("duration_s: 1\n", "give exactly one of `grid` and `random`"),
        (
            "duration_s: 1\ngrid:\n  operating.carrier_torque_n_m: []\n",
            "is an empty list",
        ),
        (
            "duration_s: 1\nrandom:\n  cases: 2\n  parameters:\n    sun_mesh.backlash_mm: {log_uniform: [0.0, 1.0]}\n",
            "needs finite 0 < lo <= hi",
        ),
        (
            "scenario: x.yaml\ngrid:\n  operating.carrier_torque_n_m: [1.0]\n",
            "`scenario` cannot read",
        ),
        // Issue 31: this count sized the case list first (an abort).
        (
            "duration_s: 1\nrandom:\n  cases: 171798691840\n  parameters:\n    sun_mesh.backlash_mm: {uniform: [0.1, 1.0]}\n",
            "is 171798691840, more than the 1000000 cases a sweep may make",
        ),
        (
            "grid:\n  operating.carrier_torque_n_m: [1.0]\n",
            "`duration_s` is missing",
        ),
        (
            "duration_s: 1\ncompression: gzip\ngrid:\n  operating.carrier_torque_n_m: [1.0]\n",
            "compression: unknown variant `gzip`, expected one of `zstd`, `lz4`, `none`",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let f = write(&d.join(format!("bad{i}.yaml")), text);
        let r = run(&[
            "sweep",
            f.to_str().unwrap(),
            "--output",
            d.join("out").to_str().unwrap(),
        ]);
        assert!(!r.status.success());
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(want), "{text}: {err}");
        assert!(
            err.contains(&f.display().to_string()),
            "the error names the file: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn shard_auto_reads_slurm_and_kubernetes() {
    let env = |vars: &'static [(&'static str, &'static str)]| {
        move |k: &str| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
    };
    let s = Shard::auto(
        env(&[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "4")]),
        None,
    )
    .unwrap();
    assert_eq!(s, Shard::new(3, 4).unwrap());
    // An array 1-4: the first task is shard 0.
    let s = Shard::auto(
        env(&[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]),
        None,
    )
    .unwrap();
    assert_eq!(s, Shard::new(0, 4).unwrap());
    let s = Shard::auto(env(&[("JOB_COMPLETION_INDEX", "2")]), Some(5)).unwrap();
    assert_eq!(s, Shard::new(2, 5).unwrap());
    let e = Shard::auto(env(&[("JOB_COMPLETION_INDEX", "2")]), None).unwrap_err();
    assert!(e.to_string().contains("give --shards N"), "{e}");
    let e = Shard::auto(env(&[("JOB_COMPLETION_INDEX", "5")]), Some(5)).unwrap_err();
    assert!(
        e.to_string().contains("gives shard 5, but there are only 5 shards"),
        "{e}"
    );
    assert!(Shard::auto(env(&[]), Some(2)).is_err());
    assert_eq!(Shard::parse("1/3").unwrap(), Shard::new(1, 3).unwrap());
    for bad in ["3/3", "1", "a/2", "0/0"] {
        assert!(Shard::parse(bad).is_err(), "{bad}");
    }
}

#[test]
fn fault_severities_sweep_and_label_the_cases() {
    let d = tempdir("faults");
    let file = write(
        &d.join("faults.yaml"),
        "duration_s: 0.2
set:
  faults.crack1.kind: crack
  faults.crack1.gear: sun
  faults.crack1.tooth: 3
grid:
  faults.crack1.severity: [0.0, 0.3, 1.5]
",
    );
    let out = d.join("out");
    let r = run(&["sweep", file.to_str().unwrap(), "--output", out.to_str().unwrap()]);
    assert!(!r.status.success(), "severity 1.5 is outside [0, 1)");
    let m = rows(&out.join("manifest.csv"));
    let col = |name: &str| m[0].iter().position(|h| h == name).unwrap();
    assert_eq!(m[0][1], "faults.crack1.severity");
    assert_eq!(
        [&m[1][col("status")], &m[2][col("status")], &m[3][col("status")]],
        ["ok", "ok", "failed"]
    );
    assert!(m[3][col("error")].contains("crack1"), "{:?}", m[3]);
    let labels: serde_json::Value = serde_json::from_str(&m[2][col("faults")]).unwrap();
    assert_eq!(labels[0]["name"], "crack1", "{labels}");
    assert_eq!(labels[0]["severity"], 0.3, "{labels}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A sweep file's `compression` reaches every case's bag.
#[test]
fn a_sweep_file_chooses_the_compression_of_its_bags() {
    let d = tempdir("compression");
    for (key, want) in [("", "zstd"), ("compression: lz4\n", "lz4"), ("compression: none\n", "")] {
        let file = write(
            &d.join("s.yaml"),
            &format!("duration_s: 0.1\n{key}grid:\n  operating.carrier_torque_n_m: [1.8e5]\n"),
        );
        let out = d.join(format!("out-{want}"));
        ok(&["sweep", file.to_str().unwrap(), "--output", out.to_str().unwrap()]);
        let buf = std::fs::read(out.join("bags/case_00000/case_00000_0.mcap")).unwrap();
        let s = mcap::Summary::read(&buf).unwrap().expect("summary");
        assert!(
            !s.chunk_indexes.is_empty() && s.chunk_indexes.iter().all(|c| c.compression == want),
            "{key:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

const SCENARIO_CHECK: &str = r#"
import sys
import pyarrow.parquet as pq
a, b, again = (pq.read_table(f"{d}/ticks.parquet").to_pydict() for d in sys.argv[1:4])
# The scenario's crack, from the recorded faults topic: 0 before 0.1 s, then growing.
sev = a["fault.c.severity"]
assert all(s == 0.0 for t, s in zip(a["time_s"], sev) if t < 0.1 - 1e-9), sev[:120]
assert sev[-1] > 0.35 and sev == sorted(sev), sev[-1]
# Same configuration, other case seed: other turbulence, other forces.
assert a["planet_1.sun.drive_n"] != b["planet_1.sun.drive_n"]
# The scenario's turbulence sets the torque: no (wrong) configured-torque column.
assert "carrier_torque_n_m" not in a
meta = pq.read_schema(f"{sys.argv[1]}/ticks.parquet").metadata
assert b"turbulence" in meta[b"gearbox_sim.scenario_yaml"]
# The same case again: the same run, bit for bit.
assert a["planet_1.sun.drive_n"] == again["planet_1.sun.drive_n"]
print("scenario sweep ok")
"#;

#[test]
fn a_sweep_plays_its_scenario_in_every_case_with_the_case_seed() {
    let d = tempdir("scenario");
    std::fs::create_dir_all(d.join("scenarios")).unwrap();
    write(
        &d.join("scenarios/gust_crack.yaml"),
        "seed: 5
duration_s: 0.4
growth_update_s: 0.01
timeline:
  - turbulence: { at_s: 0.0, intensity: 0.2, time_scale_s: 0.05 }
  - fault: { at_s: 0.1, name: c, kind: crack, gear: sun, tooth: 3, severity: 0.1 }
  - fault_growth: { at_s: 0.2, fault: c, duration_s: 0.15, to_severity: 0.4 }
",
    );
    // Two cases of one configuration: only their seeds differ.
    let file = write(
        &d.join("sweep.yaml"),
        "scenario: scenarios/gust_crack.yaml   # relative to this file; duration from it
seed: 9
grid:
  gravity_enabled: [true, true]
",
    );
    let f = file.to_str().unwrap();
    let (one, two) = (d.join("one"), d.join("two"));
    ok(&["sweep", f, "--output", one.to_str().unwrap(), "--jobs", "2"]);
    ok(&["sweep", f, "--output", two.to_str().unwrap(), "--jobs", "1"]);
    let m = rows(&one.join("manifest.csv"));
    let col = |name: &str| m[0].iter().position(|h| h == name).unwrap();
    let plan = Plan::load(&file).unwrap();
    assert_eq!(plan.duration_secs, 0.4);
    for (k, row) in m[1..].iter().enumerate() {
        assert_eq!(row[col("status")], "ok", "{row:?}");
        assert_eq!(row[col("scenario")], "scenarios/gust_crack.yaml");
        assert_eq!(row[col("seed")], plan.cases[k].seed.to_string());
    }
    let mut tables = Vec::new();
    for (dir, case) in [(&one, 0), (&one, 1), (&two, 0)] {
        let bag = dir.join(format!("bags/case_0000{case}"));
        let out = dir.join(format!("tables_{case}"));
        ok(&["export", bag.to_str().unwrap(), "--parquet", out.to_str().unwrap()]);
        tables.push(out);
    }
    let py = std::process::Command::new(common::test_python())
        .args(["-c", SCENARIO_CHECK])
        .args(&tables)
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    let _ = std::fs::remove_dir_all(&d);
}
