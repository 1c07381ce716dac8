"""The hardware bridge's safety state machine (g1_hw_bridge.safety), against the faults issue 17 lists."""
from __future__ import annotations

import numpy as np
import pytest

from g1_hw_bridge.safety import Phase, SafetyConfig, SafetyStateMachine
from g1_robot import JOINT_NAMES, NUM_JOINTS, UNITREE_MOTOR_INDEX, UNITREE_MOTOR_SLOTS, robot_table

UP = np.array([1.0, 0.0, 0.0, 0.0])
DT = 0.002


def _standing(sm: SafetyStateMachine, t: float, q=None) -> None:
    sm.on_state(t, robot_table().default_pose if q is None else q, np.zeros(NUM_JOINTS), np.zeros(NUM_JOINTS), UP)


def _to_policy(sm: SafetyStateMachine) -> float:
    t = 0.0
    _standing(sm, t, np.zeros(NUM_JOINTS))
    assert sm.request(Phase.STAND_UP, t)[0]
    while sm.phase == Phase.STAND_UP:
        t += DT
        _standing(sm, t)
        sm.command(t)
    assert sm.phase == Phase.HOLD and sm.request(Phase.POLICY, t)[0]
    return t


def test_unitree_motor_order_is_the_robot_tables():
    assert UNITREE_MOTOR_SLOTS == 35 and sorted(UNITREE_MOTOR_INDEX.values()) == list(range(29))
    assert [n for n in JOINT_NAMES if UNITREE_MOTOR_INDEX[n] < 6] == [n for n in JOINT_NAMES if n.startswith("left_")
                                                                       and ("hip" in n or "knee" in n or "ankle" in n)]
    assert {UNITREE_MOTOR_INDEX[n] for n in JOINT_NAMES if n.startswith("waist")} == {12, 13, 14}
    assert {UNITREE_MOTOR_INDEX[n] for n in JOINT_NAMES if n.startswith("right_") and ("shoulder" in n or "elbow" in n
                                                                                      or "wrist" in n)} == set(range(22, 29))


def test_starts_in_damping_and_only_allowed_transitions_are_taken():
    sm = SafetyStateMachine()
    assert sm.phase == Phase.DAMPING  # a (re)started bridge never resumes a policy
    c = sm.command(0.0)
    assert (c.kp == 0).all() and (c.kd == sm.cfg.damping_kd).all()
    ok, msg = sm.request(Phase.POLICY, 0.0)
    assert not ok and "DAMPING -> POLICY is not allowed" in msg
    ok, msg = sm.request(Phase.STAND_UP, 0.0)
    assert not ok and "no lowstate" in msg


def test_stand_up_interpolates_to_the_default_pose_then_holds():
    sm = SafetyStateMachine(SafetyConfig(stand_up_s=1.0))
    q0 = np.zeros(NUM_JOINTS)
    _standing(sm, 0.0, q0)
    assert sm.request(Phase.STAND_UP, 0.0)[0]
    default = robot_table().default_pose
    _standing(sm, 0.5, q0)  # the state keeps coming (a stale one would put it in damping)
    mid = sm.command(0.5)
    np.testing.assert_allclose(mid.q, robot_table().clamp(q0 + 0.5 * (default - q0)), atol=1e-9)  # smoothstep(0.5) = 0.5
    _standing(sm, 1.0, default)
    end = sm.command(1.0)
    np.testing.assert_allclose(end.q, default)
    assert sm.phase == Phase.HOLD and (end.kp > 0).all()


def test_policy_targets_are_sent_clamped_and_bad_ones_never():
    sm = SafetyStateMachine()
    t = _to_policy(sm)
    table = robot_table()
    q = table.default_pose + 0.05
    assert sm.on_targets(t, q, kp=np.full(NUM_JOINTS, 1e4), kd=np.full(NUM_JOINTS, 2.0))
    c = sm.command(t)
    np.testing.assert_allclose(c.q, table.clamp(q))
    assert (c.kp == sm.cfg.max_kp).all()  # gains clamped
    bad = q.copy()
    bad[3] = table.upper[3] + 0.3  # a knee target beyond its limit
    assert not sm.on_targets(t + DT, bad)
    assert sm.phase == Phase.DAMPING and "outside the joint limits" in sm.reason
    c = sm.command(t + DT)
    assert (c.kp == 0).all() and c.q[3] <= table.upper[3]  # the damping command, not the target
    sm2 = SafetyStateMachine()
    t = _to_policy(sm2)
    nan = q.copy()
    nan[0] = np.nan
    assert not sm2.on_targets(t, nan) and sm2.phase == Phase.DAMPING


def test_stale_lowstate_goes_to_damping_after_three_control_periods():
    from g1_robot import CONTROL_PERIOD_S

    sm = SafetyStateMachine()
    assert sm.cfg.stale_s == pytest.approx(3 * CONTROL_PERIOD_S)  # the rule is stated in time: 60 ms
    t = _to_policy(sm)
    sm.on_targets(t, robot_table().default_pose)
    sm.command(t + 3 * CONTROL_PERIOD_S)  # 3 control periods old: still fine
    assert sm.phase == Phase.POLICY
    sm.command(t + 3 * CONTROL_PERIOD_S + 1e-4)
    assert sm.phase == Phase.DAMPING and "stale" in sm.reason


@pytest.mark.parametrize("kind", ["tilt", "torque", "nan"])
def test_state_faults_go_to_damping(kind):
    sm = SafetyStateMachine()
    t = _to_policy(sm)
    q, tau, quat = robot_table().default_pose.copy(), np.zeros(NUM_JOINTS), UP.copy()
    if kind == "tilt":
        a = 0.9  # rad about x, beyond the 0.8 bound
        quat = np.array([np.cos(a / 2), np.sin(a / 2), 0.0, 0.0])
    elif kind == "torque":
        tau[3] = 1.2 * robot_table().effort_limit[3]
    else:
        q[5] = np.nan
    sm.on_state(t + DT, q, np.zeros(NUM_JOINTS), tau, quat)
    assert sm.phase == Phase.DAMPING, kind
    assert {"tilt": "tilt", "torque": "torque", "nan": "non-finite"}[kind] in sm.reason


def test_a_silent_policy_falls_back_to_hold():
    sm = SafetyStateMachine()
    t = _to_policy(sm)
    sm.on_targets(t, robot_table().default_pose)
    _standing(sm, t + 0.15)
    sm.command(t + 0.15)
    assert sm.phase == Phase.HOLD and "silent" in sm.reason
