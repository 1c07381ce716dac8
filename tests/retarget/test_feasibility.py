"""The infeasibility filter: each check fires with a reason on a reference made to fail it, and passes a clean walk."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from g1_robot import JOINT_INDEX, robot_table
from retarget_node.feasibility import FeasibilityChecker, FilterConfig, _hull, distance_outside

WALK = "dataset-2_walk_normal_001"


@pytest.fixture(scope="module")
def checker():
    return FeasibilityChecker()


@pytest.fixture()
def walk(retargeted):
    return copy.deepcopy(retargeted(WALK))


def test_clean_walk_is_feasible(walk, checker):
    res = checker.check(walk)
    assert res.feasible, res.reasons
    assert res.reasons == [] and res.codes == []
    assert res.joint_limit_violations == 0
    assert 0 < res.max_joint_speed_ratio < 1.0
    assert res.self_collision_frames == 0
    assert res.max_foot_penetration_m < 0.01
    assert res.max_unbalanced_duration_s < 0.5


def test_too_fast_motion_is_rejected_for_joint_speed(walk, checker):
    walk.joint_velocities = walk.joint_velocities * 5.0  # the same poses played 5x faster
    res = checker.check(walk)
    assert not res.feasible and "joint_speed" in res.codes
    assert any("motor velocity limit" in r for r in res.reasons)
    assert res.max_joint_speed_ratio > 1.0 and res.max_joint_speed_joint.endswith("_joint")


def test_arms_through_the_body_are_rejected_for_self_collision(walk, checker):
    q = walk.joint_positions
    # shoulder roll far inward, elbow straight: the hands pass through the pelvis and thighs
    q[:, JOINT_INDEX["left_shoulder_roll_joint"]] = robot_table().lower[JOINT_INDEX["left_shoulder_roll_joint"]]
    q[:, JOINT_INDEX["right_shoulder_roll_joint"]] = robot_table().upper[JOINT_INDEX["right_shoulder_roll_joint"]]
    q[:, JOINT_INDEX["left_elbow_joint"]] = 0.0
    q[:, JOINT_INDEX["right_elbow_joint"]] = 0.0
    res = checker.check(walk)
    assert not res.feasible and "self_collision" in res.codes
    assert res.self_collision_frames > 10
    assert res.collision_pairs


def test_floating_robot_is_rejected_for_balance(walk, checker):
    walk.root_position = walk.root_position + np.array([0.0, 0.0, 0.3])  # feet never on the floor
    res = checker.check(walk)
    assert not res.feasible and "balance" in res.codes
    assert res.max_unbalanced_duration_s == pytest.approx(walk.num_frames / walk.fps)


def test_sunk_robot_is_rejected_for_foot_penetration(walk, checker):
    walk.root_position = walk.root_position - np.array([0.0, 0.0, 0.03])
    res = checker.check(walk)
    assert "foot_penetration" in res.codes
    assert res.max_foot_penetration_m == pytest.approx(0.03, abs=0.003)


def test_large_ik_residual_is_rejected(walk, checker):
    walk.extras["ik_residual"] = walk.extras["ik_residual"].copy()
    walk.extras["ik_residual"][10, 1] = 0.2  # left foot 20 cm off its target
    res = checker.check(walk)
    assert "ik_residual" in res.codes and "left_foot" in " ".join(res.reasons)


def test_limit_violations_are_reported(walk, checker):
    walk.info = dict(walk.info, joint_limit_violations=3)
    res = checker.check(walk)
    assert "joint_limits" in res.codes


def test_thresholds_are_configurable(walk):
    strict = FeasibilityChecker(FilterConfig(max_speed_ratio=0.01))
    assert "joint_speed" in strict.check(walk).codes


def test_support_polygon_geometry():
    sq = _hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], dtype=float))
    assert len(sq) == 4
    assert distance_outside(sq, np.array([0.5, 0.5])) == 0.0
    assert distance_outside(sq, np.array([2.0, 0.5])) == pytest.approx(1.0)
    assert distance_outside(np.zeros((0, 2)), np.array([0.0, 0.0])) == np.inf
