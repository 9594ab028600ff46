# Contact state of every mesh, one entry per planet.
uint8 SEPARATED=0
uint8 DRIVE=1
uint8 BACK=2
uint8 WEDGED=3
std_msgs/Header header
uint8[] sun_state
uint8[] ring_state
# Radial gap closed (the wedging rule's switch, dR > Delta).
bool[] sun_radial_gap_closed
bool[] ring_radial_gap_closed
# Radial approach dR of planet and gear, and the tooth radial gap it is compared with (m).
float64[] sun_radial_closure_m
float64[] ring_radial_closure_m
float64 sun_radial_gap_m
float64 ring_radial_gap_m
# N times each planet's share of the net sun-mesh force (1 = equal sharing).
float64[] load_sharing
