# Every degree of freedom, carrier frame: translations in m, rotations as
# u = r * theta in m (r the base radius; carrier: planet-centre radius).
std_msgs/Header header
string[] names
float64[] position_m
float64[] velocity_m_per_s
float64 carrier_angle_rad
