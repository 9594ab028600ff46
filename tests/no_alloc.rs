//! Issue 2: the right-hand side, the steppers and the tick loop allocate
//! nothing once built (counted by a global allocator).

mod common;
use gearbox_sim::integrate::OdeSystem;
use gearbox_sim::sensors::Sensors;
use gearbox_sim::sim::summary::SummaryAccumulator;
use gearbox_sim::sim::Simulation;
use gearbox_sim::telemetry::Sample;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ticks_allocate_nothing() {
    for method in ["exact", "dopri5", "rk4"] {
        let cfg = common::config_with(&[
            &format!("integrator.method:={method}"),
            "simulation.vibration_sample_rate_hz:=51200.0",
            "sensors.accelerometers.top.angle_deg:=90.0",
            "sensors.tacho.enabled:=true",
        ]);
        let mut sim = Simulation::new(&cfg).unwrap();
        let acc0 = SummaryAccumulator::new(sim.model());
        // With the housing accelerometer at 51.2 kHz: samples inside steps
        // go to preallocated buffers too.
        let vib0 = Sensors::new(&cfg.sensors, sim.model(), Sensors::batch_secs_for(1e-3, 1));
        let (mut a, mut v) = (acc0, vib0);
        let mut sample = Sample::for_model(sim.model());
        let y = sim.state().to_vec();
        let mut dy = vec![0.0; y.len()];
        // The exact stepper builds each regime's propagators once, when it
        // first meets it; over one carrier cycle it meets them all.
        let warm_up = if method == "exact" { 2100 } else { 1 };
        for _ in 0..warm_up {
            sim.advance_tick(&mut (&mut a, &mut v)).unwrap();
            v.clear();
        }
        let before = ALLOCS.load(Ordering::Relaxed);
        for _ in 0..300 {
            sim.advance_tick(&mut (&mut a, &mut v)).unwrap();
            v.clear();
            sim.fill_sample(&mut sample);
            sim.model().rhs(0.1, &y, &mut dy);
        }
        let after = ALLOCS.load(Ordering::Relaxed);
        assert_eq!(
            after - before,
            0,
            "{method}: {} allocations in 300 ticks",
            after - before
        );
    }
}
