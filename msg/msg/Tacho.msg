# Tachometer (docs/MODEL.md, Sensors), one message per published tick:
# the pulses since the previous message, at their exact times, and the
# true carrier angle at header.stamp (the tick's time).
std_msgs/Header header
# The carrier's angle (as GearboxState.carrier_angle_rad, the model's
# carrier angle law) wrapped to [0, 2 pi) (rad), and its speed (rad/s).
float64 carrier_angle_rad
float64 carrier_speed_rad_per_s
# Carrier pulses since the start of the run, up to header.stamp.
uint64 carrier_revolutions
# Simulation time of each pulse (s, the clock of header.stamp): once per
# carrier revolution, when the carrier angle passes the configured mark
# (sensors.tacho.carrier_mark_deg); once per sun
# revolution if configured (nominal kinematics, fixed ring).
float64[] carrier_pulse_times_s
float64[] sun_pulse_times_s
