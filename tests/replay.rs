//! `gearbox-sim replay`: the committed sample bag to .rrd, read back with
//! the rerun crate's decoder (entity paths, archetypes, row counts), and
//! bad inputs; then `--connect` and `spawn` against the real viewer
//! binary, and `run --rerun`, in private network namespaces.

use gearbox_sim::viz::{self, paths, LoggerOptions, Sink, VizError};
mod common;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const SAMPLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/bags/sample");

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox_replay_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Per entity: archetypes seen, temporal rows, static rows.
#[derive(Debug, Default)]
struct Entity {
    archetypes: BTreeSet<String>,
    rows: usize,
    static_rows: usize,
}

struct Rrd {
    entities: BTreeMap<String, Entity>,
    blueprint_chunks: usize,
    timelines: BTreeSet<String>,
}

fn read_rrd(path: &Path) -> Rrd {
    let f = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut out = Rrd {
        entities: BTreeMap::new(),
        blueprint_chunks: 0,
        timelines: BTreeSet::new(),
    };
    for msg in DecoderApp::decode_eager(f).expect("an rrd file") {
        let LogMsg::ArrowMsg(store, arrow) = msg.expect("decodes") else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
        if store.kind() == rerun::StoreKind::Blueprint {
            out.blueprint_chunks += 1;
            continue;
        }
        let e = out
            .entities
            .entry(chunk.entity_path().to_string().trim_start_matches('/').to_string())
            .or_default();
        for d in chunk.component_descriptors() {
            if let Some(a) = &d.archetype {
                e.archetypes.insert(a.short_name().to_string());
            }
        }
        if chunk.is_static() {
            e.static_rows += chunk.num_rows();
        } else {
            e.rows += chunk.num_rows();
            out.timelines.extend(chunk.timelines().keys().map(|t| t.to_string()));
        }
    }
    out
}

fn replay_to(bag: &Path, out: &Path, opts: &LoggerOptions) -> Result<viz::ReplayReport, VizError> {
    let rec = viz::open_stream(&Sink::Save(out.into()), "test")?;
    viz::replay(bag, rec, opts)
}

#[test]
fn sample_bag_to_rrd() {
    let dir = tmp("sample");
    let out = dir.join("sample.rrd");
    let report = replay_to(Path::new(SAMPLE), &out, &LoggerOptions::default()).unwrap();
    assert!(report.geometry_from_bag, "the sample carries its config");
    assert_eq!(report.planets, 3);
    assert_eq!(report.counts.ticks, 2000);
    assert!(report.cut_files.is_empty());
    // Every topic of the sample is shown (issue 12: faults and tooth contacts too).
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    assert_eq!(report.counts.tooth_contact_ticks, 2000);
    assert_eq!(report.counts.fault_messages, 1);
    // Wedging onsets agree with `info`.
    let info = gearbox_sim::record::info(SAMPLE).unwrap();
    let info_events: u64 = info.wedging.iter().map(|w| w.events).sum();
    assert_eq!(report.counts.wedging_onsets, info_events);
    assert!(info_events > 0);

    let rrd = read_rrd(&out);
    let e = |p: &str| {
        rrd.entities
            .get(p)
            .unwrap_or_else(|| panic!("entity {p} missing; have {:?}", rrd.entities.keys().collect::<Vec<_>>()))
    };
    assert!(
        rrd.timelines.contains(viz::SIM_TIME) && rrd.timelines.contains(viz::CARRIER_MILLIREV),
        "{:?}",
        rrd.timelines
    );
    assert!(rrd.blueprint_chunks > 0, "a blueprint is sent");
    for j in 1..=3 {
        for gear in ["sun", "ring"] {
            for flank in ["drive", "back"] {
                let s = e(&paths::tooth_force(j, gear, flank));
                assert_eq!(s.rows, 2000, "{j} {gear} {flank}");
                assert!(
                    s.archetypes.contains("Scalars") && s.archetypes.contains("SeriesLines"),
                    "{:?}",
                    s.archetypes
                );
            }
            let st = e(&paths::contact_state(j, gear));
            assert!(
                st.archetypes.contains("StateChange") && st.archetypes.contains("StateConfiguration"),
                "{:?}",
                st.archetypes
            );
            assert!(st.rows >= 2, "states change in the sample");
            assert_eq!(e(&paths::radial_closure(j, gear)).rows, 2000);
        }
        for c in ["radial", "tangential", "magnitude"] {
            assert_eq!(e(&paths::planet_bearing(j, c)).rows, 2000);
        }
        assert_eq!(e(&paths::load_sharing(j)).rows, 2000);
        let p = e(&paths::planet(j));
        assert!(
            p.archetypes.contains("Transform3D") && p.archetypes.contains("LineStrips2D"),
            "{:?}",
            p.archetypes
        );
        assert_eq!(p.rows as u64, report.counts.schematic_frames);
        assert!(e(&paths::planet_bearing_load(j)).archetypes.contains("Arrows2D"));
    }
    assert_eq!(e(paths::CARRIER_RING_BEARING).rows, 2000);
    // 200 Hz schematic over 2 s: the first tick, then every 5 ms.
    assert_eq!(report.counts.schematic_frames, 401);
    for p in [paths::MESH_FORCES, paths::GRAVITY] {
        assert!(e(p).archetypes.contains("Arrows2D"));
        assert_eq!(e(p).rows, 401);
    }
    assert!(e(paths::MESH_CONTACTS).archetypes.contains("Points2D"));
    assert!(e(paths::SCHEMATIC).archetypes.contains("AnnotationContext"));
    assert!(e(paths::LEGEND).archetypes.contains("TextDocument"));
    let ev = e(paths::EVENTS);
    assert!(ev.archetypes.contains("TextLog"));
    // One onset per event; an end for each but those still wedged at the end.
    assert!(
        ev.rows as u64 >= info_events && ev.rows as u64 <= 2 * info_events,
        "{} events",
        ev.rows
    );
    assert_eq!(e(paths::CARRIER_ANGLE).rows, 2000);
    // 10 kHz vibration over 2 s; the sample has no commands (simulate takes none).
    assert_eq!(rrd.entities.get(paths::VIBRATION_X).map_or(0, |e| e.rows), 20_000);
    assert_eq!(rrd.entities.get(paths::CMD_TORQUE).map_or(0, |e| e.rows), 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_tick_schematic() {
    let dir = tmp("every");
    let out = dir.join("every.rrd");
    let r = replay_to(
        Path::new(SAMPLE),
        &out,
        &LoggerOptions {
            schematic_rate_hz: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(r.counts.schematic_frames, 2000);
    assert_eq!(read_rrd(&out).entities[paths::MESH_FORCES].rows, 2000);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_bag() {
    let dir = tmp("missing");
    let err = replay_to(&dir.join("nope"), &dir.join("o.rrd"), &LoggerOptions::default()).unwrap_err();
    assert!(matches!(err, VizError::NotFound { .. }), "{err}");
    assert!(err.to_string().contains("no such file"), "{err}");
    // The CLI says so and fails before creating the output.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
        .args(["replay"])
        .arg(dir.join("nope"))
        .arg("--save")
        .arg(dir.join("cli.rrd"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no such file"), "{stderr}");
    assert!(!dir.join("cli.rrd").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn not_mcap() {
    let dir = tmp("notmcap");
    let bag = dir.join("bag");
    std::fs::create_dir_all(&bag).unwrap();
    std::fs::write(bag.join("bag_0.mcap"), b"this is not an MCAP file at all\n").unwrap();
    let err = replay_to(&bag, &dir.join("o.rrd"), &LoggerOptions::default()).unwrap_err();
    let msg = format!("{:#}", anyhow::Error::from(err));
    assert!(msg.contains("not an MCAP file"), "{msg}");
    // A directory without .mcap files.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let err = replay_to(&empty, &dir.join("o2.rrd"), &LoggerOptions::default()).unwrap_err();
    assert!(err.to_string().contains("no .mcap files"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unknown_types_only() {
    let dir = tmp("unknown");
    let path = dir.join("other.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
        let s = w.add_schema("foo_msgs/msg/Bar", "ros2msg", b"int32 x").unwrap();
        let c = w.add_channel(s, "/foo", "cdr", &Default::default()).unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: c,
                sequence: 0,
                log_time: 1,
                publish_time: 1,
            },
            &[0, 1, 0, 0, 7, 0, 0, 0],
        )
        .unwrap();
        w.finish().unwrap();
    }
    let err = replay_to(&path, &dir.join("o.rrd"), &LoggerOptions::default()).unwrap_err();
    assert!(matches!(err, VizError::NothingToReplay { .. }), "{err}");
    assert!(err.to_string().contains("/foo (foo_msgs/msg/Bar)"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn truncated_file_replays_what_it_can() {
    let dir = tmp("cut");
    let bag = dir.join("cut");
    std::fs::create_dir_all(&bag).unwrap();
    let src = std::fs::read(Path::new(SAMPLE).join("sample_0.mcap")).unwrap();
    std::fs::write(bag.join("cut_0.mcap"), &src[..src.len() * 6 / 10]).unwrap();
    let out = dir.join("cut.rrd");
    let r = replay_to(&bag, &out, &LoggerOptions::default()).unwrap();
    assert_eq!(r.cut_files.len(), 1);
    assert!(
        r.counts.ticks > 100 && r.counts.ticks < 2000,
        "{} ticks",
        r.counts.ticks
    );
    assert!(r.to_string().contains("incomplete"), "{r}");
    let rrd = read_rrd(&out);
    assert_eq!(
        rrd.entities[&paths::tooth_force(1, "sun", "drive")].rows as u64,
        r.counts.ticks
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 5: `run --rerun save` streams the live node through the same
/// logger (DDS, so inside a private network namespace).
#[test]
fn run_streams_live_to_an_rrd() {
    if common::reexec_in_netns("run_streams_live_to_an_rrd") {
        return;
    }
    let dir = tmp("live");
    let rrd = dir.join("live.rrd");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
        .args([
            "run",
            "--quiet",
            "--no-record",
            "--duration",
            "1",
            "--rerun",
            "save",
            "--rerun-out",
            rrd.to_str().unwrap(),
            "--report-json",
            dir.join("report.json").to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let dropped = report["rerun_dropped"].as_u64().unwrap() as usize;
    let r = read_rrd(&rrd);
    let rows = |p: &str| r.entities.get(p).map(|e| e.rows).unwrap_or(0);
    // One row per published tick (1000 in 1 s), as in replay; a full
    // stream queue drops and counts, never silently.
    assert_eq!(
        rows("tooth_force/planet_1/sun/drive_N") + dropped,
        1000,
        "{:?}",
        r.entities.keys().collect::<Vec<_>>()
    );
    assert!(dropped < 100, "{dropped} dropped at real time");
    assert!(rows("vibration/accel_x_m_per_s2") >= 9 * (1000 - dropped));
    // Issue 12: the tooth contacts come with each tick, the faults topic's
    // first message (healthy: "No faults") at the start.
    assert_eq!(rows(&paths::tooth_contact(1, "sun", "sun_tooth")) + dropped, 1000);
    assert!(
        rows(paths::FAULTS_ACTIVE) >= 1,
        "the faults message reaches the live view"
    );
    assert!(r.blueprint_chunks > 0);
    assert!(r.timelines.contains("sim_time"));
}

/// The real Rerun viewer binary (pip `rerun-sdk` 0.36.3, installed by
/// scripts/test into its venv), found through its Python package.
fn viewer_binary() -> PathBuf {
    let out = std::process::Command::new(common::test_python())
        .args([
            "-c",
            "import rerun_cli, os; print(os.path.join(os.path.dirname(rerun_cli.__file__), 'rerun'))",
        ])
        .output()
        .expect("the test Python (GEARBOX_TEST_PYTHON, set by scripts/test) runs");
    assert!(
        out.status.success(),
        "the Rerun viewer is missing: run scripts/test, which installs rerun-sdk==0.36.3 into its venv"
    );
    PathBuf::from(String::from_utf8(out.stdout).unwrap().trim())
}

/// Waits until `path` has stopped growing for a second (the viewer saves
/// what it receives as it arrives), then stops the viewer `pid` with SIGTERM.
fn stop_when_saved(pid: u32, path: &Path) {
    let mut last = (0, std::time::Instant::now());
    let start = std::time::Instant::now();
    while start.elapsed() < std::time::Duration::from_secs(60) {
        let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        if len != last.0 {
            last = (len, std::time::Instant::now());
        } else if len > 0 && last.1.elapsed() > std::time::Duration::from_secs(1) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    unsafe { libc::kill(pid as i32, libc::SIGTERM) };
}

fn wait_for_port(port: u16) {
    let start = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            start.elapsed() < std::time::Duration::from_secs(30),
            "the viewer never listened on port {port}"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

/// Issue 5: `replay --connect URL` into a running viewer. The viewer runs as
/// a gRPC server saving what it receives (`rerun --save`), on loopback in a
/// private network namespace; what it saved must be the whole replay.
#[test]
fn replay_connects_to_a_real_viewer() {
    if common::reexec_in_netns("replay_connects_to_a_real_viewer") {
        return;
    }
    let dir = tmp("connect");
    let saved = dir.join("viewer.rrd");
    let mut viewer = std::process::Command::new(viewer_binary())
        .args(["--port", "9877", "--save", saved.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_for_port(9877);
    let out = common::bin()
        .args(["replay", SAMPLE, "--connect", "rerun+http://127.0.0.1:9877/proxy"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    stop_when_saved(viewer.id(), &saved);
    let _ = viewer.wait();
    let r = read_rrd(&saved);
    let rows = |p: &str| r.entities.get(p).map_or(0, |e| e.rows);
    assert_eq!(
        rows("tooth_force/planet_1/sun/drive_N"),
        2000,
        "{:?}",
        r.entities.keys().collect::<Vec<_>>()
    );
    assert_eq!(rows(paths::VIBRATION_X), 20_000);
    assert_eq!(rows(paths::MESH_FORCES), 401);
    assert!(r.entities[paths::EVENTS].archetypes.contains("TextLog"));
    assert!(r.blueprint_chunks > 0, "the blueprint reached the viewer");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 5: `run --rerun spawn` starts the viewer itself (the `rerun` found
/// on PATH) and streams the live node to it. Here PATH leads to a wrapper
/// that starts the real viewer as a saving server, since CI has no display.
#[test]
fn run_spawns_a_real_viewer() {
    if common::reexec_in_netns("run_spawns_a_real_viewer") {
        return;
    }
    let dir = tmp("spawn");
    let saved = dir.join("viewer.rrd");
    let pidfile = dir.join("viewer.pid");
    let wrapper = dir.join("rerun");
    std::fs::write(
        &wrapper,
        format!(
            "#!/bin/sh\necho $$ > '{}'\nexec '{}' --save '{}' \"$@\"\n",
            pidfile.display(),
            viewer_binary().display(),
            saved.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&wrapper, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let path = format!("{}:{}", dir.display(), std::env::var("PATH").unwrap_or_default());
    let report = dir.join("report.json");
    // Not piped: the viewer inherits the node's stdio and outlives it.
    let log = dir.join("run.log");
    let status = common::bin()
        .env("PATH", path)
        .args([
            "run",
            "--quiet",
            "--no-record",
            "--duration",
            "1",
            "--rerun",
            "spawn",
            "--report-json",
            report.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .status()
        .unwrap();
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let pid: u32 = std::fs::read_to_string(&pidfile)
        .expect("the wrapper ran")
        .trim()
        .parse()
        .unwrap();
    // The spawned viewer outlives the node, as a user's would; stop it here.
    stop_when_saved(pid, &saved);
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(report["rerun_failure"].is_null(), "{report}");
    let dropped = report["rerun_dropped"].as_u64().unwrap() as usize;
    let r = read_rrd(&saved);
    let rows = |p: &str| r.entities.get(p).map_or(0, |e| e.rows);
    assert_eq!(
        rows("tooth_force/planet_1/sun/drive_N") + dropped,
        1000,
        "{:?}",
        r.entities.keys().collect::<Vec<_>>()
    );
    assert!(r.blueprint_chunks > 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 12: a faulted run with accelerometers (51.2 kHz) and a tacho, its
/// crack growing by scenario, replayed: each channel at its sample times,
/// the pulses, the faults document changing with the faults topic, the
/// severity series, the tooth-contact series and the faulted tooth on the
/// schematic; counts against the bag as `record::info` reads it.
#[test]
fn faulted_run_with_sensors_to_rrd() {
    let dir = tmp("faulted");
    let scenario = dir.join("growth.yaml");
    std::fs::write(
        &scenario,
        "seed: 1\nduration_s: 1.0\ngrowth_update_s: 0.2\ntimeline:\n  \
         - fault: { at_s: 0.3, name: sun_crack, kind: crack, gear: sun, tooth: 3, severity: 0.1 }\n  \
         - fault_growth: { at_s: 0.5, fault: sun_crack, duration_s: 0.4, to_severity: 0.5 }\n",
    )
    .unwrap();
    let bag = dir.join("bag");
    let out = common::bin()
        .args(["simulate", "--duration", "1", "--scenario"])
        .arg(&scenario)
        .arg("--output")
        .arg(&bag)
        .args([
            "--ros-args",
            "--params-file",
            concat!(env!("CARGO_MANIFEST_DIR"), "/launch_configs/sensors_example.yaml"),
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rrd_path = dir.join("faulted.rrd");
    let report = replay_to(&bag, &rrd_path, &LoggerOptions::default()).unwrap();
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    let info = gearbox_sim::record::info(&bag).unwrap();
    let topic_count = |suffix: &str| {
        info.topics
            .iter()
            .find(|t| t.name.ends_with(suffix))
            .map_or(0, |t| t.message_count)
    };
    // The growth grid (0.2 s) changes the severity at 0.6 and 0.8 s (at 0.4 s
    // nothing has grown yet); with the first message, 3 on the faults topic.
    assert_eq!(topic_count("/faults"), 3);
    assert_eq!(report.counts.fault_messages, 3);
    assert_eq!(report.counts.ticks, 1000);
    assert_eq!(report.counts.tooth_contact_ticks, 1000);
    // 51.2 kHz for 1 s, two channels per sample; no batch lost.
    assert_eq!(report.counts.accelerometer_samples, 51_200);
    assert_eq!(report.counts.accelerometer_gaps, 0);

    let rrd = read_rrd(&rrd_path);
    let e = |p: &str| {
        rrd.entities
            .get(p)
            .unwrap_or_else(|| panic!("entity {p} missing; have {:?}", rrd.entities.keys().collect::<Vec<_>>()))
    };
    for ch in ["top_v", "side_m_per_s2"] {
        let a = e(&paths::accelerometer(ch));
        assert_eq!(a.rows, 51_200, "{ch}");
        assert!(a.archetypes.contains("Scalars") && a.archetypes.contains("SeriesLines"));
    }
    // The tacho: its angle once per tick; a pulse per carrier revolution
    // (none in 1 s at the paper's speed is possible, so count from the bag).
    assert_eq!(e(paths::TACHO_ANGLE).rows, 1000);
    let pulses = tacho_pulses(&bag);
    assert!(pulses.1 > 0, "the sun pulses at least once in 1 s");
    assert_eq!(
        rrd.entities.get(paths::TACHO_CARRIER_PULSE).map_or(0, |e| e.rows),
        pulses.0
    );
    assert_eq!(e(paths::TACHO_SUN_PULSE).rows, pulses.1);
    assert!(e(paths::TACHO_SUN_PULSE).archetypes.contains("SeriesPoints"));
    // The faults document: at 0 (pending), at the onset 0.3 s (active),
    // and at each growth step: 4 states.
    let doc = e(paths::FAULTS_ACTIVE);
    assert!(doc.archetypes.contains("TextDocument"));
    assert_eq!(doc.rows, 4);
    let sev = e(&paths::fault_severity("sun_crack"));
    assert_eq!(sev.rows, 4);
    // Added, onset, two growth steps.
    assert_eq!(e(paths::FAULTS_EVENTS).rows, 4);
    let texts = text_at(&rrd_path, paths::FAULTS_ACTIVE);
    assert!(
        texts[0].contains("pending") && texts[0].contains("sun tooth 3"),
        "{}",
        texts[0]
    );
    assert!(
        texts[1].contains("**ACTIVE**") && texts[1].contains("0.100"),
        "{}",
        texts[1]
    );
    assert!(
        texts[3].contains("**ACTIVE**") && texts[3].contains("0.400"),
        "{}",
        texts[3]
    );
    for j in 1..=3 {
        for gear in ["sun", "ring"] {
            for leaf in [format!("{gear}_tooth"), "planet_tooth".into(), "faulted".into()] {
                assert_eq!(e(&paths::tooth_contact(j, gear, &leaf)).rows, 1000, "{j} {gear} {leaf}");
            }
        }
    }
    // The schematic: tooth labels at every frame, the faulted sun tooth on
    // its pitch circle in every frame (pending, then active).
    let labels = e(paths::TOOTH_LABELS);
    assert!(labels.archetypes.contains("Points2D"));
    assert_eq!(labels.rows as u64, report.counts.schematic_frames);
    assert_eq!(e(paths::FAULTED_TEETH).rows as u64, report.counts.schematic_frames);
    // Sun tooth 3 is in contact at some sun mesh during a sun revolution
    // relative to the carrier, and the faulted series says so.
    let faulted_ticks = faulted_contact_ticks(&bag);
    assert!(faulted_ticks > 0, "the faulted tooth meshes in 0.7 s");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Carrier and sun pulses in the bag's tacho messages.
fn tacho_pulses(bag: &Path) -> (usize, usize) {
    let mut n = (0, 0);
    for (topic, data) in bag_messages(bag) {
        if topic.ends_with("/tacho") {
            let m: gearbox_sim::ros::wire::Tacho = gearbox_sim::record::decode_cdr(&data).unwrap();
            n.0 += m.carrier_pulse_times_s.len();
            n.1 += m.sun_pulse_times_s.len();
        }
    }
    n
}

/// Ticks after the onset with sun tooth 3 in contact at a sun mesh.
fn faulted_contact_ticks(bag: &Path) -> usize {
    bag_messages(bag)
        .into_iter()
        .filter(|(t, _)| t.ends_with("/tooth_contacts"))
        .map(|(_, d)| gearbox_sim::record::decode_cdr::<gearbox_sim::ros::faults::ToothContactsMsg>(&d).unwrap())
        .filter(|m| m.header.stamp.as_nanos() >= 300_000_000)
        .filter(|m| m.meshes.iter().step_by(2).any(|x| x.gear_tooth.contains(&3)))
        .count()
}

fn bag_messages(bag: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = vec![];
    for f in gearbox_sim::record::bag_files(bag).unwrap() {
        let buf = std::fs::read(&f).unwrap();
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            out.push((m.channel.topic.clone(), m.data.into_owned()));
        }
    }
    out
}

/// The text of every row of a TextDocument entity, in time order.
fn text_at(rrd: &Path, entity: &str) -> Vec<String> {
    let f = std::io::BufReader::new(std::fs::File::open(rrd).unwrap());
    let mut rows: Vec<(i64, String)> = vec![];
    for msg in DecoderApp::decode_eager(f).unwrap() {
        let LogMsg::ArrowMsg(store, arrow) = msg.unwrap() else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
        if store.kind() == rerun::StoreKind::Blueprint
            || chunk.entity_path().to_string().trim_start_matches('/') != entity
        {
            continue;
        }
        let times: Vec<i64> = chunk
            .timelines()
            .iter()
            .find(|(t, _)| t.as_str() == viz::SIM_TIME)
            .map(|(_, c)| c.times_raw().to_vec())
            .unwrap_or_default();
        let text = rerun::TextDocument::descriptor_text();
        for (i, t) in chunk.iter_slices::<String>(text.component).enumerate() {
            rows.push((
                times.get(i).copied().unwrap_or(0),
                t.first().map(|s| s.as_str().to_owned()).unwrap_or_default(),
            ));
        }
    }
    rows.sort_by_key(|r| r.0);
    rows.into_iter().map(|r| r.1).collect()
}
