# Regulation target of the tip feedback controller (thesis eq. 4.1, theta_des).
std_msgs/Header header
float64 hub_angle_rad    # theta_des [rad]
float64 tip_position_m   # L * theta_des [m]
float64 duration_s       # length of the episode this setpoint starts [s]; 0: until stopped
float64 link_length_m    # L of the link [m] (tip_position_m = L * hub_angle_rad); 0: unknown
