# gearbox-sim sweep: 32 cases drawn at random (seeded: the same cases on every
# machine), 10 s each (docs/DATASETS.md).
#   gearbox-sim sweep launch_configs/sweeps/random_stiffness.yaml --output sweeps/random_stiffness
duration_s: 10.0
seed: 42
record_rate_hz: 1000.0               # optional; default every tick
random:
  cases: 32
  parameters:
    operating.carrier_torque_n_m: {uniform: [9.0e4, 1.8e5]}
    sun_mesh.mean_stiffness_n_per_m: {log_uniform: [2.0e9, 6.0e9]}
    carrier_ring_bearing.clearance_mm: {log_uniform: [0.1, 2.0]}
    mesh_stiffness.variation: {choice: [rectangular, constant]}
