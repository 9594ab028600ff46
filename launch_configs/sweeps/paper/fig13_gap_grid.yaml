# Check of fig13_max_gap.yaml by direct runs: at 34, 500 and 1500 Hz, radial
# gaps 0.90-1.30 mm in steps of 0.10 mm with the backlash tied to the gap
# (b = 2 Delta tan a). A gap closes in a direct run exactly when it is below
# the largest radial approach of the one run with the gap out of reach
# (docs/PAPER_STUDIES.md).
#   gearbox-sim sweep launch_configs/sweeps/paper/fig13_gap_grid.yaml --output sweeps/paper/fig13_grid
# 3 frequencies x 5 gaps = 15 cases.
base_config: ../../paper_example.yaml
duration_s: 1.0
duration_carrier_cycles: 1.0
seed: 14
set:
  gravity_enabled: true
  simulation.vibration_sample_rate_hz: 1000.0   # not analysed: keeps the bags small
grid:
  operating.mesh_frequency_hz: [34.0, 500.0, 1500.0]
  gap:
    - {sun_mesh.radial_gap_mm: 0.90, ring_mesh.radial_gap_mm: 0.90, sun_mesh.backlash_mm: 0.9571, ring_mesh.backlash_mm: 0.8241}
    - {sun_mesh.radial_gap_mm: 1.00, ring_mesh.radial_gap_mm: 1.00, sun_mesh.backlash_mm: 1.0634, ring_mesh.backlash_mm: 0.9157}
    - {sun_mesh.radial_gap_mm: 1.10, ring_mesh.radial_gap_mm: 1.10, sun_mesh.backlash_mm: 1.1698, ring_mesh.backlash_mm: 1.0072}
    - {sun_mesh.radial_gap_mm: 1.20, ring_mesh.radial_gap_mm: 1.20, sun_mesh.backlash_mm: 1.2761, ring_mesh.backlash_mm: 1.0988}
    - {sun_mesh.radial_gap_mm: 1.30, ring_mesh.radial_gap_mm: 1.30, sun_mesh.backlash_mm: 1.3824, ring_mesh.backlash_mm: 1.1904}
