# Tracker progress, published while a reference is being executed.
std_msgs/Header header
uint8 MODE_IDLE=0
uint8 MODE_TRACKING=1
uint8 MODE_HOLD=2            # stale state or safety stop: holding / damping
uint8 MODE_STOPPED=3         # fall or divergence: trial ended
uint8 mode
string reference_id
uint32 frame                 # current reference frame index
float32 progress             # 0..1
float32 tracking_error       # mean normalised joint deviation so far
string message
