# Whether a G1 reference is within what the robot can do, and why not (paper: PHC protocol).
bool feasible
string[] reasons                    # one human-readable line per failed check; empty when feasible

uint32 joint_limit_violations       # frames x joints that had to be clamped to the MJCF limits
float32 max_joint_speed_ratio       # max |qdot| / velocity limit over all joints and frames
string max_joint_speed_joint        # joint where that max occurs
uint32 self_collision_frames        # frames with a self-collision between non-adjacent links
float32 max_unbalanced_duration_s   # longest stretch with the ground-projected CoM outside support
float32 max_ik_residual_m           # worst keypoint residual of the IK, metres
float32 max_foot_penetration_m      # deepest foot below the floor, metres (>= 0)
