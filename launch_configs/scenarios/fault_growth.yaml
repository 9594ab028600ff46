# A root crack on sun tooth 3 appears at 1 s (10% stiffness loss) and grows
# to 50% between 2 s and 8 s; the carrier-ring bearing wears from its
# configured 1.0 mm to 1.3 mm clearance over the same time.
description: growing sun-tooth crack and carrier-ring bearing wear
seed: 7
duration_s: 10.0
growth_update_s: 0.1
timeline:
  - fault: { at_s: 1.0, name: sun_crack, kind: crack, gear: sun, tooth: 3, severity: 0.1 }
  - fault_growth: { at_s: 2.0, fault: sun_crack, duration_s: 6.0, to_severity: 0.5 }
  - clearance: { at_s: 2.0, bearing: carrier_ring, clearance_mm: 1.3, duration_s: 6.0, severity: 0.3 }
