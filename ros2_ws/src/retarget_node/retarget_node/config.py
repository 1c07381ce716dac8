"""Retargeting settings and the error a caller gets for a motion that cannot be retargeted."""

from __future__ import annotations

from dataclasses import dataclass





REFERENCE_FPS = 30.0  # paper: the robot reference is 30 Hz
STANCE_CLEARANCE = 3e-4  # m between a stance sole and the floor in the targets
FLOOR_ACTIVATION = 0.02  # m: a foot whose sole is this close to the floor gets 'stay above' inequalities


class RetargetError(ValueError):
    """The input motion cannot be retargeted; the message says why."""


@dataclass(frozen=True)
class RetargetConfig:
    fps: float = REFERENCE_FPS
    min_frames: int = 8                 # at the output rate
    smooth_window: int = 9              # Savitzky-Golay on the 30 Hz keypoints (~5 Hz cut-off)
    smooth_order: int = 3
    contact_height: float = 0.05        # paper contact rule (m, m per frame at 30 Hz)
    contact_displacement: float = 0.02
    first_iters: int = 60
    max_iters: int = 3
    tol: float = 4e-3                   # stop when the largest step component is below this (rad or m)
    damping: float = 1e-3
    max_step: float = 0.2               # trust region per iteration (rad) on joints
    # task weights (residual multipliers; metres ~ radians)
    w_foot_stance: float = 10.0
    w_foot_swing: float = 4.0
    w_foot_rot_stance: float = 3.0
    w_foot_rot_swing: float = 0.1
    w_root_xy: float = 3.0
    w_root_z: float = 1.0
    w_root_rot: float = 2.0
    w_torso_rot: float = 1.5
    w_knee: float = 1.0
    w_elbow: float = 1.5
    w_wrist: float = 1.0
    w_posture: float = 0.03             # every joint towards the default pose
    w_posture_wrist: float = 0.4        # wrist joints: unobserved (no hands in SMPL-22)
    w_posture_hip: float = 0.15         # hip roll/yaw: keeps the legs on the natural IK branch
    w_temporal: float = 0.15            # joints towards the previous frame's solution
    penetration_tol: float = 1e-3       # a foot deeper than this is lifted and re-solved
    w_collision: float = 30.0           # penalty weight of violated (linearised) self-collision inequalities
    collision_activation: float = 0.05  # pairs closer than margin + this get a linearised inequality
    relinearize_avoidance: bool = True  # re-linearise after a step in which an avoidance inequality was active
    collision_margin: float = 0.01     # m of clearance kept between avoided capsules
