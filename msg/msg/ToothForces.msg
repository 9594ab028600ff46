# Tooth forces of every mesh, one entry per planet (index j = planet j+1).
# Forces along the lines of action, newtons, >= 0.
std_msgs/Header header
float64[] sun_drive_force_n
float64[] sun_back_force_n
float64[] ring_drive_force_n
float64[] ring_back_force_n
