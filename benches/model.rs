//! Criterion micro-benchmarks of the model core:
//!
//!     cargo bench --bench model
//!
//! right-hand side (the inner loop of every integrator), one simulated tick,
//! the static Newton solve and the modal analysis.

use criterion::{criterion_group, criterion_main, Criterion};
use gearbox_sim::config::ConfigSource;
use gearbox_sim::integrate::OdeSystem;
use gearbox_sim::model::statics::{solve, StaticOptions};
use gearbox_sim::model::GearboxModel;
use gearbox_sim::sim::{NoHandler, Simulation};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let cfg = ConfigSource::default().load().unwrap();
    let mut sim = Simulation::new(&cfg).unwrap();
    // A state in motion (wedging under way after half a cycle).
    for _ in 0..1000 {
        sim.advance_tick(&mut NoHandler).unwrap();
    }
    let model = sim.model().clone();
    let y = sim.state().to_vec();
    let mut dy = vec![0.0; y.len()];
    c.bench_function("rhs_paper_example", |b| {
        b.iter(|| model.rhs(black_box(1.0), black_box(&y), &mut dy))
    });
    c.bench_function("tick_1ms_default_integrator", |b| {
        b.iter(|| sim.advance_tick(&mut NoHandler).unwrap())
    });
    let m = GearboxModel::new(cfg.model.clone());
    c.bench_function("static_solve_gravity", |b| {
        b.iter(|| solve(black_box(&m), 0.0, &StaticOptions::default(), None).unwrap())
    });
    c.bench_function("model_build_with_modal_analysis", |b| {
        b.iter(|| GearboxModel::new(black_box(cfg.model.clone())))
    });
}

criterion_group! {
    name = model;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(model);
