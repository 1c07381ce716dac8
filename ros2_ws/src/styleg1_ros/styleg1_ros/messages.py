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


# ---------------------------------------------------------------------- robot state out (both bridges)
def to_stamp(t: float):
    """Seconds on the bridge's clock -> builtin_interfaces/Time."""
    from builtin_interfaces.msg import Time

    sec, nsec = divmod(int(round(t * 1e9)), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


def state_messages(t: float, q, dq, effort, quat_wxyz, gyro, acc, *, status: int = 0, status_text: str = "ok",
                   sim_step: int = 0, last_target_sequence: int = 0, reset_count: int = 0):
    """(RobotState, JointState, Imu) of one proprioceptive sample: what the simulated bridge and the hardware
    bridge publish on /g1/state, /g1/joint_states and /g1/imu, built once so the two cannot differ."""
    from geometry_msgs.msg import Quaternion, Vector3
    from sensor_msgs.msg import Imu, JointState
    from style_msgs.msg import RobotState

    stamp = to_stamp(t)
    names = list(JOINT_NAMES)
    quat = Quaternion()
    quat.w, quat.x, quat.y, quat.z = (float(v) for v in quat_wxyz)
    g = Vector3(x=float(gyro[0]), y=float(gyro[1]), z=float(gyro[2]))
    a = Vector3(x=float(acc[0]), y=float(acc[1]), z=float(acc[2]))
    msg = RobotState()
    msg.header.stamp, msg.header.frame_id = stamp, "pelvis"
    msg.status, msg.status_text = int(status), str(status_text)
    msg.sim_step, msg.last_target_sequence = int(sim_step), int(last_target_sequence)
    msg.reset_count = int(reset_count)
    msg.joint_names = names
    msg.joint_positions = [float(v) for v in q]
    msg.joint_velocities = [float(v) for v in dq]
    msg.joint_efforts = [float(v) for v in effort]
    msg.imu_orientation, msg.imu_angular_velocity, msg.imu_linear_acceleration = quat, g, a
    js = JointState()
    js.header.stamp = stamp
    js.name = names
    js.position, js.velocity, js.effort = msg.joint_positions, msg.joint_velocities, msg.joint_efforts
    imu = Imu()
    imu.header.stamp, imu.header.frame_id = stamp, "imu_in_pelvis"
    imu.orientation, imu.angular_velocity, imu.linear_acceleration = quat, g, a
    return msg, js, imu


def ground_truth_messages(t: float, base_pos, base_quat_wxyz, lin_vel_body, ang_vel_body, foot_contact, foot_force):
    """(Odometry world -> pelvis, twist in the pelvis frame; FootContacts): the simulator's truth topics."""
    from geometry_msgs.msg import Vector3
    from nav_msgs.msg import Odometry
    from style_msgs.msg import FootContacts

    stamp = to_stamp(t)
    od = Odometry()
    od.header.stamp, od.header.frame_id, od.child_frame_id = stamp, "world", "pelvis"
    p = od.pose.pose.position
    p.x, p.y, p.z = (float(v) for v in base_pos)
    o = od.pose.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in base_quat_wxyz)
    od.twist.twist.linear = Vector3(x=float(lin_vel_body[0]), y=float(lin_vel_body[1]), z=float(lin_vel_body[2]))
    od.twist.twist.angular = Vector3(x=float(ang_vel_body[0]), y=float(ang_vel_body[1]), z=float(ang_vel_body[2]))
    fc = FootContacts()
    fc.header.stamp = stamp
    fc.left, fc.right = bool(foot_contact[0]), bool(foot_contact[1])
    fc.left_normal_force, fc.right_normal_force = float(foot_force[0]), float(foot_force[1])
    return od, fc


def estimate_message(t: float, pos, quat_wxyz, vel_world):
    """nav_msgs/Odometry of the robot's own pose estimate: world (the trial's frame) -> pelvis, the twist's linear
    part in the pelvis frame as REP 105 has it (angular left zero: the IMU's rate is on /g1/imu)."""
    import numpy as np
    from geometry_msgs.msg import Vector3
    from nav_msgs.msg import Odometry

    from styleg1_common.geometry import quat_to_matrix_wxyz

    od = Odometry()
    od.header.stamp, od.header.frame_id, od.child_frame_id = to_stamp(t), "world", "pelvis"
    p = od.pose.pose.position
    p.x, p.y, p.z = (float(v) for v in pos)
    o = od.pose.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in quat_wxyz)
    v_b = quat_to_matrix_wxyz(np.asarray(quat_wxyz, dtype=np.float64)).T @ np.asarray(vel_world, dtype=np.float64)
    od.twist.twist.linear = Vector3(x=float(v_b[0]), y=float(v_b[1]), z=float(v_b[2]))
    return od


# ---------------------------------------------------------------------- the robot in RViz / Foxglove
WORLD_FRAME = "world"
REFERENCE_PREFIX = "reference/"  # the reference "ghost": the same URDF drawn on frames with this prefix


GHOST_RGBA = (0.35, 0.75, 1.0, 0.35)


def robot_description_msg(ghost: bool = False):
    """std_msgs/String with the G1's URDF (written from the MJCF: g1_robot.urdf); ``ghost``: the reference's
    copy, links on frames "reference/...", one translucent colour."""
    from std_msgs.msg import String

    from g1_robot.urdf import urdf

    if ghost:
        return String(data=urdf(prefix=REFERENCE_PREFIX, name="g1_reference", rgba=GHOST_RGBA))
    return String(data=urdf())


def tf_message(t: float, q=None, base_pos=None, base_quat_wxyz=None, prefix: str = ""):
    """tf2_msgs/TFMessage: ``world -> <prefix>pelvis`` (when the base pose is given) and every joint's transform
    at joint angles ``q`` (robot table order; None: the base only)."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    from g1_robot.urdf import ROOT_LINK, joint_transforms

    stamp = to_stamp(t)
    frames = [] if base_pos is None else [(WORLD_FRAME, prefix + ROOT_LINK, base_pos, base_quat_wxyz)]
    if q is not None:
        frames += joint_transforms(q, prefix)
    out = []
    for parent, child, xyz, rot in frames:
        ts = TransformStamped()
        ts.header.stamp, ts.header.frame_id, ts.child_frame_id = stamp, parent, child
        tr, r = ts.transform.translation, ts.transform.rotation
        tr.x, tr.y, tr.z = (float(v) for v in xyz)
        r.w, r.x, r.y, r.z = (float(v) for v in rot)
        out.append(ts)
    return TFMessage(transforms=out)
