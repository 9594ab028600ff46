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
    let out = Command::new(common::test_python())
        .arg(script)
        .args(args)
        .output()
        .expect("the test Python (GEARBOX_TEST_PYTHON, set by scripts/test) runs");
    assert!(
        out.status.success(),
        "record_decode.py {args:?} failed (needs mcap, mcap-ros2-support and rosbags: run scripts/test, which installs them into its venv):\n{}{}",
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
                serde_json::to_value(&m.tooth_contacts).unwrap(),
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
            ("/gb/tooth_contacts", "gearbox_msgs/msg/ToothContacts"),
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
    assert_eq!(b["topics_with_message_count"].as_sequence().unwrap().len(), 6);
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
    assert_eq!(pa.len(), 200 * 6 + 20);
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

/// Runs `simulate --output dir --no-sync ARGS` and SIGKILLs it once `file` has `bytes`.
fn simulate_and_kill(args: &[&str], dir: &Path, file: &Path, bytes: u64) {
    let mut child = common::bin()
        .args(["simulate", "--output", dir.to_str().unwrap(), "--no-sync"])
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while std::fs::metadata(file).map(|m| m.len()).unwrap_or(0) < bytes {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{} not written",
            file.display()
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    wait_for_writers(dir);
}

/// Waits until no process writes the bag's files: the write helper of a killed recorder finishes the
/// commit it was given, holding the file's exclusive lock until it exits.
fn wait_for_writers(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "mcap") {
            std::fs::File::open(&p).unwrap().lock_shared().unwrap();
        }
    }
}

/// Regression (`issue10_killed_recording_opens_in_rosbags_and_mcap_without_repair` failed once at
/// 8838da8): a SIGKILL that lands while a commit is being written cuts the write short at a page
/// boundary, and the file had no footer until `repair`. Kills as soon as the file starts to grow,
/// that is inside a write, ten times (with the writes made in-process, a run of this test tore the
/// file by its second kill, three runs out of three); every killed file ends with the MCAP magic
/// and opens through its summary.
#[test]
fn issue10_sigkill_inside_a_write_leaves_a_file_that_opens() {
    for round in 0..10 {
        let dir = tmp(&format!("kill-in-write-{round}"));
        let file = dir.join(format!("{}_0.mcap", dir.file_name().unwrap().to_str().unwrap()));
        let mut child = common::bin()
            .args(["simulate", "--output", dir.to_str().unwrap(), "--no-sync"])
            .args(["--duration", "60", "--flush-interval-ms", "50"])
            // A 51.2 kHz channel: commits of about 100 KiB, so a kill often finds one in flight.
            .args(["--ros-args", "-p", "simulation.vibration_sample_rate_hz:=51200.0"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let start = Instant::now();
        let mut last = None;
        loop {
            let len = std::fs::metadata(&file).map(|m| m.len()).ok();
            if let (Some(a), Some(b)) = (last, len) {
                if b != a && b > 300_000 {
                    break;
                }
            }
            last = len;
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "{} not written",
                file.display()
            );
        }
        if round == 0 {
            // A file still being written is said to be, and not rewritten under its writer.
            let live = record::info(&dir).unwrap();
            assert!(live.files[0].being_written, "{live}");
            assert!(live.to_string().contains("Being written:"), "{live}");
            let err = record::repair(&dir).unwrap_err();
            assert!(matches!(err, RecordError::BeingWritten { .. }), "{err}");
        }
        child.kill().unwrap();
        child.wait().unwrap();
        wait_for_writers(&dir);
        assert!(!record::info(&dir).unwrap().files[0].being_written);
        let bytes = std::fs::read(&file).unwrap();
        assert!(
            bytes.ends_with(mcap::MAGIC),
            "round {round}: {} ({} bytes) has no end magic",
            file.display(),
            bytes.len()
        );
        let read = python(&["read", file.to_str().unwrap()]);
        assert!(read["messages"].as_u64().unwrap() > 0, "round {round}: {read}");
        assert_eq!(read["summary_messages"], read["messages"], "round {round}: {read}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// The write helper's contract, deterministically (the kill tests above are statistical): it
/// answers the open, applies a whole commit (data, then a tail that the next commit overwrites),
/// and drops a commit whose sender stops part way, as a killed recorder does; meanwhile it holds
/// the file's exclusive lock. The frame is `len u64, data_len u64, sync u8`, then `len` bytes.
#[test]
fn issue10_write_helper_applies_whole_commits_only() {
    use std::io::Read;
    let dir = tmp("helper");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("f.mcap");
    std::fs::write(&path, b"").unwrap();
    let mut helper = Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
        .arg(record::BAG_IO_ARG)
        .arg(&path)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let (mut to, mut from) = (helper.stdin.take().unwrap(), helper.stdout.take().unwrap());
    let mut status = || {
        let mut b = [9u8; 1];
        from.read_exact(&mut b).unwrap();
        b[0]
    };
    assert_eq!(status(), 0, "the open");
    // Sync byte: 0 never, 1 before the answer, 2 after it.
    let frame_synced = |bytes: &[u8], data_len: usize, sync: u8| {
        let mut f = Vec::new();
        f.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
        f.extend_from_slice(&(data_len as u64).to_le_bytes());
        f.push(sync);
        f.extend_from_slice(bytes);
        f
    };
    let frame = |bytes: &[u8], data_len: usize| frame_synced(bytes, data_len, 0);
    to.write_all(&frame_synced(b"DATA1tail-one", 5, 2)).unwrap();
    assert_eq!(status(), 0);
    to.write_all(&frame_synced(b"DATA2T2", 5, 1)).unwrap();
    assert_eq!(status(), 0);
    // The second tail replaced the first one (the file shrank to fit it).
    assert_eq!(std::fs::read(&path).unwrap(), b"DATA1DATA2T2");
    let f = std::fs::File::open(&path).unwrap();
    assert!(matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock)));
    // A commit cut off while being sent: nothing of it reaches the file.
    let cut = frame(b"DATA3-and-a-longer-tail", 5);
    to.write_all(&cut[..cut.len() - 4]).unwrap();
    drop(to);
    assert!(helper.wait().unwrap().success());
    assert_eq!(std::fs::read(&path).unwrap(), b"DATA1DATA2T2");
    f.try_lock_shared().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--compression lz4|none`: the same messages, byte for byte, as the default zstd chunks, and
/// every reader opens them.
#[test]
fn chunk_compression_choices_hold_the_same_messages() {
    let mut bags = Vec::new();
    for (arg, name) in [("zstd", "zstd"), ("lz4", "lz4"), ("none", "")] {
        let dir = tmp(&format!("compression-{arg}"));
        let out = common::bin()
            .args(["simulate", "--duration", "0.3", "--no-sync", "--compression", arg])
            .args(["--output", dir.to_str().unwrap()])
            .args(["--ros-args", "-p", "simulation.vibration_sample_rate_hz:=51200.0"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let file = dir.join(format!("{}_0.mcap", dir.file_name().unwrap().to_str().unwrap()));
        let buf = std::fs::read(&file).unwrap();
        let s = mcap::Summary::read(&buf).unwrap().expect("summary");
        assert!(!s.chunk_indexes.is_empty() && s.chunk_indexes.iter().all(|c| c.compression == name));
        let count = s.stats.as_ref().unwrap().message_count;
        let read = python(&["read", file.to_str().unwrap()]);
        assert_eq!(read["messages"].as_u64(), Some(count), "{arg}: {read}");
        let rb = python(&["rosbags", dir.to_str().unwrap()]);
        assert_eq!(rb["messages"].as_u64(), Some(count), "{arg}: {rb}");
        let messages: Vec<(String, u64, Vec<u8>)> = mcap::MessageStream::new(&buf)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.topic.clone(), m.log_time, m.data.into_owned())
            })
            .collect();
        bags.push((arg, messages));
        std::fs::remove_dir_all(&dir).unwrap();
    }
    for (arg, m) in &bags[1..] {
        assert!(*m == bags[0].1, "{arg} holds other messages than zstd");
    }
}

#[test]
fn sigkill_mid_run_leaves_a_readable_file_that_repair_completes() {
    let dir = tmp("kill");
    let file = dir.join(format!("{}_0.mcap", dir.file_name().unwrap().to_str().unwrap()));
    simulate_and_kill(&["--duration", "30", "--flush-interval-ms", "20"], &dir, &file, 300_000);
    // The provisional metadata.yaml (issue 10).
    assert!(dir.join("metadata.yaml").exists());
    // What survives: readable by an independent reader up to the last complete chunk, every message
    // decoding, and the file ends with its provisional summary and footer.
    let scan = python(&["scan", file.to_str().unwrap()]);
    let survived = scan["messages"].as_u64().unwrap();
    assert!(survived > 0, "{scan}");
    assert!(scan["error"].is_null(), "a killed file ends cleanly: {scan}");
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
    assert_eq!(fixed.topics.len(), 8);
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
            scenario: None,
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
            scenario: None,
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
        3000 * 7 + 1,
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
            scenario: None,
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
    // metadata.yaml cannot be written into a removed directory: that failure comes after the first.
    let e = record::error_chain(&w.finish().unwrap_err());
    assert!(
        e.starts_with("cannot create") && e.contains("; then: cannot write") && e.contains("metadata.yaml"),
        "{e}"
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
    // Seven per tick (with the tooth contacts) and the faults message at the start.
    assert_eq!(info.message_count, 2000 * 7 + 1);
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

// ---- issue 10: recording faults found by tests written from outside ----

/// Runs the shell command `cmd` in a private mount namespace with a tmpfs of
/// `size` mounted at `$D` (a real full disk: ENOSPC), then copies `$D/bag`
/// to `keep` (the tmpfs goes with the namespace). Root only.
fn on_small_tmpfs(size: &str, cmd: &str, keep: &Path) -> (std::process::Output, PathBuf) {
    let mnt = PathBuf::from(format!("{}.mnt", keep.display()));
    let _ = std::fs::remove_dir_all(&mnt);
    std::fs::create_dir_all(&mnt).unwrap();
    let script = format!(
        "mount -t tmpfs -o size={size} gearbox-test '{m}' || exit 97; D='{m}'; {cmd}; rc=$?; cp -a \"$D/bag\" '{k}'; exit $rc",
        m = mnt.display(),
        k = keep.display()
    );
    let out = Command::new("unshare")
        .args(["--mount", "--propagation", "private", "sh", "-c", &script])
        .output()
        .expect("unshare (util-linux)");
    assert_ne!(out.status.code(), Some(97), "mounting a tmpfs needs root");
    (out, mnt)
}

/// Files left in a bag directory that are neither the bag's files nor its metadata.
fn strays(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !(n == "metadata.yaml" || n.ends_with(".mcap")))
        .collect()
}

/// The first failure names the .mcap file and the OS cause; a later one is only appended.
fn assert_first_failure_is_the_mcap(stderr: &str, mnt: &Path) {
    let mcap = format!("cannot write {}/bag/bag_0.mcap", mnt.display());
    let at = stderr.find(&mcap).unwrap_or_else(|| panic!("{mcap} not in: {stderr}"));
    assert!(
        stderr[at..].contains("No space left on device (os error 28)"),
        "the OS cause: {stderr}"
    );
    if let Some(meta) = stderr.find("metadata.yaml") {
        assert!(
            meta > at,
            "a later metadata.yaml failure comes after the first: {stderr}"
        );
        assert!(stderr[at..meta].contains("; then: "), "{stderr}");
    }
}

/// The kept bag is readable as it is: rosbags' AnyReader reads what `info` finds.
fn assert_opens_in_rosbags(dir: &Path) -> u64 {
    let info = record::info(dir).unwrap();
    assert!(info.message_count > 0, "{info}");
    let rb = python(&["rosbags", dir.to_str().unwrap()]);
    assert_eq!(rb["messages"].as_u64(), Some(info.message_count), "{rb}");
    info.message_count
}

/// `gearbox-sim ARGS` recording to `$D/bag` on a full tmpfs of `size`: the
/// exit status of `policy`, the message (`lead`, then the first failure with
/// its file and OS cause), and a bag left that opens as it is, with no stray file.
fn full_disk_case(name: &str, size: &str, args: &str, policy: &str, lead: &str) {
    let keep = tmp(name);
    let cmd = format!(
        "'{}' {args} --no-sync --on-write-error {policy}",
        env!("CARGO_BIN_EXE_gearbox-sim")
    );
    let (out, mnt) = on_small_tmpfs(size, &cmd, &keep);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.success(), policy == "continue", "{policy}: {stderr}");
    assert!(stderr.contains(lead), "{stderr}");
    assert_first_failure_is_the_mcap(&stderr, &mnt);
    assert!(strays(&keep).is_empty(), "left behind: {:?}", strays(&keep));
    assert_opens_in_rosbags(&keep);
    std::fs::remove_dir_all(&keep).unwrap();
    let _ = std::fs::remove_dir(&mnt);
}

#[test]
fn issue10_full_disk_names_the_mcap_and_the_os_cause() {
    let args = "simulate --duration 12 --output \"$D/bag\"";
    full_disk_case("full-stop", "2m", args, "stop", "error: cannot write");
    let args = "simulate --duration 6 --output \"$D/bag\"";
    full_disk_case(
        "full-continue",
        "2m",
        args,
        "continue",
        "warning: recording stopped: cannot write",
    );
}

#[test]
fn issue10_run_on_a_full_disk_reports_the_first_failure() {
    // The node path (src/node: where the failure is stored and reported); DDS, so in a netns.
    if common::reexec_in_netns("issue10_run_on_a_full_disk_reports_the_first_failure") {
        return;
    }
    let args = "run --quiet --record \"$D/bag\" --duration 12";
    full_disk_case(
        "run-full-stop",
        "2m",
        args,
        "stop",
        "error: recording failed, run stopped: cannot write",
    );
    let (args, lead) = (
        "run --quiet --record \"$D/bag\" --duration 6",
        "warning: recording stopped, the run went on: cannot write",
    );
    full_disk_case("run-full-continue", "1m", args, "continue", lead);
}

/// A chunk's sync that fails after the helper has answered its commit (`SyncMode::After`) is
/// the answer to the next commit: the message says so, with the OS cause, instead of reading
/// as a failure of that next write. The disk: ext4 on a loop device whose backing file lies on
/// a 6 MiB tmpfs, so writes land in the page cache and the sync fails once the tmpfs is full
/// (ENOSPC or EIO, by kernel). Root, loop devices and mkfs.ext4 only.
#[test]
fn a_failed_sync_after_a_chunk_is_reported_as_that_sync() {
    let keep = tmp("failing-sync");
    // At `$D/bag`, which `on_small_tmpfs` copies out (not looked at: the disk is failing).
    let cmd = format!(
        "truncate -s 64m \"$D/img\" && mkfs.ext4 -q \"$D/img\" && mkdir \"$D/bag\" \\
         && mount -o loop \"$D/img\" \"$D/bag\" || exit 98; \\
         '{}' simulate --duration 10 --output \"$D/bag/bag\" --ros-args -p simulation.vibration_sample_rate_hz:=51200.0",
        env!("CARGO_BIN_EXE_gearbox-sim")
    );
    let (out, mnt) = on_small_tmpfs("6m", &cmd, &keep);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_ne!(
        out.status.code(),
        Some(98),
        "a loop-mounted ext4 (losetup, mkfs.ext4): {stderr}"
    );
    assert_eq!(out.status.code(), Some(1), "the run stops on the failure: {stderr}");
    let file = format!("error: cannot write {}/bag/bag/bag_0.mcap", mnt.display());
    let at = stderr.find(&file).unwrap_or_else(|| panic!("{file} not in: {stderr}"));
    let first = &stderr[at..stderr[at..].find("; then: ").map_or(stderr.len(), |e| at + e)];
    let said = "fdatasync after the chunk before failed (this one was not written): ";
    let cause = first
        .find(said)
        .map(|i| &first[i + said.len()..])
        .unwrap_or_else(|| panic!("the failed sync, named: {stderr}"));
    assert!(
        cause.contains("(os error 28)") || cause.contains("(os error 5)"),
        "the OS cause: {stderr}"
    );
    let _ = std::fs::remove_dir_all(&keep);
    let _ = std::fs::remove_dir_all(&mnt);
}

#[test]
fn issue10_repair_refuses_a_file_that_is_not_mcap_and_keeps_the_original() {
    let dir = tmp("notmcap");
    let opts = RecordOptions {
        sync_on_flush: false,
        ..Default::default()
    };
    let (_, summary) = record_run(&dir, 20, opts, SinkOptions::default());
    // A cut bag file beside it: repair must not touch it either, when it refuses.
    let cut = dir.join(format!("{}_1.mcap", dir.file_name().unwrap().to_str().unwrap()));
    let whole = std::fs::read(&summary.files[0]).unwrap();
    std::fs::write(&cut, &whole[..whole.len() / 2]).unwrap();
    let notes = dir.join("notes.mcap");
    std::fs::write(&notes, "notes\n").unwrap();
    let before: Vec<(PathBuf, Vec<u8>)> = record::bag_files(&dir)
        .unwrap()
        .into_iter()
        .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
        .chain([(
            dir.join("metadata.yaml"),
            std::fs::read(dir.join("metadata.yaml")).unwrap(),
        )])
        .collect();
    let out = common::bin().args(["repair", dir.to_str().unwrap()]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("{} is not an MCAP file", notes.display())),
        "{stderr}"
    );
    for (p, bytes) in &before {
        assert!(std::fs::read(p).unwrap() == *bytes, "{} was changed", p.display());
    }
    assert!(
        strays(&dir) == ["notes.mcap"] || strays(&dir).is_empty(),
        "{:?}",
        strays(&dir)
    );

    // A rewrite that fails leaves the original as it was, and no temporary file.
    std::fs::remove_file(&notes).unwrap();
    let blocker = cut.with_extension("mcap.repairing");
    std::fs::create_dir(&blocker).unwrap(); // the temporary file cannot be created
    assert!(record::repair(&dir).is_err());
    assert!(std::fs::read(&cut).unwrap() == whole[..whole.len() / 2]);
    std::fs::remove_dir(&blocker).unwrap();
    // Then it completes, and verifies what it wrote.
    let report = record::repair(&dir).unwrap();
    assert!(report.files[1].rewritten && !report.files[0].rewritten);
    assert!(strays(&dir).is_empty(), "{:?}", strays(&dir));
    assert!(record::info(&dir).unwrap().is_complete());
    std::fs::remove_dir_all(&dir).unwrap();
}

fn custom_data(dir: &Path) -> BTreeMap<String, String> {
    let y: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap()).unwrap();
    serde_yaml_ng::from_value(y["rosbag2_bagfile_information"]["custom_data"].clone()).unwrap()
}

#[test]
fn issue10_repair_keeps_custom_data() {
    // A complete bag: repair changes nothing in custom_data.
    let dir = tmp("keep-custom");
    let opts = RecordOptions {
        sync_on_flush: false,
        ..Default::default()
    };
    record_run(&dir, 20, opts, SinkOptions::default());
    let recorded = custom_data(&dir);
    assert_eq!(recorded["gearbox_sim.lost_messages"], "0");
    let report = record::repair(&dir).unwrap();
    assert!(report.files.iter().all(|f| !f.rewritten));
    assert_eq!(custom_data(&dir), recorded, "repair keeps what the recording knew");
    std::fs::remove_dir_all(&dir).unwrap();

    // A bag whose recording failed (its last file is cut at the failure): the
    // lost messages and the failure stay, next to what repair adds.
    let dir = tmp("keep-custom-failed");
    let out = simulate_with_size_limit(&dir, "continue");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let recorded = custom_data(&dir);
    assert!(recorded["gearbox_sim.lost_messages"].parse::<u64>().unwrap() > 0);
    assert!(recorded["gearbox_sim.write_failure"].contains("File too large"));
    record::repair(&dir).unwrap();
    let mut after = custom_data(&dir);
    assert!(after.remove("gearbox_sim.repaired").is_some());
    assert_eq!(after, recorded, "repair keeps what the recording knew");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn issue10_max_file_size_holds() {
    let dir = tmp("size-limit");
    let out = common::bin()
        .args(["simulate", "--duration", "8", "--output", dir.to_str().unwrap()])
        .args(["--no-sync", "--max-file-size-mib", "1"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let files = record::bag_files(&dir).unwrap();
    assert!(files.len() >= 3, "{files:?}");
    let sizes: Vec<u64> = files.iter().map(|f| std::fs::metadata(f).unwrap().len()).collect();
    for (f, &size) in files.iter().zip(&sizes) {
        assert!(
            size <= 1 << 20,
            "{} is {size} bytes, over 1 MiB: {sizes:?}",
            f.display()
        );
    }
    // Not split needlessly early either.
    for &size in &sizes[..sizes.len() - 1] {
        assert!(size >= 900 << 10, "{sizes:?}");
    }
    let info = record::info(&dir).unwrap();
    assert!(info.is_complete());
    assert_eq!(info.message_count, 8000 * 7 + 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn issue10_killed_recording_opens_in_rosbags_and_mcap_without_repair() {
    let dir = tmp("kill-open");
    // Small files, so the kill comes after a split: the new file must already be listed.
    let second = dir.join(format!("{}_1.mcap", dir.file_name().unwrap().to_str().unwrap()));
    let args = [
        "--duration",
        "60",
        "--flush-interval-ms",
        "50",
        "--max-file-size-mib",
        "1",
    ];
    simulate_and_kill(&args, &dir, &second, 200_000);
    let cut = record::info(&dir).unwrap();
    assert!(!cut.is_complete() && cut.has_metadata_yaml, "{cut}");
    assert_eq!(cut.files.len(), 2);
    assert!(cut.files[0].complete && !cut.files[1].complete, "{cut}");
    // rosbags opens the directory through metadata.yaml and reads every message on disk.
    let rb = python(&["rosbags", dir.to_str().unwrap()]);
    assert_eq!(rb["messages"].as_u64(), Some(cut.message_count), "{rb}");
    assert_eq!(rb["per_topic"].as_object().unwrap().len(), 8, "{rb}");
    // The PyPI mcap seeking reader opens the cut file through its (provisional) summary.
    let last = cut.files[1].path.to_str().unwrap();
    let read = python(&["read", last]);
    assert_eq!(read["messages"].as_u64(), Some(cut.files[1].message_count), "{read}");
    assert_eq!(
        read["summary_messages"].as_u64(),
        Some(cut.files[1].message_count),
        "{read}"
    );
    // metadata.yaml lists both files, atomically written (no temporary file).
    let y = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    assert!(
        y.contains(&format!("- {}", second.file_name().unwrap().to_str().unwrap())),
        "{y}"
    );
    assert!(strays(&dir).is_empty(), "{:?}", strays(&dir));
    // repair still completes the files.
    let report = record::repair(&dir).unwrap();
    assert!(!report.files[0].rewritten && report.files[1].rewritten);
    let fixed = record::info(&dir).unwrap();
    assert!(fixed.is_complete());
    assert_eq!(fixed.message_count, cut.message_count);
    assert!(custom_data(&dir).contains_key("gearbox_sim.config_json"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `simulate` hands its ticks to the bag thread in batches: the ticks of a
/// last, partial batch (and, with `--record-every`, ticks not recorded)
/// still reach the bag, every one of them, in order.
#[test]
fn simulate_bag_holds_the_ticks_of_a_last_partial_batch() {
    for (ticks, every) in [(5u64, 1u64), (37, 1), (37, 4)] {
        let dir = tmp(&format!("partial-{ticks}-{every}"));
        let duration = format!("{}", ticks as f64 * 1e-3);
        let out = common::bin()
            .args(["simulate", "--duration", &duration])
            .args(["--record-rate-hz", &(1000 / every).to_string()])
            .args(["--output", dir.to_str().unwrap(), "--no-sync"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        // Ticks count from 1: those that are multiples of `every`.
        let recorded = ticks / every;
        let info = record::info(&dir).unwrap();
        assert!(info.is_complete());
        // Seven topics per recorded tick and the faults message at the start.
        assert_eq!(info.message_count, recorded * 7 + 1, "{ticks} ticks, every {every}");
        let buf = std::fs::read(&record::bag_files(&dir).unwrap()[0]).unwrap();
        let clock: Vec<u64> = mcap::MessageStream::new(&buf)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic == "/clock")
            .map(|m| m.log_time)
            .collect();
        // One per recorded tick, `every` ticks of 1 ms apart.
        assert_eq!(clock.len() as u64, recorded);
        assert!(
            clock.windows(2).all(|w| w[1] - w[0] == every * 1_000_000),
            "{ticks} ticks, every {every}: {clock:?}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
