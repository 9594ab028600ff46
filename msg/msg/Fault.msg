# One fault of the simulated gearbox: its kind, location, severity, onset
# and size. Ground truth on the faults topic (FaultState), and what
# inject_fault is asked to add (InjectFault). The fields are those of a
# `faults:` configuration entry, but SI: indices 0-based, lengths in metres
# (the configuration's *_mm in m), times in seconds of simulation time.
# A field the kind does not use is 0 (or empty).
# Unique among the faults of the model: the entry name of the `faults:`
# configuration section, or given (or, if empty, assigned) by inject_fault.
string name
# crack, spall, planet_bearing_wear, carrier_ring_clearance, pin_error or
# radial_gap.
string kind
# crack, spall: the gear with the damaged tooth: sun, planet or ring; empty
# for the other kinds.
string gear
# radial_gap: the mesh, sun (the sun-planet mesh of `planet`) or ring (its
# ring-planet mesh); empty for the other kinds.
string mesh
# The planet: of the damaged tooth (gear planet), of the mesh (radial_gap),
# of the bearing (planet_bearing_wear) or of the pin (pin_error); 0 otherwise.
uint32 planet
# crack, spall: the damaged tooth of `gear`; 0 otherwise.
uint32 tooth
# In [0, 1). crack, spall: the fractional loss of mesh stiffness of the
# tooth pair while the damaged tooth is in contact. Other kinds: the label a
# detector is scored against; their physical size is in the fields below.
float64 severity
# The fault is active from this simulation time on (pending before it).
# inject_fault: a time at or before the current one (0, say) means at the
# next tick; the reply and the faults topic carry the time it then started.
float64 onset_s
# spall: depth of the lost profile (m) and its length as a fraction of the
# tooth's contact interval, in (0, 1].
float64 depth_m
float64 length_fraction
# planet_bearing_wear, carrier_ring_clearance: the bearing clearance with
# the fault (m, >= 0).
float64 clearance_m
# pin_error: the planet pin's position error, tangential and radial (m).
float64 tangential_m
float64 radial_m
# radial_gap: the tooth radial gap of the mesh with the fault (m, >= 0).
float64 gap_m
