# Housing accelerometer: ring acceleration in the fixed frame, sampled
# faster than the tick and published in batches. header.stamp is the time
# of the first sample; sample k is at stamp + k / sample_rate_hz.
# header.frame_id is gearbox_housing (fixed), not the rotating carrier frame.
std_msgs/Header header
float64 sample_rate_hz
float64[] accel_x_m_per_s2
float64[] accel_y_m_per_s2
