# One atomic snapshot of the simulated G1's proprioception (what a real robot's sensors give).
std_msgs/Header header      # stamp: simulation time

uint8 STATUS_OK=0
uint8 STATUS_STALE_HOLD=1   # no joint targets for more than 3 control periods: holding with damping
uint8 STATUS_FALLEN=2       # the base dropped or tilted beyond the fall thresholds
uint8 STATUS_DIVERGED=3     # numerical blow-up (NaN/Inf or runaway velocities); the sim was reset
uint8 STATUS_SAFETY_STOP=4  # hardware bridge: its safety machine damps the motors after a fault (status_text: why)
uint8 status
string status_text

uint64 sim_step             # physics steps since the last reset (1 kHz in the bridge)
uint64 last_target_sequence # JointTargets.sequence applied most recently (0 = none yet)
uint32 reset_count          # /g1/reset calls served so far: a state from before the latest reset has a smaller one

string[] joint_names        # 29 names, the robot table's order
float64[] joint_positions   # rad
float64[] joint_velocities  # rad/s
float64[] joint_efforts     # Nm, applied (after clipping)

geometry_msgs/Quaternion imu_orientation     # pelvis IMU orientation in the world
geometry_msgs/Vector3 imu_angular_velocity   # rad/s, IMU frame
geometry_msgs/Vector3 imu_linear_acceleration  # m/s^2, IMU frame (includes gravity reaction)
