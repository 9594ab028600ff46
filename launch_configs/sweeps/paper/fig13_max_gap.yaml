# The paper's Figure 13: the largest tooth radial gap that still wedges, at
# the sun-planet and ring-planet meshes, against mesh frequency 10-2000 Hz
# (21 frequencies, denser near 2 kHz). Each case runs with the radial gap out of reach
# (1000 mm): a run with a gap above the largest radial approach it reaches
# never closes that gap, so it is this very run, and the largest gap that
# closes is that largest approach (docs/PAPER_STUDIES.md; fig13_gap_grid.yaml
# checks it by direct runs).
#   gearbox-sim sweep launch_configs/sweeps/paper/fig13_max_gap.yaml --output sweeps/paper/fig13
# 21 frequencies x 2 backlash readings = 42 cases of 1 s settling plus one
# carrier cycle (7.8 s at 10 Hz, 1.03 s at 2000 Hz).
base_config: ../../paper_example.yaml
duration_s: 1.0                      # settle: five time constants of the 42 Hz mode at 2% damping
duration_carrier_cycles: 1.0
seed: 13
set:
  gravity_enabled: true
  simulation.vibration_sample_rate_hz: 1000.0   # not analysed: keeps the bags small
grid:
  operating.mesh_frequency_hz: [10.0, 20.0, 34.0, 50.0, 75.0, 100.0, 150.0, 200.0, 300.0, 400.0, 500.0, 700.0, 1000.0, 1250.0, 1500.0, 1750.0, 1800.0, 1850.0, 1900.0, 1950.0, 2000.0]
  backlash:
    # tied (b = 2 Delta tan a > 2 Delta sin a): no back contact before the gap closes
    - {sun_mesh.radial_gap_mm: 1000.0, ring_mesh.radial_gap_mm: 1000.0, sun_mesh.backlash_mm: 1000.0, ring_mesh.backlash_mm: 1000.0}
    # fixed: Table 1's backlash, back contact through it whatever the gap
    - {sun_mesh.radial_gap_mm: 1000.0, ring_mesh.radial_gap_mm: 1000.0, sun_mesh.backlash_mm: 0.482, ring_mesh.backlash_mm: 0.482}
