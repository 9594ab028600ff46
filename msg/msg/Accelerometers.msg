# Housing accelerometers (docs/MODEL.md, Sensors): every channel sampled
# at sample_rate_hz, one batch per published tick. Sample k of the run is
# due at k / sample_rate_hz; this batch holds samples first_sample_index,
# first_sample_index + 1, ... (a gap in the indices is a dropped batch).
# header.stamp is the time of the first sample (rounded to the ns);
# header.frame_id is gearbox_housing (fixed: +y up, angles from +x
# counter-clockwise).
std_msgs/Header header
float64 sample_rate_hz
uint64 first_sample_index
# One per channel: the configured name with its unit, <name>_m_per_s2
# or <name>_v (after a sensitivity).
string[] channel_names
# Mount angle of each channel's sensor (rad) and its axis (radial or tangential).
float64[] channel_angles_rad
string[] channel_directions
# Samples x channels, row-major: channel c of sample k is
# data[k * len(channel_names) + c] (numpy: data.reshape(-1, channels)).
float64[] data
