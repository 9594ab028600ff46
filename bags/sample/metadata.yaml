rosbag2_bagfile_information:
  version: 8
  storage_identifier: mcap
  duration:
    nanoseconds: 2000000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 14001
  topics_with_message_count:
    - topic_metadata:
        name: /gearbox/tooth_forces
        type: gearbox_msgs/msg/ToothForces
        serialization_format: cdr
        offered_qos_profiles: "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: "RIHS01_a0577d2b693863efa7d05484ead189385f8c2e2146a0af8210b8b55fec7ba1dc"
      message_count: 2000
    - topic_metadata:
        name: /gearbox/bearing_loads
        type: gearbox_msgs/msg/BearingLoads
        serialization_format: cdr
        offered_qos_profiles: "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: "RIHS01_3ec470ac331d02454b2dac81e04c93995ba8238c8ed0258b06d3b4d1e9a38169"
      message_count: 2000
    - topic_metadata:
        name: /gearbox/mesh_states
        type: gearbox_msgs/msg/MeshStates
        serialization_format: cdr
        offered_qos_profiles: "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: "RIHS01_335dd920339724e251014944eb2853a37099305a2536f38155d8b491bd3cbef6"
      message_count: 2000
    - topic_metadata:
        name: /gearbox/state
        type: gearbox_msgs/msg/GearboxState
        serialization_format: cdr
        offered_qos_profiles: "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: "RIHS01_af57d106ae3c1c7a7bd24c059ce83cd2e66dc7af4cc5e4a2951352e7231674ca"
      message_count: 2000
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles: "- history: 1\n  depth: 1\n  reliability: 2\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"
      message_count: 2000
    - topic_metadata:
        name: /gearbox/tooth_contacts
        type: gearbox_msgs/msg/ToothContacts
        serialization_format: cdr
        offered_qos_profiles: "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: "RIHS01_d65aface5cd1c5c8a69f7bdff7ec09ddc391fbbcfd17a874e549015ad571a8f9"
      message_count: 2000
    - topic_metadata:
        name: /gearbox/vibration
        type: gearbox_msgs/msg/Vibration
        serialization_format: cdr
        offered_qos_profiles: "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: "RIHS01_a9280cfbbcd10c1b6e1cafe9a3cca3f2d818e6abb2c84d7616498b96b684d27c"
      message_count: 2000
    - topic_metadata:
        name: /gearbox/faults
        type: gearbox_msgs/msg/FaultState
        serialization_format: cdr
        offered_qos_profiles: "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: "RIHS01_436f4a91a128469eaba4603ea17e2a79d82b16281c44965effa3a7796c1f5274"
      message_count: 1
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - sample_0.mcap
  files:
    - path: sample_0.mcap
      starting_time:
        nanoseconds_since_epoch: 0
      duration:
        nanoseconds: 2000000000
      message_count: 14001
  custom_data:
    gearbox_sim.config_json: "{\"model\":{\"planet_angles_rad\":[0.0,2.0943951023931953,4.1887902047863905],\"geometry\":{\"sun_teeth\":16,\"planet_teeth\":26,\"ring_teeth\":68,\"module_m\":0.014,\"face_width_m\":0.18,\"centre_distance_m\":0.294,\"sun_pitch_diameter_m\":0.224,\"planet_pitch_diameter_m\":0.364,\"ring_pitch_diameter_m\":0.9520000000000001},\"carrier\":{\"mass_kg\":1330.0,\"equivalent_mass_kg\":314.7,\"support_stiffness_n_per_m\":3950000000.0,\"torsional_stiffness_n_per_m\":0.0},\"ring\":{\"mass_kg\":28125.0,\"equivalent_mass_kg\":2484.0,\"support_stiffness_n_per_m\":126000000.0,\"torsional_stiffness_n_per_m\":521000000.0},\"sun\":{\"mass_kg\":51.0,\"equivalent_mass_kg\":61.1,\"support_stiffness_n_per_m\":0.0,\"torsional_stiffness_n_per_m\":1190000000.0},\"planet\":{\"mass_kg\":114.0,\"equivalent_mass_kg\":51.9},\"sun_mesh\":{\"pressure_angle_rad\":0.4886921905584123,\"mean_stiffness_n_per_m\":3550000000.0,\"contact_ratio\":1.6,\"two_pair_stiffness_ratio\":1.3,\"backlash_m\":0.000482,\"radial_gap_m\":0.0005620000000000001},\"ring_mesh\":{\"pressure_angle_rad\":0.4293509959906051,\"mean_stiffness_n_per_m\":4560000000.0,\"contact_ratio\":1.6,\"two_pair_stiffness_ratio\":1.3,\"backlash_m\":0.000482,\"radial_gap_m\":0.0005620000000000001},\"stiffness_variation\":\"rectangular\",\"ring_sun_phase_offset_cycles\":0.0,\"planet_bearing\":{\"stiffness_n_per_m\":5290000000.0,\"clearance_m\":0.0},\"carrier_ring_bearing\":{\"stiffness_n_per_m\":3590000000.0,\"clearance_m\":0.001},\"sun_ring_bearing\":{\"stiffness_n_per_m\":0.0,\"clearance_m\":0.0},\"contact\":{\"kind\":\"exact\"},\"mesh_frequency_hz\":34.0,\"carrier_torque_n_m\":180000.0,\"gravity_enabled\":true,\"gravity_m_per_s2\":9.81,\"initial_carrier_angle_rad\":0.0,\"aero\":{\"enabled\":false,\"mean_force_x_n\":23859.0,\"mean_force_y_n\":34000.0,\"mean_torque_n_m\":0.0,\"amplitude_force_x_n\":51244.0,\"amplitude_force_y_n\":25488.0,\"amplitude_torque_n_m\":23221.0},\"modal_damping_ratio\":0.02},\"integrator\":{\"method\":\"exact\",\"substep_secs\":0.0002,\"rel_tol\":1e-6,\"abs_tol_m\":1e-12,\"max_step_secs\":0.001},\"simulation\":{\"tick_rate_hz\":1000.0,\"real_time_factor\":1.0,\"publish_rate_hz\":1000.0,\"vibration_sample_rate_hz\":10000.0},\"markers\":{\"enabled\":true,\"rate_hz\":30.0},\"sensors\":{\"sample_rate_hz\":10000.0,\"noise_seed\":0,\"accelerometers\":[],\"tacho\":null,\"anti_alias_oversampling\":1},\"faults\":[]}"
    gearbox_sim.lost_messages: "0"
    gearbox_sim.seed: "0"
    gearbox_sim.time_base: "simulation time (log_time = publish_time = header stamp, ns)"
    gearbox_sim.version: "gearbox-sim 0.1.0"
  ros_distro: jazzy
