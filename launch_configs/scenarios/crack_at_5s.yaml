# A sun-tooth crack (severity 0.3) that appears 5 s into the run: `run`
# builds the regimes it brings before its onset, in the start-up prewarm and
# on its warmer thread (README, real time), not between ticks
# (cargo bench --bench realtime -- --scenario launch_configs/scenarios/crack_at_5s.yaml).
seed: 1
timeline:
  - fault: { at_s: 5.0, name: c, kind: crack, gear: sun, tooth: 0, severity: 0.3 }
