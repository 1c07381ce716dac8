"""A live style change over DDS (issue 19, item 3): lambda changes twice while the G1 executes one walk.

The main job's graph in lockstep, the bridge paced to a third of the wall clock (``lockstep_speed:=0.33``: a lockstep
trial otherwise runs ~4x faster than a change can be computed and would be over before the first one lands; at
the wall clock's own pace a 2-core machine under load needed ~3.5 s for a change, and two changes with their 1 s
previews and leads did not fit in one 9 s walk). A walk is started at lambda 0.5; at ~1.5 s of robot time bad
changes are refused, then it is changed to lambda 1 and, once the first splice has been passed, to lambda 0 in
another style. The changes are the trial director's (``/trial/change_style``, ``styleg1_bringup.director``, beside
the main job). The trial must complete without a stop, the tracker must end on the second change's reference, the
frames before each splice must be the running reference's, and the largest joint-reference step around each splice
must stay within 1.25x the running reference's own largest frame-to-frame step (measured: 0.66-1.07x over 18 splice
frames of two walks offline, reports/evaluation/live_change.md). Bad change requests (no trial, NaN or out-of-range
values, an unknown style, a splice the tracker has committed to) are refused with a message and the graph keeps
serving. The tracker holds the robot for a stale state only for a state later than 3x the bridge's own pace (its
stale unit in lockstep when that pace is slower than the control period): at most 2 holds in the walk.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

STEP_BOUND = 1.25  # x the running reference's own largest frame-to-frame joint step


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    from styleg1_bringup.demo import MainJob

    out = tmp_path_factory.mktemp("live")
    with MainJob(out, node_args={"g1_sim_bridge": ["-p", "lockstep_speed:=0.33"]}) as j:
        j.start()
        yield j


def change(job, **kw):
    from style_msgs.srv import ChangeStyle

    return job.client.call(ChangeStyle, "/trial/change_style", ChangeStyle.Request(**kw), timeout=60)


def test_a_change_with_no_trial_running_is_refused(job):
    r = change(job, style_intensity=1.0)
    assert not r.success and "no trial is running" in r.message, r.message


def test_lambda_changed_twice_during_one_walk(job):
    from style_msgs.msg import RobotReference, TrackingStatus
    from style_msgs.srv import UpdateReference

    from styleg1_ros.interfaces import TOPICS

    statuses: list[TrackingStatus] = []
    refs: dict[str, RobotReference] = {}
    job.client.node.create_subscription(TrackingStatus, "/tracker/status", statuses.append,
                                        TOPICS["/tracker/status"].qos())
    job.client.node.create_subscription(RobotReference, "/reference", lambda m: refs.__setitem__(m.reference_id, m),
                                        TOPICS["/reference"].qos())
    box: dict = {}
    th = threading.Thread(target=lambda: box.setdefault("o", job.trial("walk", "proud", guidance=0.5, seed=0)))
    th.start()

    def at_frame(f: int, timeout: float = 60.0) -> TrackingStatus:
        assert job.client.wait_until(lambda: any(s.mode == TrackingStatus.MODE_TRACKING and s.frame >= f
                                                 for s in statuses[-5:]), timeout), \
            f"the trial never reached frame {f}: {box.get('o')}"
        return statuses[-1]

    at_frame(45)
    first = statuses[-1].reference_id
    # bad requests while the robot walks: refused for their reason, the trial goes on
    bad = [change(job, style_intensity=math.nan), change(job, style_intensity=99.0), change(job, style_intensity=1.0,
           blend_s=-1.0), change(job, style_intensity=1.0, style="no-such-style")]
    for r, why in zip(bad, ("style_intensity nan", "style_intensity 99", "blend_s -1", "unknown style id")):
        assert not r.success and why in r.message, (why, r.message)
    print("refused while walking:", [r.message for r in bad])
    # a reference the tracker has committed to cannot be replaced: the trial goes on unchanged
    late = job.client.call(UpdateReference, "/tracker/update_reference",
                           UpdateReference.Request(reference=refs[first], splice_frame=2), timeout=30)
    assert not late.success and late.message.startswith("too late"), late.message
    c1 = change(job, style_intensity=1.0)
    assert c1.success, c1.message
    print("change 1:", c1.message, f"({c1.change_time_s:.2f} s)")
    at_frame(c1.splice_frame + 16)
    c2 = change(job, style_intensity=0.0, style="elderly")
    assert c2.success, c2.message
    print("change 2:", c2.message, f"({c2.change_time_s:.2f} s)")
    th.join(timeout=120)
    o = box["o"]
    assert o.success and o.reason == "completed", (o.reason, o.stages)
    # lockstep_speed 0.33: the robot's clock ran at most a third as fast as the wall clock (unpaced: ~4x faster)
    assert o.timings["track_s"] >= 0.9 * 3.0 * o.tracked_s, (o.timings, o.tracked_s)
    assert c1.splice_frame > c1.committed_frame and c2.splice_frame > c2.committed_frame
    assert c2.splice_frame > c1.splice_frame + 15
    # the paced bridge's ~60 ms between states is its pace, not a stall: the tracker holds the robot only for a state
    # later than 3x that pace (with 3 x 20 ms as the stale unit it held ~30 times a walk, each hold a status the
    # director refused a change on; a loaded 2-core machine stalls a state past 180 ms rarely)
    holds = [line for line in job.graph.nodes["tracker_node"].lines if "holding with damping" in line]
    assert len(holds) <= 2, holds[:3]
    tracked = [s.reference_id for s in statuses if s.mode == TrackingStatus.MODE_TRACKING]
    assert tracked[-1] == c2.reference_id and c1.reference_id in tracked, sorted(set(tracked))
    for c, onto in ((c1, first), (c2, c1.reference_id)):
        assert job.client.wait_until(lambda: c.reference_id in refs, 10.0), "spliced reference not on /reference"
        new, old = refs[c.reference_id], refs[onto]
        q_new = np.asarray(new.joint_positions).reshape(-1, 29)
        q_old = np.asarray(old.joint_positions).reshape(-1, 29)
        assert np.array_equal(q_new[:c.splice_frame], q_old[:c.splice_frame])
        assert c.max_splice_step_rad <= STEP_BOUND * c.max_reference_step_rad, (c.max_splice_step_rad,
                                                                                  c.max_reference_step_rad)
        print(f"splice at {c.splice_frame}: step {c.max_splice_step_rad:.3f} rad vs the reference's own "
              f"{c.max_reference_step_rad:.3f} ({c.max_splice_step_rad / c.max_reference_step_rad:.2f}x)")
    # the graph keeps serving after all of it (asked a moment after the trial's end: a request in the same
    # millisecond may be handled before the tracker's final status, and is then refused for the trial's end instead)
    time.sleep(0.5)
    r = change(job, style_intensity=1.0)
    assert not r.success and "no trial is running" in r.message
    o2 = job.trial("walk", "proud", guidance=0.5, seed=1, duration_s=2.0)
    assert o2.success, (o2.reason, o2.stages)
