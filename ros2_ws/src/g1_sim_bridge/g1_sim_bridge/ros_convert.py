"""Conversions at the ROS boundary (quaternion order, reference frames to sim poses).

No rclpy import: it reads message objects by attribute, so it is testable without a ROS graph.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from g1_robot import NUM_JOINTS


def xyzw_to_wxyz(q) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return np.array([w, x, y, z])


def wxyz_to_xyzw(q) -> np.ndarray:
    w, x, y, z = (float(v) for v in q)
    return np.array([x, y, z, w])


@dataclass
class ReferencePose:
    root_pos: np.ndarray
    root_quat_wxyz: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray | None
    root_lin_vel: np.ndarray | None   # world frame
    root_ang_vel: np.ndarray | None   # body frame (MuJoCo free-joint convention)
    joint_names: list[str] | None


def reference_frame_pose(ref, frame: int) -> ReferencePose:
    """Frame `frame` of a style_msgs/RobotReference as a sim pose; ValueError naming what is wrong."""
    T = int(ref.num_frames)
    names = list(ref.joint_names) or None
    nj = len(names) if names else NUM_JOINTS
    if T <= 0:
        raise ValueError("reference has no frames")
    if not (0 <= frame < T):
        raise ValueError(f"frame {frame} outside the reference's {T} frames")

    def arr(field: str, width: int, required: bool = True) -> np.ndarray | None:
        a = np.asarray(getattr(ref, field), dtype=np.float64)
        if a.size == 0 and not required:
            return None
        if a.size != T * width:
            raise ValueError(f"reference field {field} has {a.size} values, expected {T}x{width}")
        return a.reshape(T, width)

    pos, quat = arr("root_position", 3), arr("root_orientation", 4)
    q = arr("joint_positions", nj)
    dq = arr("joint_velocities", nj, required=False)
    v_b = arr("root_linear_velocity_b", 3, required=False)
    w_b = arr("root_angular_velocity_b", 3, required=False)
    qwxyz = xyzw_to_wxyz(quat[frame])
    v_world = None
    if v_b is not None:
        v_world = _rotate(qwxyz, v_b[frame])
    return ReferencePose(
        root_pos=pos[frame], root_quat_wxyz=qwxyz, joint_pos=q[frame],
        joint_vel=None if dq is None else dq[frame], root_lin_vel=v_world,
        root_ang_vel=None if w_b is None else w_b[frame], joint_names=names,
    )


def _rotate(q_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q_wxyz / np.linalg.norm(q_wxyz)
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    return r @ v
