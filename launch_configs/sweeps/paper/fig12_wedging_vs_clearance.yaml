# The paper's Figure 12: share of a carrier cycle with tooth wedging (all
# meshes) against the carrier-ring bearing clearance, for tooth radial gaps
# 0.05, 0.50 and 0.75 mm at both meshes; 34 Hz mesh frequency, gravity, the
# example's other data (docs/PAPER_STUDIES.md).
#   gearbox-sim sweep launch_configs/sweeps/paper/fig12_wedging_vs_clearance.yaml --output sweeps/paper/fig12
# 16 clearances x 6 gap settings = 96 cases of 4 s (a settling carrier cycle,
# then the one analysed), each about 0.1-0.5 s of one core.
base_config: ../../paper_example.yaml
duration_s: 2.0                      # settle: one carrier cycle at 34 Hz (68 / 34 Hz)
duration_carrier_cycles: 1.0         # then the analysed cycle
seed: 12
set:
  gravity_enabled: true
  simulation.vibration_sample_rate_hz: 1000.0   # not analysed: keeps the bags small
  operating.mesh_frequency_hz: 34.0
grid:
  carrier_ring_bearing.clearance_mm: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2, 1.5, 2.0, 3.0, 5.0]
  # The radial gap and the backlash are separate parameters of the model.
  # The paper ties them, Delta = b / (2 tan a), so b = 2 Delta tan a
  # (a_s = 28 deg, a_r = 24.6 deg): the "tied" entries. The "fixed" entries
  # keep Table 1's backlash, 0.482 mm, and vary the gap alone.
  gap:
    - {sun_mesh.radial_gap_mm: 0.05, ring_mesh.radial_gap_mm: 0.05, sun_mesh.backlash_mm: 0.0532, ring_mesh.backlash_mm: 0.0458}
    - {sun_mesh.radial_gap_mm: 0.50, ring_mesh.radial_gap_mm: 0.50, sun_mesh.backlash_mm: 0.5317, ring_mesh.backlash_mm: 0.4578}
    - {sun_mesh.radial_gap_mm: 0.75, ring_mesh.radial_gap_mm: 0.75, sun_mesh.backlash_mm: 0.7976, ring_mesh.backlash_mm: 0.6868}
    - {sun_mesh.radial_gap_mm: 0.05, ring_mesh.radial_gap_mm: 0.05, sun_mesh.backlash_mm: 0.482, ring_mesh.backlash_mm: 0.482}
    - {sun_mesh.radial_gap_mm: 0.50, ring_mesh.radial_gap_mm: 0.50, sun_mesh.backlash_mm: 0.482, ring_mesh.backlash_mm: 0.482}
    - {sun_mesh.radial_gap_mm: 0.75, ring_mesh.radial_gap_mm: 0.75, sun_mesh.backlash_mm: 0.482, ring_mesh.backlash_mm: 0.482}
