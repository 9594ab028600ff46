//! Real-time behaviour of `gearbox-sim run`, measured from outside:
//!
//!     cargo bench --bench realtime [-- --duration SECS] [--load N] [--scenario FILE] [--ros-args ...]     (root: runs in a private network namespace)
//!
//! `--scenario FILE` drives the node from a scenario (docs/SCENARIOS.md):
//! e.g. a tooth fault that appears mid-run, whose regimes are then met
//! in real time rather than in the start-up prewarm.
//! `--load N` runs N busy threads (normal priority) in this process for the
//! whole run: a competing load, like a busy ROS 2 peer. The node's real-time
//! placement follows its own settings, e.g. `GEARBOX_PHYSICS_CPU=off` or
//! `GEARBOX_MEMORY_LOCK=off` in the environment for an A/B comparison.
//!
//! Starts the real binary at 1 kHz ticks, real-time factor 1, for 60 s by
//! default, subscribes to its tooth forces from this (separate) process over
//! RustDDS, and reports: tick lateness (p50/p99/max, from the node's own
//! end-of-run report), simulated minus wall time at the end, dropped
//! samples, and publish-to-receive latency (DDS source timestamp to the
//! subscriber's receive timestamp, same clock). Targets: lateness p99 < 200 us,
//! |drift| < 1 ms, latency p99 < 2 ms.

use gearbox_sim::ros::wire::ToothForces;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions, QosProfile};
use std::process::Command;
use std::time::{Duration, Instant};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let flag = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1));
    let duration: f64 = flag("--duration").and_then(|v| v.parse().ok()).unwrap_or(60.0);
    let load: usize = flag("--load").and_then(|v| v.parse().ok()).unwrap_or(0);
    let scenario: Vec<String> = flag("--scenario").map_or(Vec::new(), |f| vec!["--scenario".into(), f.clone()]);
    // Everything after `--ros-args` goes to the node (sensors, faults, ...).
    let node_args: Vec<String> = args.iter().position(|a| a == "--ros-args").map_or(Vec::new(), |i| {
        args[i..].iter().filter(|a| *a != "--bench").cloned().collect()
    });
    // (cargo bench appends `--bench`.)
    if std::env::var_os("GEARBOX_IN_NETNS").is_none() {
        let status = Command::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/netns-run"))
            .arg(std::env::current_exe().unwrap())
            .args(["--duration", &duration.to_string(), "--load", &load.to_string()])
            .args(&scenario)
            .args(&node_args)
            .env("GEARBOX_IN_NETNS", "1")
            .status()
            .expect("scripts/netns-run");
        std::process::exit(status.code().unwrap_or(1));
    }
    let bin = concat!(env!("CARGO_MANIFEST_DIR"), "/target/release/gearbox-sim");
    let report = std::env::temp_dir().join(format!("gearbox-realtime-{}.json", std::process::id()));
    let ctx = Context::new().unwrap();
    let mut node = ctx
        .new_node(NodeName::new("/bench", "latency").unwrap(), NodeOptions::new())
        .unwrap();
    let qos = QosProfile::subscription_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1000 });
    let topic = node
        .create_topic(
            &Name::new("/gearbox", "tooth_forces").unwrap(),
            MessageTypeName::new("gearbox_msgs", "ToothForces"),
            &qos,
        )
        .unwrap();
    let sub = node.create_subscription::<ToothForces>(&topic, None).unwrap();
    let mut child = Command::new(bin)
        .args([
            "run",
            "--quiet",
            "--no-record",
            "--duration",
            &duration.to_string(),
            "--report-json",
            report.to_str().unwrap(),
        ])
        .args(&scenario)
        .args(&node_args)
        .spawn()
        .expect("build first: cargo build --release");
    let loadavg = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let cpu_before = cpu_times();
    let stop_load = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let hogs: Vec<_> = (0..load)
        .map(|_| {
            let stop = stop_load.clone();
            std::thread::spawn(move || {
                let mut x = 1u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    for _ in 0..10_000 {
                        x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                    }
                }
            })
        })
        .collect();
    let mut latencies_us: Vec<f64> = Vec::new();
    let mut received = 0u64;
    let start = Instant::now();
    loop {
        while let Ok(Some((_, info))) = sub.take() {
            received += 1;
            if let (Some(src), Some(rcv)) = (info.source_timestamp(), info.received_timestamp()) {
                latencies_us.push((rcv.to_nanos() - src.to_nanos()) as f64 / 1e3);
            }
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if start.elapsed() > Duration::from_secs_f64(duration * 2.0 + 30.0) {
            let _ = child.kill();
            panic!("node did not finish");
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    stop_load.store(true, std::sync::atomic::Ordering::Relaxed);
    for h in hogs {
        let _ = h.join();
    }
    let cpu_after = cpu_times();
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).expect("run report")).unwrap();
    latencies_us.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        latencies_us
            .get(((q * latencies_us.len() as f64) as usize).min(latencies_us.len().saturating_sub(1)))
            .copied()
            .unwrap_or(f64::NAN)
    };
    println!(
        "gearbox-sim run, {duration} s at 1 kHz, real-time factor 1 ({} ticks), competing load: {load} busy threads{}{}",
        r["ticks"],
        scenario.join(" ").replace("--scenario", ", scenario"),
        if node_args.is_empty() {
            String::new()
        } else {
            format!(", node {}", node_args.join(" "))
        }
    );
    println!(
        "machine: load average {} at the start; per CPU over the run: {}",
        loadavg.split_whitespace().take(3).collect::<Vec<_>>().join(" "),
        cpu_before
            .iter()
            .zip(&cpu_after)
            .enumerate()
            .map(|(i, (b, a))| format!(
                "CPU{i} steal {} ms, irq+softirq {} ms, idle {} ms",
                (a[2] - b[2]) * 10,
                (a[1] - b[1]) * 10,
                (a[0] - b[0]) * 10
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
    let rt = &r["realtime"];
    println!(
        "placement: {}; memory: {}; physics thread: {} minor + {} major page faults, {} preemptions, SCHED_FIFO given up {} times",
        rt["placement"].as_str().unwrap_or("?"),
        rt["memory"].as_str().unwrap_or("?"),
        r["physics_minor_faults"],
        r["physics_major_faults"],
        r["physics_preemptions"],
        r["realtime_priority_yields"]
    );
    println!(
        "tick lateness: p50 {} us, p99 {} us, max {:.0} us (target p99 < 200 us)",
        r["lateness_p50_us"],
        r["lateness_p99_us"],
        r["lateness_max_us"].as_f64().unwrap_or(f64::NAN)
    );
    println!(
        "simulated minus wall time at the end: {:.3} ms (target within 1 ms)",
        r["final_drift_ms"].as_f64().unwrap_or(f64::NAN)
    );
    println!("overruns {}, dropped samples {}", r["overruns"], r["dropped_samples"]);
    println!(
        "regimes built ahead on the warmer thread: {} ({} requests skipped); built between ticks: {}",
        r["warmed_regimes"], r["warm_requests_skipped"], r["regimes_built"]
    );
    println!("publish-to-receive latency over {} samples ({} received): p50 {:.0} us, p99 {:.0} us, max {:.0} us (target p99 < 2000 us)", latencies_us.len(), received, pct(0.5), pct(0.99), latencies_us.last().copied().unwrap_or(f64::NAN));
    let _ = std::fs::remove_file(report);
}

/// Per CPU from /proc/stat, in clock ticks (USER_HZ, 10 ms): idle, irq + softirq, steal.
fn cpu_times() -> Vec<[u64; 3]> {
    std::fs::read_to_string("/proc/stat")
        .unwrap_or_default()
        .lines()
        .filter(|l| l.starts_with("cpu") && l.as_bytes().get(3).is_some_and(u8::is_ascii_digit))
        .map(|l| {
            let f: Vec<u64> = l.split_whitespace().skip(1).filter_map(|v| v.parse().ok()).collect();
            let at = |i: usize| f.get(i).copied().unwrap_or(0);
            [at(3), at(5) + at(6), at(7)]
        })
        .collect()
}
