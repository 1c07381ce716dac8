# A whole-body joint reference for the Unitree G1 (29 DoF), uniform in time (paper: 30 Hz).
# World frame is REP-103 (x forward, y left, z up, metres); quaternions are x, y, z, w as in ROS.
std_msgs/Header header

string reference_id
string source_motion_id     # HumanMotion.motion_id it was retargeted from ("" if none)
float32 fps                 # frames per second (30)
uint32 num_frames           # T
string[] joint_names        # 29 names in the order of the arrays below (the robot table's order)

float64[] root_position     # T*3   pelvis position in the world, m
float64[] root_orientation  # T*4   pelvis orientation in the world, quaternion x y z w
float64[] joint_positions   # T*29  rad
float64[] joint_velocities  # T*29  rad/s
float64[] root_linear_velocity_b   # T*3 pelvis linear velocity in the pelvis (root) frame, m/s
float64[] root_angular_velocity_b  # T*3 pelvis angular velocity in the pelvis frame, rad/s (z = yaw rate)
uint8[] foot_contacts       # T*2   1 if the [left, right] foot is in stance
string[] end_effector_names # K body names (e.g. feet, wrists, torso)
float64[] end_effector_positions   # T*K*3 world positions, m

FeasibilityReport feasibility
