# Joint-position targets for the G1's PD loop (sent at 50 Hz by the tracker).
# The bridge runs tau = kp*(q_target - q) + kd*(dq_target - dq), clipped to the effort limits.
std_msgs/Header header      # stamp: the bridge clock time of the state this command answers
uint64 sequence             # increasing counter, echoed in RobotState.last_target_sequence

string[] joint_names        # names of the entries below; empty = all 29 in the robot table's order
float64[] positions         # rad (required, one per joint)
float64[] velocities        # rad/s feed-forward velocity targets (optional: empty = 0)
float64[] kp                # Nm/rad per joint (optional: empty = the bridge's default gains)
float64[] kd                # Nm s/rad per joint (optional: empty = the bridge's default gains)
