//! Issue 3 groundwork: the per-tick wire messages carry the sample's values.

mod common;
use gearbox_sim::ros::wire::{to_cdr, TickMessages};
use gearbox_sim::sim::{NoHandler, Simulation};
use gearbox_sim::telemetry::Sample;

#[test]
fn tick_messages_carry_the_sample() {
    let cfg = common::config_with(&[]);
    let mut sim = Simulation::new(&cfg).unwrap();
    let names = (0..sim.model().dofs())
        .map(|i| sim.model().layout().dof_name(i))
        .collect();
    let mut msgs = TickMessages::new(names);
    let mut s = Sample::for_model(sim.model());
    for _ in 0..7 {
        sim.advance_tick(&mut NoHandler).unwrap();
    }
    sim.fill_sample(&mut s);
    msgs.fill(&s, "gearbox/carrier");
    let t = &msgs.tooth_forces;
    assert_eq!(t.header.stamp.as_nanos(), 7_000_000);
    assert_eq!(t.header.frame_id, "gearbox/carrier");
    for j in 0..3 {
        assert_eq!(t.sun_drive_force_n[j], s.meshes[2 * j].drive_n);
        assert_eq!(t.ring_back_force_n[j], s.meshes[2 * j + 1].back_n);
        assert_eq!(msgs.mesh_states.sun_state[j], s.meshes[2 * j].state as u8);
        assert_eq!(msgs.bearing_loads.planet_tangential_n[j], s.bearings[j].second_n);
    }
    assert_eq!(msgs.state.names.len(), 18);
    assert_eq!(msgs.state.names[9], "planet_1.zeta");
    assert_eq!(msgs.state.position_m, s.x_m);
    // Serialises (CDR with the encapsulation header).
    let bytes = to_cdr(&msgs.tooth_forces).unwrap();
    assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
    assert!(bytes.len() > 4 * 3 * 8);
}
