//! Damaged bags never crash the readers (issue 31): seeded mutations of a
//! recorded bag (bit flips, truncations, overwritten length and size fields)
//! through the library calls of `info`, `export`, `repair` and `replay`, in
//! process; one spawned run per command for the exit code and message; the
//! minimised inputs that crashed before (tests/corpus/); a read under a
//! 1 GiB address-space cap of a bag whose headers claim petabytes; and
//! `repair` of one flipped bit keeping every other chunk byte for byte.
//!
//! `GEARBOX_FUZZ_CASES` (default 48) sets the number of mutated bags;
//! `GEARBOX_FUZZ_SEED` the first seed (case i uses seed + i).

use mcap::records::{op, Record};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
}

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-fuzz-bags-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The base recording: 0.3 s of every telemetry topic and the housing
/// accelerometer, as `simulate --output` records them, in chunks of 32 KiB
/// closed by size only, so that the bag (and so every case) is the same on
/// every run.
fn base() -> &'static (Vec<u8>, Vec<u8>) {
    use gearbox_sim::record::{self, RecordOptions, RunInfo, SensorTopics, SinkOptions, TelemetryRecorder};
    static BASE: OnceLock<(Vec<u8>, Vec<u8>)> = OnceLock::new();
    BASE.get_or_init(|| {
        let dir = scratch("base");
        let out = dir.join("bag");
        let cfg = gearbox_sim::config::ConfigSource::default().load().unwrap();
        let mut sim = gearbox_sim::sim::Simulation::new(&cfg).unwrap();
        let mut s = gearbox_sim::telemetry::Sample::for_model(sim.model());
        let mut rec = TelemetryRecorder::create(
            &out,
            record::dof_names(sim.model()),
            RunInfo::for_config(&cfg, 0),
            SinkOptions::default(),
            RecordOptions {
                chunk_size_bytes: 32 << 10,
                flush_interval: None,
                sync_on_flush: false,
                ..Default::default()
            },
        )
        .unwrap();
        let mut vib = gearbox_sim::sensors::Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs());
        let mut msgs = gearbox_sim::ros::wire::SensorMessages::new(&cfg.sensors, cfg.model.carrier_speed_rad_per_s());
        let topics = SensorTopics::add(&mut rec, &msgs).unwrap();
        for _ in 0..(0.3 * cfg.simulation.tick_rate_hz) as u64 {
            sim.advance_tick(&mut vib).unwrap();
            sim.fill_sample(&mut s);
            rec.record(&s).unwrap();
            topics
                .write(&mut rec, &mut msgs, s.t_secs, s.carrier_angle_rad, vib.batch())
                .unwrap();
            vib.clear();
        }
        rec.finish().unwrap();
        let mcap = record::bag_files(&out).unwrap().remove(0);
        let r = (
            std::fs::read(&mcap).unwrap(),
            std::fs::read(out.join("metadata.yaml")).unwrap(),
        );
        let _ = std::fs::remove_dir_all(&dir);
        r
    })
}

/// Top-level records of a well-formed file: (offset, opcode, body length).
fn records(buf: &[u8]) -> Vec<(usize, u8, u64)> {
    let mut v = Vec::new();
    let mut pos = 8;
    while pos + 9 <= buf.len() {
        let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().unwrap());
        v.push((pos, buf[pos], len));
        if buf[pos] == op::FOOTER || len > (buf.len() - pos - 9) as u64 {
            break;
        }
        pos += 9 + len as usize;
    }
    v
}

/// Values a damaged length field takes: the extremes, the one of the issue's
/// abort, sizes just past what is there, and random ones.
fn wild(rng: &mut ChaCha8Rng, near: u64) -> u64 {
    match rng.random_range(0..9) {
        0 => u64::MAX,
        1 => 1 << 63,
        2 => 4_246_963_759_291_834_923,
        3 => u32::MAX as u64,
        4 => 0,
        5 => near.wrapping_add(1),
        6 => near.wrapping_sub(1),
        7 => 1 << 50,
        _ => rng.random(),
    }
}

/// One damaged copy of `base`, and what was done to it.
fn mutate(base: &[u8], rng: &mut ChaCha8Rng) -> (Vec<u8>, String) {
    let mut b = base.to_vec();
    let recs = records(base);
    let chunks: Vec<_> = recs.iter().filter(|r| r.1 == op::CHUNK).copied().collect();
    let put = |b: &mut Vec<u8>, at: usize, v: u64| {
        if at + 8 <= b.len() {
            b[at..at + 8].copy_from_slice(&v.to_le_bytes());
        }
    };
    match rng.random_range(0..6) {
        0 => {
            let n = rng.random_range(1..=8);
            let mut at = Vec::new();
            for _ in 0..n {
                let i = rng.random_range(0..b.len());
                b[i] ^= 1 << rng.random_range(0..8);
                at.push(i);
            }
            (b, format!("bits flipped at {at:?}"))
        }
        1 => {
            let n = rng.random_range(0..b.len());
            b.truncate(n);
            (b, format!("truncated to {n} bytes"))
        }
        2 => {
            let (at, _, len) = recs[rng.random_range(0..recs.len())];
            let v = wild(rng, len);
            put(&mut b, at + 1, v);
            (b, format!("record length at {at} set to {v}"))
        }
        3 if !chunks.is_empty() => {
            let (at, _, _) = chunks[rng.random_range(0..chunks.len())];
            // Chunk body: start, end, uncompressed size, CRC, compression, compressed size.
            let clen = u32::from_le_bytes(b[at + 37..at + 41].try_into().unwrap()) as usize;
            let (field, off) = match rng.random_range(0..4) {
                0 => ("uncompressed size", at + 9 + 16),
                1 => ("compression length", at + 9 + 28),
                2 => ("compressed size", at + 9 + 32 + clen),
                _ => ("message start time", at + 9),
            };
            let old = u64::from_le_bytes(b[off..off + 8].try_into().unwrap());
            let v = wild(rng, old);
            if field == "compression length" {
                b[off..off + 4].copy_from_slice(&(v as u32).to_le_bytes());
            } else {
                put(&mut b, off, v);
            }
            (b, format!("chunk at {at}: {field} set to {v}"))
        }
        4 => {
            let at = rng.random_range(0..b.len());
            let v = wild(rng, 0);
            put(&mut b, at, v);
            (b, format!("8 bytes at {at} set to {v}"))
        }
        _ => {
            let (at, _, len) = chunks[rng.random_range(0..chunks.len())];
            let i = at + 9 + rng.random_range(0..len as usize);
            b[i] ^= 1 << rng.random_range(0..8);
            (b, format!("one bit flipped in the chunk at {at} (byte {i})"))
        }
    }
}

/// A bag directory holding `mcap` (as `bag_0.mcap`) and the original `metadata.yaml`.
fn bag_dir(dir: &Path, mcap: &[u8], metadata: &[u8]) -> PathBuf {
    let bag = dir.join("bag");
    let _ = std::fs::remove_dir_all(&bag);
    std::fs::create_dir_all(&bag).unwrap();
    std::fs::write(bag.join("bag_0.mcap"), mcap).unwrap();
    std::fs::write(bag.join("metadata.yaml"), metadata).unwrap();
    bag
}

fn chain(e: &dyn std::error::Error) -> String {
    gearbox_sim::record::error_chain(e)
}

/// Runs the four readers on the bag in `bag`; returns the panics and the
/// broken promises (command, message): an error must name the bag or its
/// file; a repaired bag must read back complete and undamaged.
fn readers(bag: &Path, out: &Path) -> Vec<(&'static str, String)> {
    let mut crashes = Vec::new();
    let mut run =
        |cmd: &'static str, f: &mut dyn FnMut() -> Result<(), String>| match catch_unwind(AssertUnwindSafe(&mut *f)) {
            Ok(Ok(())) => {}
            Ok(Err(msg)) if !msg.contains(&bag.display().to_string()) => {
                crashes.push((cmd, format!("the error does not name the bag: {msg}")))
            }
            Ok(Err(_)) => {}
            Err(p) => crashes.push((
                cmd,
                p.downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default(),
            )),
        };
    run("info", &mut || {
        gearbox_sim::record::info(bag).map(drop).map_err(|e| chain(&e))
    });
    run("export", &mut || {
        gearbox_sim::export::export_parquet(bag, &out.join("parquet"))
            .map(drop)
            .map_err(|e| chain(&e))
    });
    run("replay", &mut || {
        let (rec, _storage) = rerun::RecordingStreamBuilder::new("fuzz").memory().unwrap();
        gearbox_sim::viz::replay(bag, rec, &Default::default())
            .map(drop)
            .map_err(|e| chain(&e))
    });
    run("repair", &mut || {
        gearbox_sim::record::repair(bag).map_err(|e| chain(&e))?;
        let back = gearbox_sim::record::info(bag).map_err(|e| chain(&e))?;
        if back.is_complete() && back.files.iter().all(|f| f.damage.is_empty()) {
            Ok(())
        } else {
            panic!("the repaired bag does not read back whole: {back}")
        }
    });
    crashes
}

#[test]
fn mutated_bags_do_not_crash_the_readers() {
    let (mcap, meta) = base();
    let cases = env_u64("GEARBOX_FUZZ_CASES", 48);
    let seed = env_u64("GEARBOX_FUZZ_SEED", 31);
    let dir = scratch("mutated");
    // Panics are counted here, not printed once each.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut crashes = Vec::new();
    let mut damaged_seen = 0;
    for i in 0..cases {
        let mut rng = ChaCha8Rng::seed_from_u64(seed + i);
        let (bytes, what) = mutate(mcap, &mut rng);
        let bag = bag_dir(&dir, &bytes, meta);
        if let Ok(info) = gearbox_sim::record::info(&bag) {
            damaged_seen += info.files.iter().any(|f| !f.damage.is_empty()) as u64;
        }
        for (cmd, msg) in readers(&bag, &dir) {
            crashes.push(format!("seed {} ({what}): {cmd}: {msg}", seed + i));
        }
    }
    std::panic::set_hook(hook);
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!(
        "{cases} mutated bags (seeds {seed}..{}), 4 readers each: {} crashes; {damaged_seen} reported damage",
        seed + cases,
        crashes.len()
    );
    assert!(crashes.is_empty(), "{} crashes:\n{}", crashes.len(), crashes.join("\n"));
}

/// A copy of the base bag whose first chunk claims a petabyte uncompressed,
/// whose second chunk's record claims a petabyte of length, and whose
/// attachment claims a petabyte of data.
fn petabyte_bag() -> Vec<u8> {
    let (mcap, _) = base();
    let mut b = mcap.clone();
    let recs = records(mcap);
    let chunks: Vec<_> = recs.iter().filter(|r| r.1 == op::CHUNK).collect();
    assert!(chunks.len() >= 3, "the base bag has {} chunks", chunks.len());
    let pb = 1u64 << 50;
    b[chunks[0].0 + 25..chunks[0].0 + 33].copy_from_slice(&pb.to_le_bytes());
    b[chunks[1].0 + 1..chunks[1].0 + 9].copy_from_slice(&pb.to_le_bytes());
    b
}

/// Each command under a 1 GiB address-space cap on the petabyte bag: no
/// abort, no signal; a clean exit naming the file, with the damage said.
#[test]
fn petabyte_headers_under_a_1_gib_address_space_cap() {
    let (_, meta) = base();
    let dir = scratch("petabyte");
    let bag = bag_dir(&dir, &petabyte_bag(), meta);
    let file = bag.join("bag_0.mcap").display().to_string();
    let cases: [(&str, Vec<String>); 4] = [
        ("info", vec!["info".into(), bag.display().to_string()]),
        (
            "export",
            vec![
                "export".into(),
                bag.display().to_string(),
                "--parquet".into(),
                dir.join("pq").display().to_string(),
            ],
        ),
        (
            "replay",
            vec![
                "replay".into(),
                bag.display().to_string(),
                "--save".into(),
                dir.join("out.rrd").display().to_string(),
            ],
        ),
        ("repair", vec!["repair".into(), bag.display().to_string()]),
    ];
    for (name, args) in cases {
        let mut c = bin();
        c.args(&args);
        // SAFETY: setrlimit is async-signal-safe; nothing else runs in the child before exec.
        unsafe {
            use std::os::unix::process::CommandExt;
            c.pre_exec(|| {
                let lim = libc::rlimit {
                    rlim_cur: 1 << 30,
                    rlim_max: 1 << 30,
                };
                if libc::setrlimit(libc::RLIMIT_AS, &lim) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let out = c.output().unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let code = out.status.code();
        assert!(
            matches!(code, Some(0..=2)),
            "{name}: exit {:?} (a signal or an abort):\n{text}",
            out.status
        );
        // Read on, or stopped: either way the file and the claim are named.
        assert!(
            text.contains(&file) && text.contains("1125899906842624"),
            "{name} (exit {code:?}) does not name the file and the claimed size:\n{text}"
        );
        if name == "replay" {
            assert_eq!(code, Some(1), "replay stops at damage:\n{text}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The messages of an undamaged file by chunk: (topic, log time, publish time, sequence, data).
type Msg = (String, u64, u64, u32, Vec<u8>);

fn messages_by_chunk(buf: &[u8]) -> Vec<Vec<Msg>> {
    let mut topics = std::collections::BTreeMap::new();
    let mut out = Vec::new();
    for r in mcap::read::LinearReader::new(buf).unwrap() {
        if let Record::Chunk { header, data } = r.unwrap() {
            let mut msgs = Vec::new();
            for r in mcap::read::ChunkReader::new(header, &data).unwrap() {
                match r.unwrap() {
                    Record::Channel(c) => {
                        topics.insert(c.id, c.topic.clone());
                    }
                    Record::Message { header: h, data } => msgs.push((
                        topics[&h.channel_id].clone(),
                        h.log_time,
                        h.publish_time,
                        h.sequence,
                        data.into_owned(),
                    )),
                    _ => {}
                }
            }
            out.push(msgs);
        }
    }
    out
}

/// Every message of a file in file order (the repaired file, trusted: written by us).
fn messages(buf: &[u8]) -> Vec<Msg> {
    mcap::MessageStream::new(buf)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (
                m.channel.topic.clone(),
                m.log_time,
                m.publish_time,
                m.sequence,
                m.data.into_owned(),
            )
        })
        .collect()
}

#[test]
fn repair_of_one_flipped_bit_loses_that_chunk_only() {
    let (mcap, meta) = base();
    let chunks: Vec<_> = records(mcap).into_iter().filter(|r| r.1 == op::CHUNK).collect();
    let by_chunk = messages_by_chunk(mcap);
    assert_eq!(by_chunk.len(), chunks.len());
    let dir = scratch("one-bit");
    for k in [1, chunks.len() / 2, chunks.len() - 1] {
        let (at, _, len) = chunks[k];
        let mut b = mcap.clone();
        // A bit of the compressed bytes, past the header (the last quarter of the record).
        let i = at + 9 + (len as usize * 3 / 4);
        b[i] ^= 0x10;
        let bag = bag_dir(&dir, &b, meta);
        let report = gearbox_sim::record::repair(&bag).unwrap();
        let f = &report.files[0];
        assert!(f.rewritten, "chunk {k}: {report}");
        assert_eq!(f.lost.len(), 1, "chunk {k}: {report}");
        assert_eq!(f.lost[0].offset, at as u64, "chunk {k}: {report}");
        assert!(report.to_string().contains("lost"), "{report}");
        let want: Vec<Msg> = by_chunk
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != k)
            .flat_map(|(_, m)| m.iter().cloned())
            .collect();
        let got = messages(&std::fs::read(bag.join("bag_0.mcap")).unwrap());
        assert_eq!(got.len(), want.len(), "chunk {k}: message count");
        assert!(got == want, "chunk {k}: the kept messages differ from the original's");
        assert!(!by_chunk[k].is_empty());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// One spawned run per command on a damaged bag: exit 0 (read on, damage
/// said) or 1 (stopped), the file and the reason on stderr or stdout.
#[test]
fn commands_exit_cleanly_and_name_the_file() {
    let (mcap, meta) = base();
    let dir = scratch("spawn");
    let chunks: Vec<_> = records(mcap).into_iter().filter(|r| r.1 == op::CHUNK).collect();
    let mut b = mcap.clone();
    let (at, _, len) = chunks[1];
    b[at + 9 + len as usize / 2] ^= 1;
    for (cmd, extra, want_code) in [
        ("info", vec![], 0),
        (
            "export",
            vec!["--parquet".to_string(), dir.join("pq").display().to_string()],
            0,
        ),
        (
            "replay",
            vec!["--save".to_string(), dir.join("o.rrd").display().to_string()],
            1,
        ),
        ("repair", vec![], 0),
    ] {
        let bag = bag_dir(&dir, &b, meta);
        let out = bin().arg(cmd).arg(&bag).args(&extra).output().unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(out.status.code(), Some(want_code), "{cmd}:\n{text}");
        assert!(
            text.contains(&bag.join("bag_0.mcap").display().to_string()) && text.contains(&format!("at byte {at}")),
            "{cmd} does not name the file and the damaged offset:\n{text}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The minimised inputs that crashed the readers before issue 31, each a
/// named regression test: the readers neither panic nor abort on it.
fn corpus_case(name: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus").join(name);
    let bytes = std::fs::read(&path).unwrap();
    let dir = scratch(name);
    let bag = bag_dir(&dir, &bytes, b"");
    std::fs::remove_file(bag.join("metadata.yaml")).unwrap();
    let crashes = readers(&bag, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(crashes.is_empty(), "{name}: {crashes:?}");
}

/// A top-level record claiming 2^64 - 1 bytes: the mcap reader's slice
/// index panicked (`linear_reader.rs:543`, exit 101).
#[test]
fn issue31_record_length_u64_max() {
    corpus_case("record-length-u64-max.mcap");
}

/// A record inside a chunk claiming 2^59 bytes: `memory allocation of
/// 576460752303423660 bytes failed`, abort (exit 134).
#[test]
fn issue31_chunk_record_length_aborts_allocation() {
    corpus_case("chunk-record-length-2e59.mcap");
}

/// A record inside a chunk claiming more than `isize::MAX` bytes:
/// `capacity overflow` panic (exit 101).
#[test]
fn issue31_chunk_record_length_capacity_overflow() {
    corpus_case("chunk-record-length-over-isize.mcap");
}

/// A record inside a chunk claiming 2^64 - 1 bytes: "attempted to read past
/// end of buffer" panic (exit 101).
#[test]
fn issue31_chunk_record_length_u64_max() {
    corpus_case("chunk-record-length-u64-max.mcap");
}

/// Outcome of one spawned command: `None` when it exited 0, 1 or 2.
fn crash_of(mut child: std::process::Child) -> Option<String> {
    // A hang is a crash too: the issue counts a run past 30 s as one.
    let start = std::time::Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return match st.code() {
                Some(0..=2) => None,
                Some(c) => Some(format!("exit {c}")),
                None => Some(format!("{st}")),
            };
        }
        if start.elapsed() > std::time::Duration::from_secs(30) {
            let _ = child.kill();
            let _ = child.wait();
            return Some("hang past 30 s".into());
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// The issue's experiment: the four commands spawned on mutated bags.
/// `GEARBOX_FUZZ_SPAWN_BAGS` (default 2) bags; `GEARBOX_FUZZ_BIN` runs
/// another build of the program (say, the one before this fix) instead;
/// `GEARBOX_FUZZ_KEEP=DIR` keeps each crashing input there (to minimise).
#[test]
fn spawned_commands_on_mutated_bags() {
    let (mcap, meta) = base();
    let bags = env_u64("GEARBOX_FUZZ_SPAWN_BAGS", 2);
    let seed = env_u64("GEARBOX_FUZZ_SEED", 31);
    let program = std::env::var("GEARBOX_FUZZ_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_gearbox-sim").into());
    let dir = scratch("spawned");
    let mut crashes: Vec<String> = Vec::new();
    let mut per_cmd = std::collections::BTreeMap::<&str, u64>::new();
    for i in 0..bags {
        let mut rng = ChaCha8Rng::seed_from_u64(seed + i);
        let (bytes, what) = mutate(mcap, &mut rng);
        for cmd in ["info", "export", "replay", "repair"] {
            let bag = bag_dir(&dir, &bytes, meta);
            let mut c = Command::new(&program);
            c.arg(cmd).arg(&bag);
            match cmd {
                "export" => {
                    c.arg("--parquet").arg(dir.join("pq"));
                }
                "replay" => {
                    c.arg("--save").arg(dir.join("o.rrd"));
                }
                _ => {}
            }
            let child = c
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .unwrap();
            if let Some(how) = crash_of(child) {
                if let Some(keep) = std::env::var_os("GEARBOX_FUZZ_KEEP") {
                    let k = Path::new(&keep).join(format!("seed-{}", seed + i));
                    std::fs::create_dir_all(&k).unwrap();
                    std::fs::write(k.join("bag_0.mcap"), &bytes).unwrap();
                }
                *per_cmd.entry(cmd).or_default() += 1;
                crashes.push(format!("seed {} ({what}): {cmd}: {how}", seed + i));
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!(
        "{bags} mutated bags x 4 commands = {} runs of {program}: {} crashed {per_cmd:?}",
        bags * 4,
        crashes.len()
    );
    assert!(crashes.is_empty(), "{} crashes:\n{}", crashes.len(), crashes.join("\n"));
}
