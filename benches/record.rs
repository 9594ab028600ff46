//! Recorder cost, side by side in one run:
//! 1. raw writer throughput (pre-encoded payloads of the five telemetry
//!    topics, round robin) in messages per second;
//! 2. recording everything at 1 kHz: time spent in the sink (CDR encoding,
//!    chunking, zstd, writes, fsync) per simulated second, i.e. the fraction
//!    of one core that recording costs a real-time run, next to the
//!    simulation's own cost.
//!
//!     cargo bench --bench record            (GEARBOX_BENCH_SECS=S to change the 20 s simulated)

use gearbox_sim::record::{self, BagWriter, Qos, RecordOptions, RunInfo, SinkOptions, TelemetryRecorder};
use gearbox_sim::ros::wire::{Message, TickMessages};
use gearbox_sim::sim::{NoHandler, Simulation};
use gearbox_sim::telemetry::Sample;
use std::time::Instant;

fn main() {
    let sim_secs: f64 = std::env::var("GEARBOX_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0);
    let cfg = gearbox_sim::config::ConfigSource::default().load().expect("config");
    let base = std::env::temp_dir().join(format!("gearbox-bench-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let run = RunInfo::for_config(&cfg, 0);

    // Payloads of one real tick.
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut s = Sample::for_model(sim.model());
    for _ in 0..100 {
        sim.advance_tick(&mut NoHandler).unwrap();
    }
    sim.fill_sample(&mut s);
    let mut m = TickMessages::new(record::dof_names(sim.model()));
    m.fill(&s, "carrier");
    let mut payloads = Vec::new();
    let mut b = Vec::new();
    record::encode_cdr(&m.tooth_forces, &mut b).unwrap();
    payloads.push((
        "/gearbox/tooth_forces",
        gearbox_sim::ros::wire::ToothForces::TYPE_NAME,
        b.clone(),
    ));
    record::encode_cdr(&m.bearing_loads, &mut b).unwrap();
    payloads.push((
        "/gearbox/bearing_loads",
        gearbox_sim::ros::wire::BearingLoads::TYPE_NAME,
        b.clone(),
    ));
    record::encode_cdr(&m.mesh_states, &mut b).unwrap();
    payloads.push((
        "/gearbox/mesh_states",
        gearbox_sim::ros::wire::MeshStates::TYPE_NAME,
        b.clone(),
    ));
    record::encode_cdr(&m.state, &mut b).unwrap();
    payloads.push((
        "/gearbox/state",
        gearbox_sim::ros::wire::GearboxState::TYPE_NAME,
        b.clone(),
    ));
    record::encode_cdr(&gearbox_sim::ros::wire::Clock::default(), &mut b).unwrap();
    payloads.push(("/clock", gearbox_sim::ros::wire::Clock::TYPE_NAME, b.clone()));
    let mean_bytes = payloads.iter().map(|p| p.2.len()).sum::<usize>() as f64 / payloads.len() as f64;

    // 1. Raw writer.
    let n: u64 = 500_000;
    let mut w = BagWriter::create(base.join("raw"), run.clone(), RecordOptions::default()).unwrap();
    let chans: Vec<_> = payloads
        .iter()
        .map(|(t, ty, _)| w.add_topic(t, ty, Qos::DEFAULT).unwrap())
        .collect();
    let t0 = Instant::now();
    for i in 0..n {
        let k = (i % 5) as usize;
        w.write(chans[k], 1_000_000 * (i / 5 + 1), &payloads[k].2).unwrap();
    }
    let summary = w.finish().unwrap();
    let raw_secs = t0.elapsed().as_secs_f64();
    let raw_size: u64 = summary.files.iter().map(|f| std::fs::metadata(f).unwrap().len()).sum();
    println!("raw writer: {n} messages ({mean_bytes:.0} B mean payload) in {raw_secs:.3} s = {:.0} messages/s, {:.1} MB/s in, {:.1} MB on disk", n as f64 / raw_secs, n as f64 * mean_bytes / raw_secs / 1e6, raw_size as f64 / 1e6);

    // 2. Everything at 1 kHz through the sink.
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut s = Sample::for_model(sim.model());
    let mut rec = TelemetryRecorder::create(
        base.join("sink"),
        record::dof_names(sim.model()),
        run,
        SinkOptions::default(),
        RecordOptions::default(),
    )
    .unwrap();
    let ticks = (sim_secs / sim.tick_secs()).round() as u64;
    let (mut sim_wall, mut sink_wall) = (0.0, 0.0);
    for _ in 0..ticks {
        let t = Instant::now();
        sim.advance_tick(&mut NoHandler).unwrap();
        sim.fill_sample(&mut s);
        let t1 = Instant::now();
        rec.record(&s).unwrap();
        let t2 = Instant::now();
        sim_wall += (t1 - t).as_secs_f64();
        sink_wall += (t2 - t1).as_secs_f64();
    }
    let t = Instant::now();
    let summary = rec.finish().unwrap();
    let finish_secs = t.elapsed().as_secs_f64();
    let size: u64 = summary.files.iter().map(|f| std::fs::metadata(f).unwrap().len()).sum();
    println!(
        "record everything at 1 kHz, {sim_secs} s simulated ({} messages, {:.1} MB): sink {:.2} ms per simulated second = {:.2}% of one core in real time (simulation itself {:.1}%), {:.1} us per tick, finish {:.1} ms",
        summary.message_count,
        size as f64 / 1e6,
        1e3 * sink_wall / sim_secs,
        100.0 * sink_wall / sim_secs,
        100.0 * sim_wall / sim_secs,
        1e6 * sink_wall / ticks as f64,
        1e3 * finish_secs
    );
    println!("(bags under {}, fsync after each chunk; removed)", base.display());
    let _ = std::fs::remove_dir_all(&base);
}
