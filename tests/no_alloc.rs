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
    ticks_allocate_nothing_with(&[], false);
    // Issue 12 (in the same test: the counter is global to the process):
    // crack and spall switch the drive law from the model's preallocated
    // tables; a pin error adds a constant bearing force. Faults make the
    // exact stepper meet new regimes for many carrier cycles (each built
    // once, allocating), so its warm-up runs the measured span itself
    // (`prewarm`) and the measured run meets only regimes it knows.
    ticks_allocate_nothing_with(
        &[
            "faults.c.kind:=crack",
            "faults.c.gear:=sun",
            "faults.c.tooth:=2",
            "faults.c.severity:=0.3",
            "faults.s.kind:=spall",
            "faults.s.gear:=planet",
            "faults.s.planet:=1",
            "faults.s.tooth:=4",
            "faults.s.depth_mm:=0.01",
            "faults.s.length_fraction:=0.5",
            "faults.s.severity:=0.2",
            "faults.p.kind:=pin_error",
            "faults.p.planet:=0",
            "faults.p.tangential_mm:=0.01",
            "faults.p.radial_mm:=0.0",
            "faults.p.severity:=0.1",
        ],
        true,
    );
    // The anti-alias filter: 4 exact samples per output, the FIR's history
    // preallocated.
    ticks_allocate_nothing_with(&["sensors.anti_alias_oversampling:=4"], false);
}

fn ticks_allocate_nothing_with(extra: &[&str], prewarm: bool) {
    for method in ["exact", "dopri5", "rk4"] {
        let mut overrides = vec![
            format!("integrator.method:={method}"),
            "simulation.vibration_sample_rate_hz:=51200.0".to_string(),
            "sensors.accelerometers.top.angle_deg:=90.0".to_string(),
            "sensors.tacho.enabled:=true".to_string(),
        ];
        overrides.extend(extra.iter().map(|s| s.to_string()));
        let overrides: Vec<&str> = overrides.iter().map(String::as_str).collect();
        let cfg = common::config_with(&overrides);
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
        if prewarm {
            sim.prewarm(0.35, Some(1.0 / 51_200.0)).unwrap();
            sim.advance_tick(&mut (&mut a, &mut v)).unwrap();
            v.clear();
        } else {
            let warm_up = if method == "exact" { 2100 } else { 1 };
            for _ in 0..warm_up {
                sim.advance_tick(&mut (&mut a, &mut v)).unwrap();
                v.clear();
            }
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
