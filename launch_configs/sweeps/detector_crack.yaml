# gearbox-sim sweep: a labelled data set for a sun-tooth crack detector
# (examples/detector_crack.py, README "Worked example: a crack detector").
# 5 crack severities (0 = healthy) x 2 torques x 2 noise seeds = 20 cases of
# 9 s: 1 s to settle, then 8 s = 4 whole carrier turns (f_c = 0.5 Hz) for the
# spectrum. One radial accelerometer on top of the housing at a CM rate,
# with sensor noise, and the tacho.
#   gearbox-sim sweep launch_configs/sweeps/detector_crack.yaml --output sweeps/detector_crack
duration_s: 9.0
seed: 2026
record_rate_hz: 100.0                  # ticks, tacho and accelerometer batches every 10 ms
set:
  # Above twice the top natural frequency (3.9 kHz): no resonance folds into
  # the band without the anti-alias filter, which is off by default
  # (sensors.anti_alias_oversampling; docs/MODEL.md "Sensors").
  simulation.vibration_sample_rate_hz: 16384.0
  sensors.accelerometers.top.angle_deg: 90.0
  sensors.accelerometers.top.noise_rms_m_per_s2: 0.05
  sensors.tacho.enabled: true
  faults.sun_crack.kind: crack
  faults.sun_crack.gear: sun
  faults.sun_crack.tooth: 3
grid:
  faults.sun_crack.severity: [0.0, 0.1, 0.2, 0.3, 0.4]
  operating.carrier_torque_n_m: [1.35e5, 1.8e5]
  sensors.noise_seed: [1, 2]
