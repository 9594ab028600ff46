//! Replay speed: a bag of every telemetry topic at 1 kHz, vibration at
//! 10 kHz in batches (as `simulate --output` writes it), converted to an .rrd file, as a multiple of real
//! time and in messages per second, extrapolated to one hour of telemetry.
//! The bag is generated first (not timed).
//!
//!     cargo bench --bench replay            (GEARBOX_BENCH_SECS=S to change the 60 s simulated)

use gearbox_sim::record::{self, RecordOptions, RunInfo, SensorTopics, SinkOptions, TelemetryRecorder};
use gearbox_sim::ros::wire::SensorMessages;
use gearbox_sim::sensors::Sensors;
use gearbox_sim::sim::Simulation;
use gearbox_sim::telemetry::Sample;
use gearbox_sim::viz::{self, LoggerOptions, Sink};
use std::time::Instant;

fn main() {
    let sim_secs: f64 = std::env::var("GEARBOX_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let cfg = gearbox_sim::config::ConfigSource::default().load().expect("config");
    let base = std::env::temp_dir().join(format!("gearbox-bench-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    let bag = base.join("bench");

    let start = Instant::now();
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut s = Sample::for_model(sim.model());
    let mut rec = TelemetryRecorder::create(
        &bag,
        record::dof_names(sim.model()),
        RunInfo::for_config(&cfg, 0),
        SinkOptions::default(),
        RecordOptions {
            sync_on_flush: false,
            ..Default::default()
        },
    )
    .unwrap();
    let ticks = (sim_secs * cfg.simulation.tick_rate_hz).round() as u64;
    // The housing accelerometer too (10 kHz, a batch per tick), as `simulate --output` and `run` record it.
    let mut vib = Sensors::new(&cfg.sensors, sim.model(), sim.tick_secs());
    let mut msgs = SensorMessages::new(&cfg.sensors, cfg.model.carrier_speed_rad_per_s());
    let topics = SensorTopics::add(&mut rec, &msgs).unwrap();
    for _ in 0..ticks {
        sim.advance_tick(&mut vib).unwrap();
        sim.fill_sample(&mut s);
        rec.record(&s).unwrap();
        topics
            .write(&mut rec, &mut msgs, s.t_secs, s.carrier_angle_rad, vib.batch())
            .unwrap();
        vib.clear();
    }
    let summary = rec.finish().unwrap();
    let bag_bytes: u64 = record::bag_files(&bag)
        .unwrap()
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().len())
        .sum();
    eprintln!(
        "generated {sim_secs} s bag: {} messages, {:.1} MiB, in {:.1} s",
        summary.message_count,
        bag_bytes as f64 / 1048576.0,
        start.elapsed().as_secs_f64()
    );

    for (label, opts) in [
        ("schematic at 200 Hz (default)", LoggerOptions::default()),
        (
            "schematic every tick",
            LoggerOptions {
                schematic_rate_hz: 0.0,
                ..Default::default()
            },
        ),
    ] {
        let out = base.join("out.rrd");
        let t0 = Instant::now();
        let stream = viz::open_stream(&Sink::Save(out.clone()), "bench").unwrap();
        let report = viz::replay(&bag, stream, &opts).unwrap();
        let wall = t0.elapsed().as_secs_f64();
        let rrd = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
        let rtf = sim_secs / wall;
        println!(
            "replay, {label}: {sim_secs} s of 1 kHz telemetry ({} messages, {} ticks) in {wall:.2} s wall = {rtf:.0}x real time, {:.0} messages/s; \
             one hour ({} messages) would take {:.0} s; rrd {:.1} MiB ({:.2} GiB per hour)",
            report.messages,
            report.counts.ticks,
            report.messages as f64 / wall,
            report.messages as f64 * 3600.0 / sim_secs,
            3600.0 / rtf,
            rrd as f64 / 1048576.0,
            rrd as f64 * 3600.0 / sim_secs / (1u64 << 30) as f64,
        );
        let _ = std::fs::remove_file(&out);
    }
    let _ = std::fs::remove_dir_all(&base);
}
