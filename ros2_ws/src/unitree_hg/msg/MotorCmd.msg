# One motor's command (Unitree hg series).
uint8 mode        # 1 = enable (FOC), 0 = off
float32 q         # target position, rad
float32 dq        # target velocity, rad/s
float32 tau       # feed-forward torque, N m
float32 kp        # position gain
float32 kd        # velocity gain
uint32 reserve
