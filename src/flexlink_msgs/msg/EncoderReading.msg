# Quadrature encoder on the motor shaft, read as the hub angle (thesis 3.3.2: "the optical encoder
# is mounted on the shaft of the motor"; 1024 lines x 4 = 4096 counts per MOTOR revolution).
# One message per control tick; header.stamp is the plant's sample time.
std_msgs/Header header
uint64 tick              # control tick index j (0 at episode start)
int64 counts             # raw quadrature counts since the encoder's zero (motor-shaft counts)
uint32 counts_per_rev    # counts per revolution of the HUB (load side) = 4 x lines x N_r (204800 for N_r = 50)
float64 angle_rad        # hub angle theta = counts * 2*pi / counts_per_rev [rad]
