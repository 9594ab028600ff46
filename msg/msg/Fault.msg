# One fault of the simulated gearbox: its kind, location, severity, onset
# and size. Ground truth on the faults topic (FaultState), and what
# inject_fault is asked to add (InjectFault). Indices are 0-based; lengths
# in metres; times in seconds of simulation time.
# Unique among the faults of the model: the entry name of the `faults:`
# configuration section, or given (or, if empty, assigned) by inject_fault.
string name
# crack, spall, planet_bearing_wear, carrier_ring_clearance, pin_error or
# radial_gap.
string kind
# crack, spall: the gear with the damaged tooth: sun, planet or ring.
# radial_gap: the mesh: sun (the sun-planet mesh of `planet`) or ring (its
# ring-planet mesh). Empty for the other kinds.
string gear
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
# tooth's contact path, in (0, 1].
float64 spall_depth_m
float64 spall_length_fraction
# planet_bearing_wear, carrier_ring_clearance: the bearing clearance with
# the fault (m, >= 0).
float64 clearance_m
# pin_error: the planet pin's position error, tangential and radial (m).
float64 pin_tangential_m
float64 pin_radial_m
# radial_gap: the tooth radial gap of the mesh with the fault (m, >= 0).
float64 gap_m
