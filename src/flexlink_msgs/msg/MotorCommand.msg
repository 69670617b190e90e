# Controller output: the command voltage into the amplifier (thesis eq. 4.1, u).
std_msgs/Header header
uint64 tick         # the tick whose readings this command answers
float64 voltage_v   # command voltage u [V]
uint32 graph_id     # the graph this command belongs to (parameter graph_id; 0: not set)
