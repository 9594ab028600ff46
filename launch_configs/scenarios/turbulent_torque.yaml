# Turbulent rotor torque: 10% turbulence intensity, 0.5 s correlation time,
# on the configured 180 kN m; the same seed gives the same run.
description: turbulent torque, intensity 0.1, time scale 0.5 s
seed: 42
duration_s: 10.0
timeline:
  - turbulence: { at_s: 0.0, intensity: 0.1, time_scale_s: 0.5 }
