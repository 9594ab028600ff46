# Bearing forces, newtons. Planet bearings in each planet's frame
# (radial e1, tangential e2); carrier-ring and sun-ring in the carrier frame.
std_msgs/Header header
float64[] planet_radial_n
float64[] planet_tangential_n
float64[] planet_magnitude_n
float64[] planet_contact_angle_rad
float64 carrier_ring_x_n
float64 carrier_ring_y_n
float64 carrier_ring_magnitude_n
float64 sun_ring_x_n
float64 sun_ring_y_n
float64 sun_ring_magnitude_n
