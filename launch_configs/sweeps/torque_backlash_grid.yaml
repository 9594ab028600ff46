# gearbox-sim sweep: carrier torque against sun-mesh backlash, 3 x 2 = 6 cases
# of 10 s each (docs/DATASETS.md).
#   gearbox-sim sweep launch_configs/sweeps/torque_backlash_grid.yaml --output sweeps/torque_backlash
# Case k is the k-th combination, the last parameter varying fastest:
# case 0 = (9e4, 0.3), case 1 = (9e4, 0.482), case 2 = (1.35e5, 0.3), ...
base_config: ../paper_example.yaml   # relative to this file; omit for the embedded paper example
duration_s: 10.0
seed: 1                              # each case's seed derives from it (recorded in its bag)
set:                                 # every case
  gravity_enabled: true
grid:                                # dotted ROS 2 parameter names, units in the names
  operating.carrier_torque_n_m: [9.0e4, 1.35e5, 1.8e5]
  sun_mesh.backlash_mm: [0.3, 0.482]
