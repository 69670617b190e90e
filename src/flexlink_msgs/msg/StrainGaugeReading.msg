# Strain gauge at the base of the link (thesis 3.3.2).
# One message per control tick; header.stamp is the plant's sample time.
std_msgs/Header header
uint64 tick               # control tick index j
float64 bridge_voltage_v  # amplified bridge output as sampled by the ADC [V]
float64 tip_deflection_m  # calibrated tip deflection y(L,t), thesis eq. 3.41 [m]
