# The paper's Figure 10: the carrier-ring bearing force with a 0.7 mm
# clearance, gravity and Table 1-2 data: over a carrier cycle at 34 Hz (the
# paper's figure) and its amplitude against mesh frequency 10-2000 Hz (the
# issue's reading), 17 frequencies (docs/PAPER_STUDIES.md).
#   gearbox-sim sweep launch_configs/sweeps/paper/fig10_carrier_ring_force.yaml --output sweeps/paper/fig10
# 17 cases of 1 s settling plus one carrier cycle.
base_config: ../../paper_example.yaml
duration_s: 1.0
duration_carrier_cycles: 1.0
seed: 10
set:
  gravity_enabled: true
  simulation.vibration_sample_rate_hz: 1000.0   # not analysed: keeps the bags small
  carrier_ring_bearing.clearance_mm: 0.7
grid:
  operating.mesh_frequency_hz: [10.0, 20.0, 34.0, 50.0, 75.0, 100.0, 150.0, 200.0, 300.0, 400.0, 500.0, 700.0, 1000.0, 1250.0, 1500.0, 1750.0, 2000.0]
