# What the simulated plant knows and a real arm does not measure. Plant only.
std_msgs/Header header
uint64 tick                     # control tick index j
string model                    # "amm" or "fem"
float64 hub_angle_rad           # theta [rad]
float64 hub_rate_rad_s          # theta_dot [rad/s]
float64[] coordinates           # modal (AMM) or nodal (FEM) generalized coordinates [m or rad]
float64[] coordinate_rates      # their time derivatives
float64 tip_deflection_m        # y(L,t) relative to the hub's rigid line [m]
float64 tip_position_m          # p(L,t) = L*theta + y(L,t) [m]
float64 armature_current_a      # i_a [A]
float64 hub_torque_nm           # torque applied at the hub by the motor through the gear [N m]
bool limit_low                  # hub at or beyond the low limit switch
bool limit_high                 # hub at or beyond the high limit switch
