# Amplifier output applied to the motor (thesis 3.3.4, Table 3.4).
uint8 MODE_CURRENT=0   # linear current amplifier: current_a is the armature current reference
uint8 MODE_VOLTAGE=1   # voltage amplifier: voltage_v is the armature voltage
std_msgs/Header header
uint64 tick            # the tick of the command this drive answers
uint8 mode             # MODE_CURRENT or MODE_VOLTAGE
float64 current_a      # armature current reference [A] (current mode; 0 when disabled)
float64 voltage_v      # armature voltage [V] (voltage mode; 0 when disabled)
bool enabled           # amplifier enabled
bool saturated         # the command was clipped at a current or voltage limit
bool fault             # watchdog or bad-command fault latched (output forced to zero)
string fault_reason    # empty when no fault
uint32 graph_id        # the graph of the amplifier (parameter graph_id): a plant applies only its own
