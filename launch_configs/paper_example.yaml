# gearbox-sim: the example planetary gear of Guo & Parker (tooth wedging
# paper), Tables 1-2 as decoded in docs/MODEL.md. A ROS 2 parameters file:
#   ros2 run ... --ros-args --params-file launch_configs/paper_example.yaml
# Units are in the names; the program converts everything to SI.
# Every key is required except planets.angles_deg; unknown keys are errors.
gearbox_sim:
  ros__parameters:
    planets:
      count: 3
      # angles_deg: [0.0, 120.0, 240.0]   # omit for equal spacing
    teeth:
      sun: 16
      planet: 26
      ring: 68
    geometry:
      module_mm: 14.0
      face_width_mm: 180.0
      centre_distance_mm: 294.0
      sun_pitch_diameter_mm: 224.0
      planet_pitch_diameter_mm: 364.0
      ring_pitch_diameter_mm: 952.0
    # equivalent_mass_kg is I / r^2 (r: base radius; carrier: planet-centre radius).
    carrier:
      mass_kg: 1330.0
      equivalent_mass_kg: 314.7
      support_stiffness_n_per_m: 3.95e9
      torsional_stiffness_n_per_m: 0.0
    ring:
      mass_kg: 28125.0          # includes the gearbox housing
      equivalent_mass_kg: 2484.0
      support_stiffness_n_per_m: 1.26e8
      torsional_stiffness_n_per_m: 5.21e8   # fitted to Table 3 (see docs/MODEL.md)
    sun:
      mass_kg: 51.0
      equivalent_mass_kg: 61.1
      support_stiffness_n_per_m: 0.0        # floating sun
      torsional_stiffness_n_per_m: 1.19e9   # fitted to Table 3
    planet:
      mass_kg: 114.0
      equivalent_mass_kg: 51.9
    sun_mesh:
      pressure_angle_deg: 28.0
      mean_stiffness_n_per_m: 3.55e9
      contact_ratio: 1.6
      two_pair_stiffness_ratio: 1.3
      backlash_mm: 0.482
      radial_gap_mm: 0.562
    ring_mesh:
      pressure_angle_deg: 24.6
      mean_stiffness_n_per_m: 4.56e9
      contact_ratio: 1.6
      two_pair_stiffness_ratio: 1.3
      backlash_mm: 0.482
      radial_gap_mm: 0.562
    mesh_stiffness:
      variation: rectangular    # rectangular | constant
      ring_sun_phase_offset_cycles: 0.0
    planet_bearing:
      stiffness_n_per_m: 5.29e9
      clearance_mm: 0.0
    carrier_ring_bearing:
      stiffness_n_per_m: 3.59e9
      clearance_mm: 1.0
    sun_ring_bearing:
      stiffness_n_per_m: 0.0    # none in the example
      clearance_mm: 0.0
    contact:
      law: exact                # exact (max) | smoothed (tanh)
      smoothing_sigma: 500.0    # the paper's value
      characteristic_length_m: 1.0e-6
    operating:
      mesh_frequency_hz: 34.0
      carrier_torque_n_m: 180000.0
      initial_carrier_angle_deg: 0.0
    gravity_enabled: true
    gravity_m_per_s2: 9.81
    aero:                       # c + d sin(3 W_c t), carrier frame (paper Fig. 11)
      enabled: false
      mean_force_x_n: 23859.0
      mean_force_y_n: 34000.0
      mean_torque_n_m: 0.0
      amplitude_force_x_n: 51244.0
      amplitude_force_y_n: 25488.0
      amplitude_torque_n_m: 23221.0
    damping:
      modal_damping_ratio: 0.02
    integrator:
      method: exact             # exact (piecewise-linear, exact between events) | dopri5 (adaptive) | rk4 (fixed step)
      # Defaults that hold 0.5% RMS of the nominal mesh load on the matrix of
      # `cargo bench --bench speed` (docs/MODEL.md, Integrators).
      exact_substep_s: 2.0e-4   # exact: longest step; guards watch every contact inside it
      rk4_step_s: 1.0e-5
      rel_tol: 1.0e-6           # dopri5, and exact where it falls back to dopri5
      abs_tol_m: 1.0e-12        # deflections are a few um: 1e-9 m was 3% off
      max_step_s: 1.0e-3
    simulation:
      tick_rate_hz: 1000.0
      real_time_factor: 1.0       # run: 1 = real time, 0 = as fast as possible (settable while running)
      publish_rate_hz: 1000.0     # run: telemetry rate, divides the tick rate (settable while running)
      vibration_sample_rate_hz: 10000.0   # housing accelerometer, published in batches
    markers:                      # run: RViz/Foxglove (settable while running)
      enabled: true               # the gear set as visualization_msgs/MarkerArray on <ns>/gear_markers
      rate_hz: 30.0               # markers and /tf per second of simulation time
