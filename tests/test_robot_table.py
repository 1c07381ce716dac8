"""The robot table is the one source of joint order, limits, motors and gains, and agrees with the MJCF."""
import math

import mujoco
import numpy as np
import pytest

from g1_robot import ACTION_SCALE_RAD, JOINT_NAMES, NUM_JOINTS, mjcf_path, robot_table


def test_joint_order_matches_the_mjcf_hinges():
    model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
    hinges = [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert NUM_JOINTS == 29
    assert list(JOINT_NAMES) == hinges


def test_limits_are_read_from_the_mjcf():
    t = robot_table()
    model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
    for i, name in enumerate(JOINT_NAMES):
        lo, hi = model.jnt_range[model.joint(name).id]
        assert t.lower[i] == pytest.approx(lo) and t.upper[i] == pytest.approx(hi)
    assert (t.lower < t.upper).all()
    assert t.within_limits(t.default_pose).all()


def test_motor_figures_and_derived_gains():
    t = robot_table()
    knee = JOINT_NAMES.index("left_knee_joint")
    ankle = JOINT_NAMES.index("left_ankle_pitch_joint")
    # 7520-22 reflected inertia: 0.489e-4*(4.5*5)^2 + 0.109e-4*5^2 + 0.738e-4
    assert t.armature[knee] == pytest.approx(0.489e-4 * 22.5**2 + 0.109e-4 * 25 + 0.738e-4)
    assert t.effort_limit[knee] == 139.0 and t.effort_limit[ankle] == 50.0
    kp, kd = t.gains("motor")
    wn = 2 * math.pi * 10
    assert kp[knee] == pytest.approx(t.armature[knee] * wn**2)
    assert kd[knee] == pytest.approx(4 * t.armature[knee] * wn)
    assert kp[ankle] == pytest.approx(28.5, abs=0.1)  # the figure SPEC section 13 quotes
    # one action scale, the robot table's, is what a policy is built with
    from tracker_node.policy import PolicyConfig

    assert PolicyConfig().action_scale == ACTION_SCALE_RAD
    kp_s, _ = t.gains("stiff")
    assert (kp_s >= kp).all()


def test_bad_names_and_gain_sets_are_refused():
    t = robot_table()
    with pytest.raises(KeyError, match="left_tail_joint"):
        t.index_of(["left_knee_joint", "left_tail_joint"])
    with pytest.raises(KeyError, match="unknown gain set"):
        t.gains("nope")
    q = t.clamp(np.full(NUM_JOINTS, 10.0))
    assert np.allclose(q, t.upper)


def test_each_test_run_claims_a_ros_domain_no_other_run_holds():
    """A claimed domain is locked: a second claimer starting at the same domain gets another one, and the
    first is free again once released (two concurrent test runs cannot collide)."""
    from tests.domain import claim_free_domain

    a, fa = claim_free_domain(start=37)
    try:
        b, fb = claim_free_domain(start=a - 10)
        assert b != a
        fb.close()
    finally:
        fa.close()
    c, fc = claim_free_domain(start=a - 10)
    fc.close()
    assert c == a
