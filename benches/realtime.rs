//! Real-time behaviour of `gearbox-sim run`, measured from outside:
//!
//!     cargo bench --bench realtime [-- --duration SECS]     (root: runs in a private network namespace)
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
    let duration: f64 = args
        .iter()
        .position(|a| a == "--duration")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(60.0);
    if std::env::var_os("GEARBOX_IN_NETNS").is_none() {
        let status = Command::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/netns-run"))
            .arg(std::env::current_exe().unwrap())
            .args(["--duration", &duration.to_string()])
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
        .spawn()
        .expect("build first: cargo build --release");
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
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).expect("run report")).unwrap();
    latencies_us.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        latencies_us
            .get(((q * latencies_us.len() as f64) as usize).min(latencies_us.len().saturating_sub(1)))
            .copied()
            .unwrap_or(f64::NAN)
    };
    println!(
        "gearbox-sim run, {duration} s at 1 kHz, real-time factor 1 ({} ticks)",
        r["ticks"]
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
    println!("publish-to-receive latency over {} samples ({} received): p50 {:.0} us, p99 {:.0} us, max {:.0} us (target p99 < 2000 us)", latencies_us.len(), received, pct(0.5), pct(0.99), latencies_us.last().copied().unwrap_or(f64::NAN));
    let _ = std::fs::remove_file(report);
}
