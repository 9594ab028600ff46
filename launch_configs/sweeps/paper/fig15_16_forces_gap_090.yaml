# The paper's Figures 15 and 16: planet-bearing forces and tooth forces over
# a carrier cycle at a radial gap of 0.90 mm, with and without tooth
# wedging; 34 Hz, gravity, constant mesh stiffness (the paper removes the
# stiffness variation for these figures), carrier-ring clearance 1 mm.
# "Without wedging": the same backlash, the radial gap out of reach.
#   gearbox-sim sweep launch_configs/sweeps/paper/fig15_16_forces_gap_090.yaml --output sweeps/paper/fig15_16
# 4 cases of 4 s (a settling carrier cycle, then the one plotted).
base_config: ../../paper_example.yaml
duration_s: 2.0
duration_carrier_cycles: 1.0
seed: 15
set:
  gravity_enabled: true
  simulation.vibration_sample_rate_hz: 1000.0   # not analysed: keeps the bags small
  operating.mesh_frequency_hz: 34.0
  mesh_stiffness.variation: constant
grid:
  case:
    # backlash tied to the gap (b = 2 Delta tan a): with, then without wedging
    - {sun_mesh.radial_gap_mm: 0.90, ring_mesh.radial_gap_mm: 0.90, sun_mesh.backlash_mm: 0.9571, ring_mesh.backlash_mm: 0.8241}
    - {sun_mesh.radial_gap_mm: 1000.0, ring_mesh.radial_gap_mm: 1000.0, sun_mesh.backlash_mm: 0.9571, ring_mesh.backlash_mm: 0.8241}
    # Table 1's backlash: with, then without the radial-gap rule
    - {sun_mesh.radial_gap_mm: 0.90, ring_mesh.radial_gap_mm: 0.90, sun_mesh.backlash_mm: 0.482, ring_mesh.backlash_mm: 0.482}
    - {sun_mesh.radial_gap_mm: 1000.0, ring_mesh.radial_gap_mm: 1000.0, sun_mesh.backlash_mm: 0.482, ring_mesh.backlash_mm: 0.482}
