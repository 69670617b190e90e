# Progress of a gain-tuning run (thesis 4.2.1 GA, 4.2.2 BFO).
std_msgs/Header header
string method              # "ga" or "bfo"
string backend             # "batch" or "graph"
uint32 iteration           # generation (GA) or chemotactic stage (BFO)
uint32 max_iterations
uint64 evaluations         # episodes scored so far
float64 best_fitness       # eq. 4.2 [m^2 s]
float64 iteration_best_fitness
float64 mean_fitness
float64 best_kp            # [V/rad]
float64 best_kd            # [V s/rad]
float64 best_kf            # [V s/m]
