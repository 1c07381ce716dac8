"""Core types <-> style_msgs: the one conversion of each, used by nodes, tests, the launcher and bag analysis.

Messages are read and written by attribute only and the message classes are imported lazily, so bag
analysis and the tests convert without an rclpy graph. A message is checked as it is read: a reference
from a message is a checked ``G1Reference`` or a ValueError naming the field.
"""
from __future__ import annotations

import numpy as np

from g1_robot import JOINT_NAMES, NUM_JOINTS
from g1_robot.reference import FeasibilityResult, G1Reference
from styleg1_common.geometry import yaw_from_xyzw


def feasibility_to_msg(res: FeasibilityResult | None, msg):
    """Fill a style_msgs/FeasibilityReport (passed in, e.g. ref_msg.feasibility); None = not checked."""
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
    m.foot_contacts = [int(v > 0.5) for v in np.asarray(ref.foot_contacts).ravel()]
    m.end_effector_names = list(ref.end_effector_names)
    m.end_effector_positions = _flat(ref.end_effector_positions)
    feasibility_to_msg(ref.feasibility, m.feasibility)
    return m


def reference_from_msg(m, min_frames: int = 2) -> G1Reference:
    """style_msgs/RobotReference -> checked G1Reference (ValueError naming what is wrong).

    Required: fps, root pose and joint positions (in the robot table's order). Optional arrays may be
    empty: joint and root velocities are then zero, both feet in contact, end effectors unknown (zeros)."""
    T = int(m.num_frames)
    if T <= 0:
        raise ValueError("reference has no frames")
    if T < min_frames:
        raise ValueError(f"reference has {T} frame(s); need at least {min_frames}")
    if not (np.isfinite(m.fps) and m.fps > 0):
        raise ValueError(f"reference fps {m.fps} is not positive")
    names = tuple(str(n) for n in m.joint_names) or JOINT_NAMES
    if names != tuple(JOINT_NAMES):
        unknown = [n for n in names if n not in JOINT_NAMES]
        raise ValueError(f"reference joints must be the robot table's {NUM_JOINTS} in order (unknown: {unknown[:3]})")

    def arr(field: str, *shape: int, default: float | None = None, dtype=np.float64) -> np.ndarray:
        a = np.asarray(getattr(m, field), dtype=dtype)
        if a.size == 0 and default is not None:
            return np.full((T, *shape), default, dtype=np.float64)
        n = int(np.prod(shape))
        if a.size != T * n:
            raise ValueError(f"reference field {field} has {a.size} values, expected {T}x{n}")
        return a.reshape((T, *shape)).astype(np.float64)

    ee_names = tuple(str(n) for n in m.end_effector_names)
    ee = np.asarray(m.end_effector_positions, dtype=np.float64)
    if ee.size == 0:
        ee, ee_names = np.zeros((T, 1, 3)), ee_names[:1]
    elif ee.size % (T * 3):
        raise ValueError(f"reference end_effector_positions has {ee.size} values, not {T} x K x 3")
    root_q = arr("root_orientation", 4)
    yaw = np.unwrap(yaw_from_xyzw(root_q))
    ref = G1Reference(
        fps=float(m.fps), joint_names=names, end_effector_names=ee_names, reference_id=str(m.reference_id),
        source_motion_id=str(getattr(m, "source_motion_id", "")),
        root_position=arr("root_position", 3), root_orientation=root_q,
        joint_positions=arr("joint_positions", NUM_JOINTS), joint_velocities=arr("joint_velocities", NUM_JOINTS, default=0.0),
        root_linear_velocity_b=arr("root_linear_velocity_b", 3, default=0.0),
        root_angular_velocity_b=arr("root_angular_velocity_b", 3, default=0.0),
        foot_contacts=arr("foot_contacts", 2, default=1.0),
        end_effector_positions=ee.reshape(T, -1, 3),
        yaw_rate=np.gradient(yaw, 1.0 / float(m.fps)) if T > 1 else np.zeros(T),
        # a bag row read back without the nested report (styleg1_bringup.bag) has no feasibility field
        feasibility=feasibility_from_msg(m.feasibility) if hasattr(m, "feasibility") else None,
    )
    return ref.checked(min_frames)
