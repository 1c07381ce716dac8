# Simulator ground truth for evaluation only: which G1 feet touch the ground.
std_msgs/Header header
bool left
bool right
float64 left_normal_force   # N
float64 right_normal_force  # N
