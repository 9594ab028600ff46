# The aerodynamic carrier loads (aero: section of the configuration) on, then off.
description: aero loads on at 1 s, off at 3 s
seed: 1
duration_s: 4.0
timeline:
  - aero: { at_s: 1.0, enabled: true }
  - aero: { at_s: 3.0, enabled: false }
