# Quadrature encoder at the hub (thesis 3.3.2: 1024 lines, 4096 counts/rev).
# One message per control tick; header.stamp is the plant's sample time.
std_msgs/Header header
uint64 tick              # control tick index j (0 at episode start)
int64 counts             # raw quadrature counts since the encoder's zero
uint32 counts_per_rev    # counts per revolution of the hub (4096)
float64 angle_rad        # hub angle theta = counts * 2*pi / counts_per_rev [rad]
