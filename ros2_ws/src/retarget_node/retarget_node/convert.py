"""Conversions at the ROS boundary: HumanMotion -> joints, G1Reference <-> RobotReference, feasibility <-> report.

Messages are read and written by attribute only; no rclpy import. The message classes are imported lazily
(style_msgs) or passed in, so the core and its tests run without a ROS graph.
"""
from __future__ import annotations

import math

import numpy as np

from g1_robot import JOINT_NAMES
from style_gen_node.motion.skeleton import NUM_JOINTS as H_JOINTS, SMPL22_JOINT_NAMES

from .core import G1Reference, RetargetError
from .feasibility import FeasibilityResult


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
    m.guidance_scale, m.seed = float("nan"), -1
    m.fps = float(fps)
    m.num_frames = int(joints.shape[0])
    m.joint_names = list(SMPL22_JOINT_NAMES)
    m.positions = np.asarray(joints, dtype=np.float32).ravel().tolist()
    m.features, m.feature_dim = [], 0
    return m


def feasibility_to_msg(res: FeasibilityResult | None, msg):
    """Fill a style_msgs/FeasibilityReport (passed in, e.g. ref_msg.feasibility)."""
    if res is None:
        msg.feasible = False
        msg.reasons = ["feasibility not checked"]
        return msg
    msg.feasible = bool(res.feasible)
    msg.reasons = list(res.reasons)
    msg.joint_limit_violations = int(res.joint_limit_violations)
    msg.max_joint_speed_ratio = float(res.max_joint_speed_ratio)
    msg.max_joint_speed_joint = str(res.max_joint_speed_joint)
    msg.self_collision_frames = int(res.self_collision_frames)
    msg.max_unbalanced_duration_s = float(res.max_unbalanced_duration_s)
    msg.max_ik_residual_m = float(res.max_ik_residual_m)
    msg.max_foot_penetration_m = float(res.max_foot_penetration_m)
    return msg


def feasibility_from_msg(msg) -> FeasibilityResult:
    return FeasibilityResult(
        feasible=bool(msg.feasible), reasons=list(msg.reasons), joint_limit_violations=int(msg.joint_limit_violations),
        max_joint_speed_ratio=float(msg.max_joint_speed_ratio), max_joint_speed_joint=str(msg.max_joint_speed_joint),
        self_collision_frames=int(msg.self_collision_frames),
        max_unbalanced_duration_s=float(msg.max_unbalanced_duration_s),
        max_ik_residual_m=float(msg.max_ik_residual_m), max_foot_penetration_m=float(msg.max_foot_penetration_m))


def _flat(a) -> list[float]:
    return np.asarray(a, dtype=np.float64).ravel().tolist()


def reference_to_msg(ref: G1Reference, msg_cls=None, stamp=None):
    """G1Reference -> style_msgs/RobotReference."""
    if msg_cls is None:
        from style_msgs.msg import RobotReference as msg_cls  # noqa: N813
    m = msg_cls()
    if stamp is not None:
        m.header.stamp = stamp
    m.header.frame_id = "world"
    m.reference_id = ref.reference_id
    m.source_motion_id = ref.source_motion_id
    m.fps = float(ref.fps)
    m.num_frames = ref.num_frames
    m.joint_names = list(ref.joint_names)
    m.root_position = _flat(ref.root_position)
    m.root_orientation = _flat(ref.root_orientation)
    m.joint_positions = _flat(ref.joint_positions)
    m.joint_velocities = _flat(ref.joint_velocities)
    m.root_linear_velocity_b = _flat(ref.root_linear_velocity_b)
    m.root_angular_velocity_b = _flat(ref.root_angular_velocity_b)
    m.foot_contacts = np.asarray(ref.foot_contacts, dtype=np.uint8).ravel().tolist()
    m.end_effector_names = list(ref.end_effector_names)
    m.end_effector_positions = _flat(ref.end_effector_positions)
    feasibility_to_msg(ref.feasibility, m.feasibility)
    return m


def msg_to_reference(m) -> G1Reference:
    """style_msgs/RobotReference -> G1Reference (ValueError naming a field with the wrong size)."""
    T = int(m.num_frames)
    names = tuple(str(n) for n in m.joint_names) or JOINT_NAMES
    ee = tuple(str(n) for n in m.end_effector_names)

    def arr(field: str, *shape: int, dtype=np.float64) -> np.ndarray:
        a = np.asarray(getattr(m, field), dtype=dtype)
        n = int(np.prod(shape))
        if a.size != T * n:
            raise ValueError(f"RobotReference.{field} has {a.size} values, expected {T}x{n}")
        return a.reshape((T, *shape))

    root_q = arr("root_orientation", 4)
    yaw = np.unwrap(np.arctan2(2 * (root_q[:, 3] * root_q[:, 2] + root_q[:, 0] * root_q[:, 1]),
                               1 - 2 * (root_q[:, 1] ** 2 + root_q[:, 2] ** 2))) if T else np.zeros(0)
    return G1Reference(
        fps=float(m.fps), joint_names=names, end_effector_names=ee, reference_id=str(m.reference_id),
        source_motion_id=str(m.source_motion_id),
        root_position=arr("root_position", 3), root_orientation=root_q,
        joint_positions=arr("joint_positions", len(names)), joint_velocities=arr("joint_velocities", len(names)),
        root_linear_velocity_b=arr("root_linear_velocity_b", 3), root_angular_velocity_b=arr("root_angular_velocity_b", 3),
        foot_contacts=arr("foot_contacts", 2, dtype=np.uint8),
        end_effector_positions=arr("end_effector_positions", len(ee), 3),
        yaw_rate=np.gradient(yaw, 1.0 / float(m.fps)) if T > 1 else np.zeros(T),
        feasibility=feasibility_from_msg(m.feasibility),
    )
