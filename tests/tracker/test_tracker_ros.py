"""tracker_node and the bridge as separate processes over DDS (lockstep): a full trial, stale state, bad goals."""
from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from styleg1_bringup.client import GraphClient
from styleg1_common.paths import DEPLOYED_TRACKER_POLICY
from styleg1_bringup.graph import Graph, python_module
from styleg1_ros.params import ros_params
from training.tracker.synthetic import synthetic_reference

pytestmark = pytest.mark.ros


class ActionClient(GraphClient):
    """The graph client plus the raw goal handle (the tests look at acceptance and at aborted results)."""

    def __init__(self):
        from rclpy.action import ActionClient as RclActionClient
        from style_msgs.action import TrackReference
        from style_msgs.msg import TrackingStatus

        from styleg1_ros.interfaces import TOPICS

        super().__init__("test_tracker_client")
        self.TrackReference = TrackReference
        self.client = RclActionClient(self.node, TrackReference, "/tracker/track")
        self.status: list[tuple[float, object]] = []
        self.node.create_subscription(TrackingStatus, "/tracker/status",
                                      lambda m: self.status.append((time.monotonic(), m)), TOPICS["/tracker/status"].qos())

    def track(self, ref_msg, timeout=120.0, reset=True):
        assert self.client.wait_for_server(timeout_sec=30.0)
        goal = self.TrackReference.Goal(reference=ref_msg, start_frame=0, reset_to_start=reset)
        handle = None
        for _ in range(3):  # a goal sent while DDS discovery is still settling can go unanswered: resend
            fut = self.client.send_goal_async(goal)
            end = time.monotonic() + 10
            while not fut.done() and time.monotonic() < end:
                time.sleep(0.02)
            if fut.done():
                handle = fut.result()
                break
        assert handle is not None, "the tracker never answered the goal"
        assert handle.accepted
        rfut = handle.get_result_async()
        end = time.monotonic() + timeout
        while not rfut.done() and time.monotonic() < end:
            time.sleep(0.05)
        assert rfut.done(), "no result"
        return rfut.result().result


@pytest.fixture()
def graph(tmp_path):
    with Graph(tmp_path / "logs") as g:
        g.start(python_module("g1_sim_bridge", "g1_sim_bridge.node", *ros_params(mode="lockstep")))
        g.start(python_module("tracker_node", "tracker_node.node", *ros_params(controller="pd")))
        yield g


def test_pd_playback_trial_over_dds_completes(graph):
    from styleg1_ros.messages import reference_to_msg

    ref = synthetic_reference(4.0)
    c = ActionClient()
    try:
        res = c.track(reference_to_msg(ref))
    finally:
        c.close()
    assert res.success, res.reason
    assert res.reason == "completed"
    assert res.frames_tracked == pytest.approx(4.0 * 50, abs=2)
    assert res.duration_s == pytest.approx(4.0, abs=0.05)
    assert res.tracking_error < 0.02
    print(f"\nPD playback of a 4 s synthetic reference: mean normalised joint error {res.tracking_error:.4f}")


def test_stale_state_triggers_a_damped_hold_within_three_periods(graph):
    from style_msgs.msg import TrackingStatus

    from styleg1_ros.messages import reference_to_msg

    ref = synthetic_reference(8.0)
    c = ActionClient()
    bridge = graph.nodes["g1_sim_bridge"].proc.pid
    result = {}
    try:
        th = threading.Thread(target=lambda: result.update(r=c.track(reference_to_msg(ref))), daemon=True)
        th.start()
        end = time.monotonic() + 30
        while not any(m.mode == TrackingStatus.MODE_TRACKING and m.frame > 30 for _, m in c.status):
            assert time.monotonic() < end, "tracking never started"
            time.sleep(0.01)
        os.kill(bridge, signal.SIGSTOP)
        t_stop = time.monotonic()
        end = time.monotonic() + 2.0
        holds = []
        while not holds and time.monotonic() < end:
            time.sleep(0.01)
            holds = [(t, m) for t, m in c.status if t >= t_stop and m.mode == TrackingStatus.MODE_HOLD]
        time.sleep(0.3)
        os.kill(bridge, signal.SIGCONT)
        th.join(60)
    finally:
        os.kill(bridge, signal.SIGCONT)
        c.close()
    assert holds, "no hold reported within 2 s of the state stopping"
    # the node reports how long the state had been silent when it sent the hold
    silent_ms = float(holds[0][1].message.split("(")[1].split(" ms")[0])
    t_last = max(t for t, m in c.status if t < t_stop and m.mode == TrackingStatus.MODE_TRACKING)
    print(f"\nstale state -> hold after {silent_ms:.0f} ms of silence (3 periods = 60 ms, watchdog every 20 ms); "
          f"seen by the client {1e3 * (holds[0][0] - t_stop):.0f} ms after SIGSTOP")
    # invariants, not wall-clock windows: the hold comes only once the state has been silent for more than
    # --stale-periods x --control-period (3 x 20 ms), and the silence it reports cannot exceed the time from
    # the last state the client saw answered to the moment the client saw the hold (+ 5 ms for DDS ordering)
    assert silent_ms > 3 * 20.0 - 0.5  # (the message gives whole milliseconds: 60.3 ms reads "60")
    assert silent_ms <= 1e3 * (holds[0][0] - t_last) + 5.0, (silent_ms, 1e3 * (holds[0][0] - t_last))
    log = graph.nodes["tracker_node"]
    assert any("holding with damping" in line for line in log.lines)
    # the state came back within the abort window, so the trial went on to the end
    assert result["r"].success, result["r"].reason


def test_bad_goals_are_refused(graph):
    from styleg1_ros.messages import reference_to_msg

    c = ActionClient()
    try:
        bad = reference_to_msg(synthetic_reference(1.0))
        bad.joint_positions = bad.joint_positions[:-5]
        res = c.track(bad, reset=False)
        assert not res.success and "joint_positions" in res.reason
        bad = reference_to_msg(synthetic_reference(1.0))
        bad.root_position = [float("nan")] * len(bad.root_position)
        res = c.track(bad, reset=False)
        assert not res.success and "NaN" in res.reason
        bad.num_frames = 1
        res = c.track(bad, reset=False)
        assert not res.success and "frame" in res.reason
        # still serving
        res = c.track(reference_to_msg(synthetic_reference(1.0)))
        assert res.success, res.reason
    finally:
        c.close()


# (test-split clip, tracking-error bound): a walk, and a non-walking held-out reference (issue 16: the deployed
# generalist executes a gesture with stance to its end; offline, 2 rollouts each with pushes, it completed every
# bow / guide / byebye clip of the test split and 12 of 14 raise-up-both-hands rollouts, 6 of 14 wave-both-hands)
# (measured over DDS: walk 0.031, bow 0.025; a robot standing still scores ~0.043 on a walk)
HELD_OUT = [("dataset-2_walk_exhausted_001", 0.036), ("dataset-1_bow_angry_001", 0.036)]


@pytest.mark.parametrize("key, max_error", HELD_OUT)
def test_shipped_policy_executes_a_held_out_real_reference_over_dds(tmp_path, shared_data, key, max_error):
    """Bridge (lockstep, 1 kHz PD) and tracker (the shipped policy) as separate processes: a test-split clip,
    retargeted here, runs to its end without a fall."""
    import json

    from retarget_node.core import retarget
    from retarget_node.human_input import load_bvh_rep103
    from styleg1_ros.messages import reference_to_msg

    assert json.loads(open("models/eval/split.json").read())["splits"]["test"].count(key) == 1
    bvh = next((shared_data / "bandai_namco_motion" / "dataset").rglob(f"{key}.bvh"))
    joints, fps = load_bvh_rep103(bvh)
    g1 = retarget(joints, fps, reference_id=f"ref-{key}")
    assert g1.feasibility.feasible, g1.feasibility.reasons
    ref = g1.checked()
    with Graph(tmp_path / "logs") as g:
        g.start(python_module("g1_sim_bridge", "g1_sim_bridge.node", *ros_params(mode="lockstep")))
        g.start(python_module("tracker_node", "tracker_node.node", *ros_params(controller="policy")))
        c = ActionClient()
        try:
            res = c.track(reference_to_msg(ref), timeout=300)
        finally:
            c.close()
    assert res.success, res.reason
    assert res.reason == "completed"
    assert res.duration_s == pytest.approx(ref.duration, abs=0.05)
    # "did not fall" is not enough: a policy that stands still completes too (its mean normalised joint error on
    # a walk is ~0.043; the shipped policy's on held-out walks 0.031). The pelvis path is checked from the
    # recorded bag in tests/test_graph_faults.py::test_good_trial_succeeds_and_tracks (a test client's own
    # ground-truth subscription loses the first or last samples of a 5x-real-time lockstep trial now and then,
    # which made a path bound here flaky). Measured here: ~52 % of the reference's displacement, veering ~60 deg.
    print(f"\nshipped policy on held-out {key} ({ref.duration:.1f} s): completed, tracking error {res.tracking_error:.4f}")
    assert res.tracking_error < max_error, res.tracking_error


def test_offline_evaluation_runs_the_trial_as_the_deployed_path_does(tmp_path, shared_data):
    """Every published success rate comes from training.tracker.evaluate (controller and simulator in one
    process). The same reference and policy through the deployed path (tracker_node and a lockstep bridge
    over DDS, no randomisation, no pushes) must give the same trial: same number of control ticks, same
    outcome, same tracking error to a tight tolerance."""
    import json

    from retarget_node.core import retarget
    from retarget_node.human_input import load_bvh_rep103
    from styleg1_ros.messages import reference_to_msg
    from training.tracker import evaluate as TE

    key = "dataset-2_walk_exhausted_001"
    assert json.loads(open("models/eval/split.json").read())["splits"]["test"].count(key) == 1
    bvh = next((shared_data / "bandai_namco_motion" / "dataset").rglob(f"{key}.bvh"))
    joints, fps = load_bvh_rep103(bvh)
    g1 = retarget(joints[:120], fps, reference_id=f"ref-{key}")  # the first 4 s
    ref = g1.checked()
    f = tmp_path / "ref.npz"
    g1.save(f)
    policy = DEPLOYED_TRACKER_POLICY
    TE._init_worker(policy)
    off = TE.rollout(str(f), 0, TE.EvalConfig(push_velocity=0.0, randomize=False))
    with Graph(tmp_path / "logs") as g:
        g.start(python_module("g1_sim_bridge", "g1_sim_bridge.node", *ros_params(mode="lockstep")))
        g.start(python_module("tracker_node", "tracker_node.node", *ros_params(controller="policy", policy=policy)))
        c = ActionClient()
        try:
            dds = c.track(reference_to_msg(ref), timeout=300)
        finally:
            c.close()
    print(f"\noffline: {off}\nDDS lockstep: success {dds.success} ({dds.reason}), ticks {dds.frames_tracked}, "
          f"error {dds.tracking_error:.6f}")
    assert off["success"] == dds.success and off["reason"] == dds.reason
    assert off["ticks"] == dds.frames_tracked
    assert dds.tracking_error == pytest.approx(off["tracking_error"], rel=1e-3, abs=1e-5)
