"""The bridge over real DDS between separate processes: standing trials, bad input, killed nodes, bags."""
from __future__ import annotations

import signal
import sys
import time

import numpy as np
import pytest

from g1_robot import DEFAULT_ROOT_HEIGHT, JOINT_NAMES, NUM_JOINTS
from styleg1_bringup.bag import read_bag
from styleg1_bringup.graph import Graph, python_module
from styleg1_ros.params import ros_params
from styleg1_ros.interfaces import BRIDGE_TOPICS, TOPICS
from styleg1_bringup.recorder import MATCHED_LINE
from styleg1_bringup.trial import run_stand_trial
from styleg1_bringup.client import GraphClient as Client

pytestmark = pytest.mark.ros


def unique_stamps(data) -> np.ndarray:
    return np.unique(np.round(data.stamp, 6))


def test_lockstep_stand_trial_10s(tmp_path):
    res = run_stand_trial(tmp_path / "run", mode="lockstep", duration=10.0)
    assert res.success, res.reason
    assert all(code == 0 for code in res.exit_codes.values()), res.exit_codes
    bag = read_bag(tmp_path / "run" / "bag")
    # every bridge topic: one message per 20 ms control period of simulated time, 0 .. 10 s
    for topic in BRIDGE_TOPICS:
        stamps = unique_stamps(bag[topic])
        assert stamps[0] == 0.0 and stamps[-1] == pytest.approx(10.0), topic
        assert np.allclose(np.diff(stamps), 0.02, atol=1e-6), topic
        assert stamps.size == 501, topic
    assert len(bag["/g1/joint_targets"]) == 500
    state = bag["/g1/state"]
    assert (state["status"] == 0).all(), set(state["status_text"])
    assert state["joint_positions"].shape[1] == NUM_JOINTS
    z = bag["/g1/ground_truth"]["pose.pose.position.z"]
    assert np.abs(z - DEFAULT_ROOT_HEIGHT).max() < 0.05
    assert np.abs(z - z[0]).max() < 0.05
    contacts = bag["/g1/contacts"]
    assert contacts["left"].all() and contacts["right"].all()
    imu = bag["/g1/imu"]
    settled = imu.stamp > 0.5  # (the state at t=0 is re-announced until the commander starts)
    assert imu["linear_acceleration.z"][settled].mean() == pytest.approx(9.81, abs=0.1)
    print(f"\nlockstep: 10 s simulated in {res.bridge_stats['wall_s']:.2f} s wall "
          f"(bridge CPU share {res.bridge_stats['cpu_share']:.2f}); base z {z.min():.3f}..{z.max():.3f} m")


def test_realtime_stand_trial_5s(tmp_path):
    res = run_stand_trial(tmp_path / "run", mode="realtime", duration=5.0)
    assert res.success, res.reason
    bag = read_bag(tmp_path / "run" / "bag")
    state = bag["/g1/state"]
    stamps = state.stamp
    # 50 Hz in simulated time (the reliable ground truth has every sample; /g1/state is a best-effort control
    # stream in realtime, so the recorder may miss one now and then, but never gets one out of the period grid)
    assert np.allclose(np.diff(bag["/g1/ground_truth"].stamp), 0.02, atol=1e-6)
    steps = np.diff(stamps) / 0.02
    assert np.allclose(steps, np.round(steps), atol=1e-4) and (steps >= 1 - 1e-4).all()
    lost = int(np.round(steps).sum() - steps.size)
    assert lost <= 0.01 * steps.size, f"{lost} of {steps.size} states lost by the recorder"
    wall = (state.t_ns - state.t_ns[0]) * 1e-9
    slope = np.polyfit(wall, stamps - stamps[0], 1)[0]
    assert slope == pytest.approx(1.0, abs=0.05)
    # Before the commander's first target the bridge holds its initial pose (and says so); from shortly
    # after the commander started until the trial's end every state answers a target and is OK. The
    # commander is stopped first at the end, so the bridge holds again afterwards.
    start, end = res.command_start_sim_s, res.command_start_sim_s + 5.0
    assert set(state["status"].tolist()) <= {0, 1}, set(state["status_text"])
    window = (stamps >= start + 0.5) & (stamps <= end)
    assert window.sum() >= 0.9 * 4.5 * 50
    assert (state["last_target_sequence"][window] > 0).all()
    # The commander is a Python timer in a separate process on 2 shared cores, not a real-time task: a
    # scheduling stall longer than 3 periods (60 ms) does happen now and then (seen once in CI: 61 ms), and the
    # bridge must then hold with damping and resume. Allowed: a few such holds, each short and each followed by
    # "targets resumed"; not allowed: a stream that breaks down or a watchdog that never lets go.
    held = state["status"][window] != 0
    text = np.asarray(state["status_text"], dtype=object)[window]
    texts = set(text[held])
    assert all(t.startswith("no joint targets") for t in texts), texts
    assert held.mean() <= 0.02, (int(held.sum()), int(window.sum()), texts)
    episodes = np.flatnonzero(np.diff(np.r_[0, held.astype(int), 0]) == 1)
    ends = np.flatnonzero(np.diff(np.r_[0, held.astype(int), 0]) == -1)
    assert ((ends - episodes) <= 3).all(), list(zip(episodes, ends))  # each hold over within 3 periods
    if held.any():
        assert "targets resumed" in set(text), set(text)
    z = bag["/g1/ground_truth"]["pose.pose.position.z"]
    assert np.abs(z - DEFAULT_ROOT_HEIGHT).max() < 0.05
    assert end - 0.1 <= stamps[-1]
    n_targets = len(bag["/g1/joint_targets"])
    assert n_targets >= 0.9 * 5.0 * 50, n_targets  # ~50 Hz commands for 5 s
    ticks = res.bridge_stats["ticks"]
    assert ticks["ticks"] >= 4500
    print(f"\nrealtime: sim/wall slope {slope:.4f}, tick lateness p50 {ticks['p50_ms']:.3f} ms, p99 "
          f"{ticks['p99_ms']:.3f} ms, missed {ticks['missed']}/{ticks['ticks']}, cpu {res.bridge_stats['cpu_share']:.2f}, "
          f"watchdog holds in the window {int(held.sum())}/{int(window.sum())} states")


def test_killing_the_bridge_mid_trial_leaves_a_readable_bag(tmp_path):
    res = run_stand_trial(tmp_path / "run", mode="lockstep", duration=10.0, kill_bridge_at=3.0)
    assert not res.success
    assert "killed" in res.reason
    assert res.exit_codes["g1_sim_bridge"] == -signal.SIGKILL
    assert res.exit_codes["trial_recorder"] == 0
    bag = read_bag(tmp_path / "run" / "bag")
    stamps = unique_stamps(bag["/g1/state"])
    assert 3.0 <= stamps[-1] < 10.0
    assert np.allclose(np.diff(stamps), 0.02, atol=1e-6)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_killed_recorder_leaves_a_bag_that_repairs(tmp_path, storage):
    from styleg1_bringup.bag import bag_storage

    out = tmp_path / "bag"
    with Graph(tmp_path / "logs") as g:
        g.start(python_module("trial_recorder", "styleg1_bringup.recorder", "--out", out, "--topics", *BRIDGE_TOPICS,
                              "--wait-publishers", *BRIDGE_TOPICS, "--mode", "realtime", "--storage", storage))
        g.start(python_module("g1_sim_bridge", "g1_sim_bridge.node", *ros_params(mode="realtime")))
        assert g.nodes["trial_recorder"].wait_for(MATCHED_LINE, 30)
        time.sleep(2.5)
        g.kill("trial_recorder")
    assert not (out / "metadata.yaml").exists() and bag_storage(out) == storage
    bag = read_bag(out)  # repairs
    assert (out / "metadata.yaml").exists() and bag_storage(out) == storage
    n = len(bag["/g1/ground_truth"])
    # the recorder commits every 0.5 s (its --flush-period), and the 2.5 s ran after the first message had
    # arrived: at most the last flush interval (+ 0.5 s of scheduling slack) may be lost
    assert n >= 50 * (2.5 - 0.5 - 0.5), n
    assert np.allclose(np.diff(bag["/g1/ground_truth"].stamp), 0.02, atol=1e-6)


def commanding_client():
    """A test client that records /g1/state and publishes /g1/joint_targets, once the bridge is matched."""
    from style_msgs.msg import JointTargets, RobotState

    c = Client()
    c.states = []
    c.node.create_subscription(RobotState, "/g1/state", c.states.append, TOPICS["/g1/state"].qos())
    pub = c.node.create_publisher(JointTargets, "/g1/joint_targets", TOPICS["/g1/joint_targets"].qos())
    if not c.wait_until(lambda: len(c.states) > 0 and pub.get_subscription_count() > 0, 20):
        c.close()
        raise AssertionError("the bridge's state / target topics never matched")
    return c, pub


@pytest.fixture()
def bridge_graph(tmp_path):
    with Graph(tmp_path / "logs") as g:
        g.start(python_module("g1_sim_bridge", "g1_sim_bridge.node", *ros_params(mode="lockstep")))
        yield g


def test_bad_input_is_refused_and_the_bridge_keeps_serving(bridge_graph):
    from geometry_msgs.msg import Vector3
    from style_msgs.msg import JointTargets, RobotState
    from style_msgs.srv import Perturb, ResetSim

    c, pub = commanding_client()
    try:

        bad = [
            JointTargets(sequence=1, positions=[0.0] * 12),
            JointTargets(sequence=2, positions=[float("nan")] * NUM_JOINTS),
            JointTargets(sequence=3, joint_names=["left_tail_joint"], positions=[0.1]),
        ]
        for m in bad:
            pub.publish(m)
        log = bridge_graph.nodes["g1_sim_bridge"]
        for seq, text in ((1, "12 entries, expected 29"), (2, "NaN"), (3, "unknown G1 joint names")):
            assert log.wait_for(f"[ERROR]", 10)
            assert c.wait_until(lambda: any(f"seq {seq}" in l and text in l for l in log.lines), 10), log.tail()

        req = ResetSim.Request(mode=ResetSim.Request.MODE_POSE)
        req.root_pose.position.z = 0.8
        req.root_pose.orientation.w = 1.0
        req.joint_positions = [3.5] * NUM_JOINTS
        res = c.call(ResetSim, "/g1/reset", req)
        assert not res.success and "outside its limits" in res.message
        req.joint_positions = [0.0] * NUM_JOINTS
        req.root_pose.position.z = float("nan")
        res = c.call(ResetSim, "/g1/reset", req)
        assert not res.success and "NaN" in res.message
        req = ResetSim.Request(mode=ResetSim.Request.MODE_REFERENCE_FRAME, frame=5)
        res = c.call(ResetSim, "/g1/reset", req)
        assert not res.success and "no frames" in res.message
        res = c.call(Perturb, "/g1/perturb", Perturb.Request(body="tail", force=Vector3(x=1.0), duration_s=0.1))
        assert not res.success and "unknown body" in res.message

        # still alive and serving: a valid command advances the simulation by one period
        assert log.alive
        steps_before = max(s.sim_step for s in c.states)
        pub.publish(JointTargets(sequence=10, joint_names=list(JOINT_NAMES), positions=[0.0] * NUM_JOINTS))
        assert c.wait_until(lambda: any(s.last_target_sequence == 10 for s in c.states), 10)
        assert max(s.sim_step for s in c.states) == steps_before + 20
        res = c.call(ResetSim, "/g1/reset", ResetSim.Request(mode=ResetSim.Request.MODE_DEFAULT, randomize=True, seed=3))
        assert res.success, res.message
    finally:
        c.close()


def test_lockstep_steps_only_on_the_answer_to_the_latest_state(bridge_graph):
    """A command stamped with an older state's time (a controller's stale-state hold while the latest state
    was still in flight) sets the targets but does not advance the clock: DDS delays cannot change a
    lockstep trial."""
    from style_msgs.msg import JointTargets, RobotState

    c, pub = commanding_client()
    try:

        def send(seq: int, stamp) -> None:
            m = JointTargets(sequence=seq, joint_names=list(JOINT_NAMES), positions=[0.0] * NUM_JOINTS)
            m.header.stamp = stamp
            pub.publish(m)

        send(9, c.states[-1].header.stamp)  # at t = 0 (a zero stamp reads as unstamped): one period
        assert c.wait_until(lambda: any(s.last_target_sequence == 9 for s in c.states), 10)
        first = max(c.states, key=lambda s: s.sim_step)
        send(1, first.header.stamp)  # answers the latest state: one period
        assert c.wait_until(lambda: any(s.last_target_sequence == 1 for s in c.states), 10)
        after1 = max(s.sim_step for s in c.states)
        assert after1 == first.sim_step + 20
        send(2, first.header.stamp)  # answers the state before: targets only, no step, no new state
        c.wait_until(lambda: False, 1.0)
        assert max(s.sim_step for s in c.states) == after1
        latest = max(c.states, key=lambda s: s.sim_step)
        send(3, latest.header.stamp)  # answers the latest again: steps, and the state echoes sequence 3
        assert c.wait_until(lambda: any(s.last_target_sequence == 3 for s in c.states), 10)
        assert max(s.sim_step for s in c.states) == after1 + 20
    finally:
        c.close()
