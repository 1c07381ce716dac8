"""The retargeter's input at the ROS boundary: style_msgs/HumanMotion <-> SMPL-22 joints, checked.

Messages are read and written by attribute only; no rclpy import. The message classes are imported lazily
(style_msgs) or passed in, so the core and its tests run without a ROS graph. The reference's conversion
is ``styleg1_ros.messages`` (shared with the tracker, the bridge and bag analysis).
"""
from __future__ import annotations

import math

import numpy as np

from human_motion.skeleton import NUM_JOINTS as H_JOINTS, SMPL22_JOINT_NAMES

from .config import RetargetError


def human_motion_to_joints(msg) -> tuple[np.ndarray, float]:
    """style_msgs/HumanMotion -> ((T,22,3) SMPL-22 REP-103 joints in SMPL order, fps). RetargetError if malformed."""
    names = [str(n) for n in msg.joint_names]
    fps = float(msg.fps)
    T = int(msg.num_frames)
    if not (math.isfinite(fps) and fps > 0):
        raise RetargetError(f"fps must be positive and finite, got {msg.fps}")
    if not names:
        raise RetargetError("joint_names is empty; expected the 22 SMPL-22 joint names")
    if len(set(names)) != len(names):
        raise RetargetError("joint_names has duplicates")
    missing = [n for n in SMPL22_JOINT_NAMES if n not in names]
    if missing:
        unknown = [n for n in names if n not in SMPL22_JOINT_NAMES]
        raise RetargetError(f"wrong skeleton: joint_names lack SMPL-22 joints {missing}"
                            + (f" (unknown names {unknown[:5]})" if unknown else ""))
    pos = np.asarray(msg.positions, dtype=np.float64)
    J = len(names)
    if T <= 0:
        raise RetargetError("num_frames is 0: the motion has no frames")
    if pos.size != T * J * 3:
        raise RetargetError(f"positions has {pos.size} values, expected num_frames*joints*3 = {T}*{J}*3 = {T * J * 3}")
    pos = pos.reshape(T, J, 3)
    idx = [names.index(n) for n in SMPL22_JOINT_NAMES]
    joints = pos[:, idx]
    if not np.isfinite(joints).all():
        t = int(np.argwhere(~np.isfinite(joints))[0, 0])
        raise RetargetError(f"positions contain NaN or infinite values (first at frame {t})")
    assert joints.shape[1] == H_JOINTS
    return joints, fps


def joints_to_human_motion(joints: np.ndarray, fps: float, msg_cls=None, motion_id: str = "", content: str = "",
                           style: str = ""):
    """(T,22,3) REP-103 joints -> style_msgs/HumanMotion (for tests and tools)."""
    if msg_cls is None:
        from style_msgs.msg import HumanMotion as msg_cls  # noqa: N813
    m = msg_cls()
    m.motion_id, m.content, m.style = motion_id, content, style
    m.style_intensity, m.seed = float("nan"), -1
    m.fps = float(fps)
    m.num_frames = int(joints.shape[0])
    m.joint_names = list(SMPL22_JOINT_NAMES)
    m.positions = np.asarray(joints, dtype=np.float32).ravel().tolist()
    m.features, m.feature_dim = [], 0
    return m
