# A human motion on the canonical 22-joint SMPL skeleton of HumanML3D.
# Positions are REP-103: x forward, y left, z up, metres. Frames are uniform in time.
std_msgs/Header header

string motion_id            # unique id of this motion (e.g. "gen-<uuid>" or the library id)
string content              # content label or source ("walk", "/data/x.bvh")
string style                # style label or source of the exemplar
float32 style_intensity     # the lambda it was generated at (GenerateMotion.srv; NaN if not generated)
int64 seed                  # sampler seed (-1 if not generated)

float32 fps                 # frames per second (generator: 20)
uint32 num_frames           # T
string[] joint_names        # J names, SMPL-22 order
float32[] positions         # T*J*3, row-major [t][j][xyz], metres, REP-103 world frame
float32[] features          # optional T'*263 HumanML3D features (un-normalised); empty if absent
uint32 feature_dim          # 263 when features are present, else 0
