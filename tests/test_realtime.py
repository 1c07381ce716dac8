"""The main job in wall-clock time (issue 15): the control path a robot would run.

* a realtime walk of the main job completes with no fall and **zero** stale-target holds while tracking, its
  tracking error close to the lockstep run of the same request;
* an error inside a node's callback ends the trial as failed, naming the node and the error, and the main
  job still writes its summary (the negative-frame OverflowError of an earlier realtime run, injected);
* SIGTERM to the main job stops its five nodes and still writes the summary;
* no feedback / status field can be filled from an out-of-range value (unit level).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from styleg1_ros.params import ros_params

REPO = Path(__file__).resolve().parents[1]


def _demo_args(out: Path, *extra: str):
    from styleg1_bringup.demo import parse_args

    return parse_args(["--no-video", "--duration", "4", "--out", str(out), *extra])


def _tracking_window(bag) -> tuple[int, int]:
    """Receive times (ns) of the first and last TRACKING status: the bridge's clock restarts at each reset,
    so the states of the idle time before the trial's reset carry stamps of the same range as the trial's."""
    st = bag["/tracker/status"]
    tracking = st["mode"] == 1
    assert tracking.any(), "the tracker never reported TRACKING"
    return int(st.t_ns[tracking].min()), int(st.t_ns[tracking].max())


@pytest.mark.ros
def test_realtime_walk_has_no_fall_and_no_stale_hold(tmp_path):
    from styleg1_bringup.bag import read_bag
    from styleg1_bringup.demo import run

    rt = run(_demo_args(tmp_path / "rt", "--realtime"))
    assert rt["success"], (rt["reason"], rt["stages"])
    bag = read_bag(tmp_path / "rt" / "bag")
    t0, t1 = _tracking_window(bag)
    state, st = bag["/g1/state"], bag["/tracker/status"]
    # the trial's states: the reset epoch the trial ran in (RobotState.reset_count) and the stamps of its TRACKING
    # statuses. Not receive times: the recorder can take a burst of states late, and then states published before
    # the trial's reset (idle hold, where a short hold is no fault) carry receive times inside the trial (seen once
    # in CI: 10 pre-reset hold states counted as the trial's)
    rc = np.asarray(state["reset_count"], dtype=np.int64)
    tracking = st["mode"] == 1
    s_lo, s_hi = float(st.stamp[tracking].min()), float(st.stamp[tracking].max())
    inside = (rc == rc.max()) & (state.stamp >= s_lo - 1e-6) & (state.stamp <= s_hi + 1e-6)
    # the bridge holds before the first command and after the last (nobody commands then); while the
    # tracker runs, a hold means the control path missed 3 periods
    assert inside.sum() >= 0.9 * (t1 - t0) * 1e-9 / 0.02, (int(inside.sum()), t0, t1)
    status = state["status"][inside]
    texts = set(np.asarray(state["status_text"], dtype=object)[inside][status != 0])
    assert (status == 0).all(), f"{int((status == 1).sum())} stale-hold / {int((status >= 2).sum())} fall states: {texts}"
    ticks = rt["bridge"]["ticks"]
    lat = rt["tracker_latency"]
    assert rt["bridge"]["state_to_command"]["n"] > 100 and lat["compute"]["n"] > 100

    ls = run(_demo_args(tmp_path / "ls"))
    assert ls["success"], (ls["reason"], ls["stages"])
    ratio = rt["tracking_error"] / ls["tracking_error"]
    print(f"\nrealtime vs lockstep tracking error {rt['tracking_error']:.4f} / {ls['tracking_error']:.4f} "
          f"(x{ratio:.3f}); PD period error p99 {ticks['p99_ms']:.2f} ms, missed {ticks['missed']}/{ticks['ticks']}, "
          f"bridge CPU {rt['bridge']['cpu_share']:.2f}; state->command p99 "
          f"{rt['bridge']['state_to_command']['p99_ms']:.2f} ms; tracker compute p99 {lat['compute']['p99_ms']:.2f} ms")
    # realtime is not deterministic (latency, scheduling), but the same request must be tracked about as well
    assert 0.75 <= ratio <= 1.25, ratio


@pytest.mark.ros
def test_an_error_in_a_node_callback_fails_the_trial_and_the_summary_is_written(tmp_path):
    from styleg1_bringup.demo import run

    args = _demo_args(tmp_path / "fault", "--realtime", "--track-timeout", "120")
    args.node_args = {"tracker_node": ros_params(fault_at_tick=25)}
    t = time.monotonic()
    s = run(args)
    assert time.monotonic() - t < 180
    summary = json.loads((tmp_path / "fault" / "summary.json").read_text())
    assert summary["success"] is False and s["success"] is False
    assert "tracker_node error in on_state" in summary["reason"], summary["reason"]
    assert "OverflowError" in summary["reason"]
    assert summary["stages"]["track"].startswith("FAILED"), summary["stages"]
    # every node was still stopped cleanly (SIGINT -> exit 0), none left behind
    assert set(summary["exit_codes"]) == {"trial_recorder", "g1_sim_bridge", "style_gen_node", "retarget_node",
                                          "tracker_node"}
    assert all(c == 0 for c in summary["exit_codes"].values()), summary["exit_codes"]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie waiting for its parent counts as gone
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.ros
def test_sigterm_stops_the_main_job_its_nodes_and_writes_the_summary(tmp_path):
    out = tmp_path / "term"
    p = subprocess.Popen([sys.executable, "-m", "styleg1_bringup.demo", "--no-video", "--realtime", "--duration", "6",
                          "--out", str(out)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        for line in p.stdout:
            if line.startswith("[demo] retarget:") or time.monotonic() > deadline:
                break
        time.sleep(1.0)  # inside the tracking stage
        p.send_signal(signal.SIGTERM)
        rest, _ = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    # handled (not killed by the signal): the summary is written and the exit code says the trial did not succeed
    assert p.returncode == 1, rest[-2000:]
    assert "[demo] trial FAILED" in rest and "exit code 1" in rest, rest[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is False
    assert "stopped by SIGTERM" in summary["reason"], summary["reason"]
    pids = []
    for log in (out / "logs").glob("*.log"):
        for line in log.read_text().splitlines():
            if line.startswith("STYLEG1_READY") and "pid=" in line:
                pids.append(int(line.split("pid=")[1].split()[0]))
    assert len(pids) == 5, pids
    time.sleep(0.5)
    assert not [q for q in pids if _alive(q)], "nodes left running after SIGTERM"


def test_feedback_and_frames_are_clipped_to_valid_values():
    from tracker_node.controller import TrackingController
    from tracker_node.node import TrackerNode, Trial
    from g1_robot import NUM_JOINTS, robot_table
    from g1_robot.reference import G1Reference

    T = 50
    q = np.tile(robot_table().default_pose, (T, 1))
    ref = G1Reference(
        fps=50.0, root_position=np.tile([0.0, 0.0, 0.78], (T, 1)),
        root_orientation=np.tile([0.0, 0.0, 0.0, 1.0], (T, 1)), joint_positions=q,
        joint_velocities=np.zeros((T, NUM_JOINTS)), root_linear_velocity_b=np.zeros((T, 3)),
        root_angular_velocity_b=np.zeros((T, 3)), foot_contacts=np.ones((T, 2)),
        end_effector_positions=np.zeros((T, 1, 3)), reference_id="stand").checked()
    c = TrackingController(None)
    c.start(ref, t0=5.0)
    # a state stamped before the start (the pre-reset clock of a best-effort sample): frame 0, not -k
    res = c.step(4.0, np.array([1.0, 0, 0, 0]), np.zeros(3), q[0], np.zeros(NUM_JOINTS))
    assert res.frame == 0 and res.progress == 0.0
    tr = Trial(ref, 0)
    tr.frame, tr.progress, tr.error = -7, float("nan"), float("inf")
    fb = TrackerNode._feedback(tr)
    assert (fb.frame, fb.progress, fb.tracking_error) == (0, 0.0, -1.0)
    tr.frame, tr.progress, tr.error = 10 ** 9, 3.0, 0.25
    fb = TrackerNode._feedback(tr)
    assert (fb.frame, fb.progress) == (T - 1, 1.0) and fb.tracking_error == pytest.approx(0.25)
