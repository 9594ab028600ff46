# Torque step and ramp on the paper example (180 kN m configured):
#   gearbox-sim simulate --scenario launch_configs/scenarios/torque_step_ramp.yaml --csv out.csv
description: 20% load step at 1 s, ramp down to half load over 2 s from 2 s
seed: 1
duration_s: 5.0
timeline:
  - torque_step: { at_s: 1.0, torque_n_m: 216000.0 }
  - torque_ramp: { at_s: 2.0, duration_s: 2.0, to_n_m: 90000.0 }
