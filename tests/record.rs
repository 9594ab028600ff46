//! Issue 4: the recorder. Real files throughout; read back by the PyPI
//! `mcap` + `mcap-ros2-support` readers (decoding from the embedded schema
//! text) and by the Rust mcap crate.

mod common;
use gearbox_sim::record::{
    self, BagWriter, OnWriteError, Qos, RecordError, RecordOptions, RunInfo, SinkOptions, TelemetryRecorder,
};
use gearbox_sim::ros::wire::{self, Float64, Message};
use gearbox_sim::sim::{NoHandler, Simulation};
use gearbox_sim::telemetry::Sample;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-rec-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn python(args: &[&str]) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/record_decode.py");
    let out = Command::new("python3")
        .arg(script)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "record_decode.py {args:?} failed (needs `pip install mcap mcap-ros2-support`, see .ci/run):\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON from record_decode.py")
}

fn expected_line(topic: &str, t_ns: u64, msg: &impl serde::Serialize) -> String {
    serde_json::json!({ "topic": topic, "log_time": t_ns, "publish_time": t_ns, "msg": msg }).to_string()
}

/// Records `ticks` ticks of the paper example into `dir`, with a command
/// topic written every 10 ticks; returns the expected messages as JSON lines.
fn record_run(dir: &Path, ticks: u64, opts: RecordOptions, sink: SinkOptions) -> (Vec<String>, record::BagSummary) {
    let cfg = common::config_with(&[]);
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut rec = TelemetryRecorder::create(
        dir,
        record::dof_names(sim.model()),
        RunInfo::for_config(&cfg, 7),
        sink.clone(),
        opts,
    )
    .unwrap();
    let cmd = rec
        .add_topic::<Float64>("carrier_torque_command", Qos::DEFAULT)
        .unwrap();
    let mut s = Sample::for_model(sim.model());
    let mut lines = Vec::new();
    let topics: Vec<String> = record::TELEMETRY_TOPICS.iter().map(|t| sink.topic(t)).collect();
    for k in 0..ticks {
        sim.advance_tick(&mut NoHandler).unwrap();
        sim.fill_sample(&mut s);
        if rec.record(&s).unwrap() {
            let m = rec.messages();
            let t_ns = m.tooth_forces.header.stamp.as_nanos() as u64;
            let clock = wire::Clock {
                clock: m.tooth_forces.header.stamp,
            };
            let vals = [
                serde_json::to_value(&m.tooth_forces).unwrap(),
                serde_json::to_value(&m.bearing_loads).unwrap(),
                serde_json::to_value(&m.mesh_states).unwrap(),
                serde_json::to_value(&m.state).unwrap(),
                serde_json::to_value(clock).unwrap(),
            ];
            for (topic, v) in topics.iter().zip(vals) {
                if sink.wants(topic) {
                    lines.push(expected_line(topic, t_ns, &v));
                }
            }
        }
        if k % 10 == 0 {
            let t_ns = (s.t_secs * 1e9).round() as u64;
            let msg = Float64 { data: 180e3 + k as f64 };
            rec.write_message(cmd, t_ns, &msg).unwrap();
            lines.push(expected_line(&sink.topic("carrier_torque_command"), t_ns, &msg));
        }
    }
    (lines, rec.finish().unwrap())
}

#[test]
fn python_reader_decodes_every_message_as_published() {
    let dir = tmp("python");
    // Split by simulated time so the comparison spans several files.
    let opts = RecordOptions {
        max_file_duration_ns: Some(40_000_000),
        sync_on_flush: false,
        ..Default::default()
    };
    let (lines, summary) = record_run(&dir, 100, opts, SinkOptions::default());
    assert_eq!(summary.files.len(), 3);
    assert_eq!(summary.message_count, lines.len() as u64);
    assert_eq!(summary.lost_messages, 0);
    let expected = dir.join("expected.jsonl");
    std::fs::File::create(&expected)
        .unwrap()
        .write_all((lines.join("\n") + "\n").as_bytes())
        .unwrap();
    let out = python(&["compare", dir.to_str().unwrap(), expected.to_str().unwrap()]);
    assert_eq!(out["compared"].as_u64(), Some(lines.len() as u64));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mcap_structure_and_metadata_yaml() {
    let dir = tmp("structure");
    let sink = SinkOptions {
        namespace: "/gb".into(),
        exclude: vec!["*/state".into()],
        ..Default::default()
    };
    let opts = RecordOptions {
        sync_on_flush: false,
        ..Default::default()
    };
    let (lines, summary) = record_run(&dir, 50, opts, sink);
    assert_eq!(summary.files.len(), 1);
    let buf = std::fs::read(&summary.files[0]).unwrap();
    let name = dir.file_name().unwrap().to_str().unwrap();
    assert_eq!(
        summary.files[0].file_name().unwrap().to_str().unwrap(),
        format!("{name}_0.mcap")
    );
    // Header profile.
    let first = mcap::read::LinearReader::new(&buf).unwrap().next().unwrap().unwrap();
    assert!(matches!(first, mcap::records::Record::Header(h) if h.profile == "ros2"));
    let s = mcap::Summary::read(&buf).unwrap().expect("summary");
    let stats = s.stats.as_ref().expect("statistics");
    assert_eq!(stats.message_count, lines.len() as u64);
    assert_eq!(
        (stats.message_start_time, stats.message_end_time),
        (1_000_000, 50_000_000)
    );
    assert!(stats.chunk_count >= 1 && !s.chunk_indexes.is_empty());
    assert!(s
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd" && c.message_index_length > 0));
    let mut topics: Vec<(String, String)> = s
        .channels
        .values()
        .map(|c| (c.topic.clone(), c.schema.as_ref().unwrap().name.clone()))
        .collect();
    topics.sort();
    assert_eq!(
        topics,
        [
            ("/clock", "rosgraph_msgs/msg/Clock"),
            ("/gb/bearing_loads", "gearbox_msgs/msg/BearingLoads"),
            ("/gb/carrier_torque_command", "std_msgs/msg/Float64"),
            ("/gb/mesh_states", "gearbox_msgs/msg/MeshStates"),
            ("/gb/tooth_forces", "gearbox_msgs/msg/ToothForces"),
        ]
        .map(|(a, b)| (a.to_string(), b.to_string()))
    );
    for c in s.channels.values() {
        let schema = c.schema.as_ref().unwrap();
        assert_eq!(c.message_encoding, "cdr");
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(
            std::str::from_utf8(&schema.data).unwrap(),
            gearbox_sim::msgdef::schema_text(&schema.name).unwrap()
        );
        let qos: serde_yaml_ng::Value = serde_yaml_ng::from_str(&c.metadata["offered_qos_profiles"]).unwrap();
        // REP 2016 hash (tests/type_hashes.rs: equal to rosidl's).
        assert_eq!(
            c.metadata["topic_type_hash"],
            gearbox_sim::ros::type_description::type_hash(&schema.name).unwrap(),
            "{}",
            c.topic
        );
        let reliability = if c.topic == "/clock" { 2 } else { 1 };
        assert_eq!(qos[0]["reliability"].as_u64(), Some(reliability), "{}", c.topic);
        assert_eq!(
            stats.channel_message_counts[&c.id],
            lines
                .iter()
                .filter(|l| l.contains(&format!("\"topic\":\"{}\"", c.topic)))
                .count() as u64
        );
    }
    // Attachment and metadata records.
    let cfg = common::config_with(&[]);
    assert_eq!(s.attachment_indexes.len(), 1);
    let a = mcap::read::attachment(&buf, &s.attachment_indexes[0]).unwrap();
    assert_eq!(a.name, "gearbox_sim/config.json");
    assert_eq!(a.data.as_ref(), serde_json::to_string(&cfg).unwrap().as_bytes());
    let metas: BTreeMap<String, BTreeMap<String, String>> = s
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(&buf, i).unwrap())
        .map(|m| (m.name, m.metadata))
        .collect();
    assert_eq!(metas["gearbox_sim"]["gearbox_sim.seed"], "7");
    assert!(metas["gearbox_sim"]["gearbox_sim.version"].starts_with("gearbox-sim "));
    let ser: serde_yaml_ng::Value = serde_yaml_ng::from_str(&metas["rosbag2"]["serialized_metadata"]).unwrap();
    assert_eq!(ser["message_count"].as_u64(), Some(lines.len() as u64));
    assert_eq!(ser["version"].as_u64(), Some(8));
    // metadata.yaml.
    let y: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap()).unwrap();
    let b = &y["rosbag2_bagfile_information"];
    assert_eq!(b["storage_identifier"].as_str(), Some("mcap"));
    assert_eq!(b["message_count"].as_u64(), Some(lines.len() as u64));
    assert_eq!(b["duration"]["nanoseconds"].as_u64(), Some(49_000_000));
    assert_eq!(b["starting_time"]["nanoseconds_since_epoch"].as_u64(), Some(1_000_000));
    assert_eq!(
        b["relative_file_paths"][0].as_str(),
        Some(format!("{name}_0.mcap").as_str())
    );
    assert_eq!(b["files"][0]["message_count"].as_u64(), Some(lines.len() as u64));
    assert_eq!(b["topics_with_message_count"].as_sequence().unwrap().len(), 5);
    for t in b["topics_with_message_count"].as_sequence().unwrap() {
        let m = &t["topic_metadata"];
        let ty = m["type"].as_str().unwrap();
        assert_eq!(
            m["type_description_hash"].as_str().unwrap(),
            gearbox_sim::ros::type_description::type_hash(ty).unwrap(),
            "{ty}"
        );
    }
    assert_eq!(b["custom_data"]["gearbox_sim.lost_messages"].as_str(), Some("0"));
    assert_eq!(
        b["custom_data"]["gearbox_sim.config_json"].as_str(),
        Some(serde_json::to_string(&cfg).unwrap().as_str())
    );
    // info agrees.
    let info = record::info(&dir).unwrap();
    assert!(info.is_complete());
    assert_eq!(info.message_count, lines.len() as u64);
    assert_eq!(
        info.topics
            .iter()
            .find(|t| t.name == "/gb/tooth_forces")
            .unwrap()
            .rate_hz
            .round(),
        1000.0
    );
    assert_eq!(info.wedging.len(), 6);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn splits_by_size_and_every_file_is_complete() {
    let dir = tmp("split");
    let opts = RecordOptions {
        chunk_size_bytes: 32 << 10,
        max_file_size_bytes: Some(40 << 10),
        sync_on_flush: false,
        ..Default::default()
    };
    let (lines, summary) = record_run(&dir, 300, opts, SinkOptions::default());
    assert!(summary.files.len() >= 3, "{:?}", summary.files);
    let mut total = 0;
    for f in &summary.files {
        let buf = std::fs::read(f).unwrap();
        let s = mcap::Summary::read(&buf).unwrap().expect("complete file");
        total += s.stats.unwrap().message_count;
        assert_eq!(s.attachment_indexes.len(), 1, "every file carries the config");
    }
    assert_eq!(total, lines.len() as u64);
    let info = record::info(&dir).unwrap();
    assert!(info.is_complete());
    assert_eq!(info.files.len(), summary.files.len());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn same_inputs_give_identical_payloads() {
    let payloads = |dir: &Path| -> Vec<(String, u64, Vec<u8>)> {
        let mut out = Vec::new();
        for f in record::bag_files(dir).unwrap() {
            let buf = std::fs::read(f).unwrap();
            for m in mcap::MessageStream::new(&buf).unwrap() {
                let m = m.unwrap();
                out.push((m.channel.topic.clone(), m.log_time, m.data.into_owned()));
            }
        }
        out
    };
    let (a, b) = (tmp("det-a"), tmp("det-b"));
    // Different chunking must not matter either.
    let o1 = RecordOptions {
        sync_on_flush: false,
        ..Default::default()
    };
    let o2 = RecordOptions {
        chunk_size_bytes: 8 << 10,
        sync_on_flush: false,
        ..Default::default()
    };
    record_run(&a, 200, o1, SinkOptions::default());
    record_run(&b, 200, o2, SinkOptions::default());
    let (pa, pb) = (payloads(&a), payloads(&b));
    assert_eq!(pa.len(), 200 * 5 + 20);
    assert!(pa == pb, "payloads differ between identical runs");
    // The recorder's in-place encoder is byte for byte ros::wire::to_cdr.
    let cfg = common::config_with(&[]);
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut s = Sample::for_model(sim.model());
    sim.advance_tick(&mut NoHandler).unwrap();
    sim.fill_sample(&mut s);
    let mut m = wire::TickMessages::new(record::dof_names(sim.model()));
    m.fill(&s, "carrier");
    let mut buf = Vec::new();
    record::encode_cdr(&m.state, &mut buf).unwrap();
    assert_eq!(buf, wire::to_cdr(&m.state).unwrap());
    for d in [a, b] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn sigkill_mid_run_leaves_a_readable_file_that_repair_completes() {
    let dir = tmp("kill");
    let mut child = common::bin()
        .args([
            "simulate",
            "--duration",
            "30",
            "--output",
            dir.to_str().unwrap(),
            "--flush-interval-ms",
            "20",
            "--no-sync",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let file = dir.join(format!("{}_0.mcap", dir.file_name().unwrap().to_str().unwrap()));
    let start = Instant::now();
    while std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0) < 300_000 {
        assert!(start.elapsed() < Duration::from_secs(20), "no data written");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!dir.join("metadata.yaml").exists());
    // What survives: readable by an independent reader up to the last complete chunk, every message decoding.
    let scan = python(&["scan", file.to_str().unwrap()]);
    let survived = scan["messages"].as_u64().unwrap();
    assert!(survived > 0, "{scan}");
    assert!(
        scan["error"]
            .as_str()
            .is_some_and(|e| e.contains("EndOfFile") || e.contains("unpack")),
        "only the cut end fails: {scan}"
    );
    let cut = record::info(&dir).unwrap();
    assert!(!cut.is_complete() && !cut.files[0].complete);
    assert!(cut.message_count >= survived);
    // Repair makes it complete, with every message up to the last chunk.
    let report = record::repair(&dir).unwrap();
    assert!(report.files[0].rewritten);
    assert_eq!(report.files[0].message_count, cut.message_count);
    let fixed = record::info(&dir).unwrap();
    assert!(fixed.is_complete());
    assert_eq!(fixed.message_count, cut.message_count);
    assert_eq!(fixed.topics.len(), 6);
    let rescan = python(&["scan", file.to_str().unwrap()]);
    assert_eq!(rescan["messages"].as_u64(), Some(cut.message_count));
    assert!(rescan["error"].is_null(), "{rescan}");
    let buf = std::fs::read(&file).unwrap();
    let s = mcap::Summary::read(&buf).unwrap().expect("summary after repair");
    assert_eq!(s.stats.unwrap().message_count, cut.message_count);
    assert_eq!(s.attachment_indexes.len(), 1);
    let y: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap()).unwrap();
    let b = &y["rosbag2_bagfile_information"];
    assert_eq!(b["message_count"].as_u64(), Some(cut.message_count));
    assert!(b["custom_data"]["gearbox_sim.repaired"].as_str().is_some());
    assert_eq!(b["custom_data"]["gearbox_sim.seed"].as_str(), Some("0"));
    // A second repair keeps the now complete file.
    assert!(!record::repair(&dir).unwrap().files[0].rewritten);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn unwritable_directory_is_a_clear_error_naming_the_path() {
    // Root can write anywhere, but not below a character device.
    let bad = Path::new("/dev/null/bag");
    let err = BagWriter::create(
        bad,
        RunInfo {
            program_version: "t".into(),
            config_json: "{}".into(),
            seed: 0,
        },
        RecordOptions::default(),
    )
    .err()
    .expect("must fail");
    assert!(
        matches!(&err, RecordError::CreateDir { path, .. } if path == bad),
        "{err:?}"
    );
    assert!(err.to_string().contains("/dev/null/bag"));
    let out = common::bin()
        .args(["simulate", "--duration", "0.01", "--output", "/dev/null/bag"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot create bag directory /dev/null/bag") && stderr.contains("Not a directory"),
        "{stderr}"
    );
    // A non-empty directory is refused too (no mixing of two recordings).
    let dir = tmp("nonempty");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("x"), "x").unwrap();
    let err = BagWriter::create(
        &dir,
        RunInfo {
            program_version: "t".into(),
            config_json: "{}".into(),
            seed: 0,
        },
        RecordOptions::default(),
    )
    .err()
    .unwrap();
    assert!(matches!(err, RecordError::DirNotEmpty { .. }));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Runs `simulate` with the file size limited to 700 KiB (about one chunk) (RLIMIT_FSIZE,
/// SIGXFSZ ignored): writes past it fail with EFBIG, like a full disk.
fn simulate_with_size_limit(dir: &Path, policy: &str) -> std::process::Output {
    let cmd = format!(
        "trap '' XFSZ; ulimit -f 700; exec '{}' simulate --duration 3 --output '{}' --flush-interval-ms 50 --no-sync --on-write-error {policy}",
        env!("CARGO_BIN_EXE_gearbox-sim"),
        dir.display()
    );
    Command::new("bash").args(["-c", &cmd]).output().unwrap()
}

fn lost_in_metadata(dir: &Path) -> u64 {
    let y: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap()).unwrap();
    y["rosbag2_bagfile_information"]["custom_data"]["gearbox_sim.lost_messages"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn write_failure_policies_stop_or_continue_and_count_the_loss() {
    // stop: the run ends with an error naming the file; what was flushed stays readable.
    let dir = tmp("full-stop");
    let out = simulate_with_size_limit(&dir, "stop");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("cannot write {}", dir.display())) && stderr.contains("File too large"),
        "{stderr}"
    );
    assert!(!String::from_utf8_lossy(&out.stdout).contains("simulated 3.000 s"));
    let lost = lost_in_metadata(&dir);
    assert!(lost > 0);
    let info = record::info(&dir).unwrap();
    assert!(info.message_count > 0 && info.message_count < 18_000);
    assert_eq!(info.lost_messages, Some(lost));
    std::fs::remove_dir_all(&dir).unwrap();

    // continue: the simulation runs to the end; every message is either on disk or counted lost.
    let dir = tmp("full-continue");
    let out = simulate_with_size_limit(&dir, "continue");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("simulated 3.000 s"));
    assert!(
        stderr.contains("warning: recording stopped: cannot write") && stderr.contains("File too large"),
        "{stderr}"
    );
    let lost = lost_in_metadata(&dir);
    let info = record::info(&dir).unwrap();
    assert_eq!(
        info.message_count + lost,
        3000 * 6,
        "on disk {} + lost {lost}",
        info.message_count
    );
    assert!(info.message_count > 0);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn loss_counter_is_shared_and_continue_keeps_accepting() {
    // The library side of the Continue policy on a real failure: the next split file cannot be created.
    let dir = tmp("gone");
    let mut buf = Vec::new();
    record::encode_cdr(&Float64 { data: 1.0 }, &mut buf).unwrap();
    let mut w = BagWriter::create(
        &dir,
        RunInfo {
            program_version: "t".into(),
            config_json: "{}".into(),
            seed: 0,
        },
        RecordOptions {
            on_write_error: OnWriteError::Continue,
            max_file_duration_ns: Some(10),
            sync_on_flush: false,
            ..Default::default()
        },
    )
    .unwrap();
    let ch = w.add_topic("/x", Float64::TYPE_NAME, Qos::DEFAULT).unwrap();
    let counter = w.loss_counter();
    w.write(ch, 1, &buf).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    for t in 100..110 {
        w.write(ch, t, &buf).unwrap(); // the split fails; recording is off, Ok all the same
    }
    assert!(
        w.failure().is_some_and(|f| f.contains("cannot create")),
        "{:?}",
        w.failure()
    );
    assert_eq!(counter.get(), 10);
    assert!(
        w.finish().is_err(),
        "metadata.yaml cannot be written into a removed directory"
    );
}

/// The command in bags/README.md that regenerates `bags/sample/`.
const SAMPLE_ARGS: [&str; 3] = ["simulate", "--duration", "2"];

#[test]
fn committed_sample_decodes_and_matches_its_regeneration() {
    let sample = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/bags/sample"));
    let readme = std::fs::read_to_string(sample.parent().unwrap().join("README.md")).unwrap();
    assert!(
        readme.contains(&format!("gearbox-sim {} --output bags/sample", SAMPLE_ARGS.join(" "))),
        "bags/README.md states the command"
    );
    let info = record::info(sample).unwrap();
    assert!(info.is_complete());
    assert_eq!(info.message_count, 2000 * 6);
    assert!(
        info.wedging.iter().any(|m| m.events > 0),
        "the paper example wedges with gravity"
    );
    for f in &info.files {
        let scan = python(&["scan", f.path.to_str().unwrap()]);
        assert!(scan["error"].is_null(), "{scan}");
    }
    let dir = tmp("sample");
    let out = common::bin()
        .args(SAMPLE_ARGS)
        .args(["--output", dir.to_str().unwrap(), "--no-sync"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let messages = |dir: &Path| -> Vec<(String, u64, u64, Vec<u8>)> {
        let mut v = Vec::new();
        for f in record::bag_files(dir).unwrap() {
            let buf = std::fs::read(f).unwrap();
            for m in mcap::MessageStream::new(&buf).unwrap() {
                let m = m.unwrap();
                v.push((m.channel.topic.clone(), m.log_time, m.publish_time, m.data.into_owned()));
            }
        }
        v
    };
    let (a, b) = (messages(sample), messages(&dir));
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(
            x == y,
            "message {i} ({} at {} ns) differs from the regenerated bag: regenerate bags/sample (bags/README.md)",
            x.0,
            x.1
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
