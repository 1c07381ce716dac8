"""Message conversions (no ROS graph): HumanMotion -> joints with clear errors, G1Reference <-> RobotReference."""
from __future__ import annotations

import numpy as np
import pytest

from g1_robot import END_EFFECTOR_BODIES, JOINT_NAMES
from human_motion.skeleton import SMPL22_JOINT_NAMES
from retarget_node.convert import human_motion_to_joints, joints_to_human_motion
from retarget_node.config import RetargetError
from styleg1_ros.messages import reference_from_msg, reference_to_msg

WALK = "dataset-2_walk_normal_001"


@pytest.fixture()
def motion(clip):
    from style_msgs.msg import HumanMotion

    j, fps = clip(WALK)
    return joints_to_human_motion(j[:60], fps, HumanMotion, motion_id="walk-test")


def test_human_motion_roundtrip_and_reordering_by_name(motion, clip):
    j, fps = clip(WALK)
    out, f = human_motion_to_joints(motion)
    assert f == fps and out.shape == (60, 22, 3)
    assert np.allclose(out, j[:60], atol=1e-6)
    # joints given in another order are mapped by name
    perm = np.random.default_rng(0).permutation(22)
    motion.joint_names = [SMPL22_JOINT_NAMES[i] for i in perm]
    motion.positions = np.asarray(j[:60][:, perm], dtype=np.float32).ravel().tolist()
    out2, _ = human_motion_to_joints(motion)
    assert np.allclose(out2, j[:60], atol=1e-6)


@pytest.mark.parametrize("mutate, needle", [
    (lambda m: setattr(m, "joint_names", ["Hips"] + list(m.joint_names[1:])), "wrong skeleton"),
    (lambda m: setattr(m, "joint_names", []), "joint_names is empty"),
    (lambda m: setattr(m, "positions", list(m.positions[:-3])), "positions has"),
    (lambda m: setattr(m, "num_frames", 0), "no frames"),
    (lambda m: setattr(m, "fps", float("nan")), "fps"),
    (lambda m: setattr(m, "positions", [float("nan")] + list(m.positions[1:])), "NaN"),
])
def test_bad_human_motion_messages(motion, mutate, needle):
    mutate(motion)
    with pytest.raises(RetargetError, match=needle):
        human_motion_to_joints(motion)


def test_reference_message_roundtrip(retargeted):
    from style_msgs.msg import RobotReference

    ref = retargeted(WALK)
    msg = reference_to_msg(ref, RobotReference)
    T = ref.num_frames
    assert msg.num_frames == T and msg.fps == 30.0
    assert list(msg.joint_names) == list(JOINT_NAMES)
    assert list(msg.end_effector_names) == list(END_EFFECTOR_BODIES)
    assert len(msg.root_orientation) == 4 * T and len(msg.joint_positions) == 29 * T
    assert len(msg.foot_contacts) == 2 * T
    assert msg.feasibility.feasible == ref.feasibility.feasible
    back = reference_from_msg(msg)
    for k in ("root_position", "root_orientation", "joint_positions", "joint_velocities", "root_linear_velocity_b",
              "root_angular_velocity_b", "foot_contacts", "end_effector_positions"):
        assert np.allclose(getattr(back, k), getattr(ref, k)), k
    assert np.allclose(back.yaw_rate, ref.yaw_rate, atol=1e-6)
    assert back.feasibility.max_ik_residual_m == pytest.approx(ref.feasibility.max_ik_residual_m, rel=1e-6)


def test_the_sim_bridge_can_start_from_a_reference_frame(retargeted):
    """The bridge's reader of RobotReference accepts what the retargeter writes."""
    from style_msgs.msg import RobotReference

    ref = retargeted(WALK)
    msg = reference_to_msg(ref, RobotReference)
    pose = reference_from_msg(msg, min_frames=1).frame_pose(10)
    assert np.allclose(pose.joint_pos, ref.joint_positions[10])
    assert np.allclose(pose.root_pos, ref.root_position[10])
