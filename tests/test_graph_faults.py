"""The main job's five-process graph under faults and load (issue: main job, evaluation, faults).

One graph (recorder, bridge in lockstep, style_gen_node, retarget_node, tracker_node, each its own process,
DDS on loopback) serves the whole module:
  * a good trial (library content and style, generate -> retarget -> track) succeeds;
  * each node in turn is SIGKILLed while its stage runs: the trial ends as failed naming the node, the other
    nodes stay up; the node is restarted alone and the next trial succeeds;
  * malformed requests on every service and on the action are refused with a message, nothing else is
    disturbed (every node alive, the next trial succeeds);
  * 50 generate requests, 4 clients at a time: all answered, none lost, the node's RSS printed and flat;
  * every bag written along the way opens.
The trial uses the shipped generator, library and tracking policy.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

# a short library trial that the shipped models execute to the end (lockstep is deterministic)
GOOD = dict(content="walk", style="proud", guidance=0.5, seed=0, steps=50, duration_s=3.0)


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    from styleg1_bringup.demo import MainJob

    out = tmp_path_factory.mktemp("faults")
    with MainJob(out) as j:
        j.start()
        yield j


def wait_tracking(job, min_frame: int, timeout: float) -> bool:
    """Until a /tracker/status in TRACKING mode past ``min_frame`` arrives (after this call)."""
    from style_msgs.msg import TrackingStatus

    from styleg1_ros.interfaces import TOPICS

    seen = []
    sub = job.client.node.create_subscription(
        TrackingStatus, "/tracker/status",
        lambda m: seen.append(m) if m.mode == TrackingStatus.MODE_TRACKING and m.frame >= min_frame else None,
        TOPICS["/tracker/status"].qos())
    try:
        end = time.monotonic() + timeout
        while not seen and time.monotonic() < end:
            time.sleep(0.005)
        return bool(seen)
    finally:
        job.client.node.destroy_subscription(sub)


def others_alive(job, killed: str) -> list[str]:
    return [n for n, p in job.graph.nodes.items() if n != killed and not p.alive]


def closed_trial_bag(job, **req):
    """Run one trial into a bag of its own (the recorder is restarted before and after): independent of what
    the other tests of the module did to the shared graph."""
    job.restart("trial_recorder")
    # the new recorder has heard the bridge (restart waits for that); make sure it is subscribed to the
    # tracker's status too before a lockstep trial that lasts well under a second of wall time
    end = time.monotonic() + 30
    while job.client.node.count_subscribers("/tracker/status") < 1 and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(1.0)  # discovery is per pair of participants: give the tracker's side the same moment
    o = job.trial(**req)
    time.sleep(0.6)  # one recorder commit period
    bag = job.bags[-1]
    job.restart("trial_recorder")
    return o, bag


def test_good_trial_succeeds_and_tracks(job, tmp_path):
    from styleg1_bringup.analysis import bag_report

    o, bag = closed_trial_bag(job, **GOOD)
    assert o.success, (o.reason, o.stages)
    assert o.reason == "completed"
    assert o.tracked_s == pytest.approx(GOOD["duration_s"], abs=0.1)
    rep = bag_report(bag, tmp_path / "report", video=False)
    print(f"\ngood trial: {o.stages} error {o.tracking_error:.4f}, path {rep.get('path')}, timings {o.timings}")
    # tracked, not merely upright: the error of a tracking policy (a robot standing still scores ~0.043 on a
    # walk) and a pelvis that went the reference's way (standing or stepping in place gives ~0). The bound is loose:
    # this 3 s lockstep trial, run after the fault tests, is not exactly repeatable, and its first second is the
    # robot settling onto the reference
    assert o.tracking_error < 0.036
    assert rep["path"]["displacement_ratio"] >= 0.2, rep["path"]
    assert rep["tracker"]["final_mode"] == "idle", rep["tracker"]


KILL_AT = {  # node -> (stage during which it is killed, extra request fields that make the stage long enough)
    "style_gen_node": ("generate", dict(steps=1000)),
    "retarget_node": ("retarget", dict(duration_s=9.0)),
    "g1_sim_bridge": ("track", dict(duration_s=9.0)),
    "tracker_node": ("track", dict(duration_s=9.0)),
    "trial_recorder": ("track", dict(duration_s=9.0)),
}


@pytest.mark.parametrize("node", list(KILL_AT))
def test_killing_a_node_mid_trial_fails_the_trial_and_a_restart_recovers(job, node):
    stage, extra = KILL_AT[node]
    req = {**GOOD, **extra}
    box: dict = {}
    th = threading.Thread(target=lambda: box.update(o=job.trial(**req)), daemon=True)
    th.start()
    end = time.monotonic() + 120
    while job.stage != stage:
        assert th.is_alive(), f"the trial ended before the {stage} stage: {box}"
        assert time.monotonic() < end, f"the trial never reached the {stage} stage"
        time.sleep(0.005)
    if stage == "track":
        # well inside the 9 s reference: wait until the tracker reports tracking (frame > 0 of this trial)
        # rather than a wall-clock delay that assumes a lockstep speed
        assert wait_tracking(job, min_frame=5, timeout=60), "the tracker never reported tracking"
    job.graph.kill(node)
    th.join(60)
    assert not th.is_alive(), "the trial did not end after the kill"
    o = box["o"]
    assert not o.success
    assert node in o.reason, o.reason
    assert others_alive(job, node) == [], f"other nodes died: {others_alive(job, node)}"
    print(f"\nkilled {node} during {stage}: trial failed with '{o.reason}'")
    t = time.monotonic()
    job.restart(node)
    t_restart = time.monotonic() - t
    o2 = job.trial(**GOOD)
    assert o2.success, (o2.reason, o2.stages)
    print(f"restarted {node} alone in {t_restart:.1f} s; next trial: {o2.reason}, error {o2.tracking_error:.4f}")


def test_malformed_requests_are_refused_and_nothing_else_is_disturbed(job):
    from geometry_msgs.msg import Vector3
    from style_msgs.action import TrackReference
    from style_msgs.msg import HumanMotion
    from style_msgs.srv import GenerateMotion, Perturb, ResetSim, RetargetMotion

    c = job.client
    G = GenerateMotion.Request
    gen_cases = [
        (G(content="", style="proud", style_intensity=0.5), "empty"),
        (G(content="walk", style="proud", style_intensity=float("nan")), "finite"),
        (G(content="walk", style="proud", style_intensity=1e9), "out of range"),
        (G(content="walk", style="proud", style_intensity=0.5, steps=4_000_000_000), "out of range"),
        (G(content="walk", style="proud", style_intensity=0.5, duration_s=float("inf")), "duration_s"),
        (G(content="walk", style="proud", style_intensity=0.5, duration_s=1e6), "exceeds"),
        (G(content="/etc/passwd.bvh", style="proud", style_intensity=0.5), "outside the allowed roots"),
        (G(content="../../../../etc/hostname.bvh", style="proud", style_intensity=0.5), "outside the allowed roots"),
        (G(content="README.md/", style="proud", style_intensity=0.5), "not a BVH file"),
        (G(content="walk", style="no-such-style", style_intensity=0.5), "unknown style id"),
        (G(content="walk", style="proud", style_intensity=0.5, seed=-5), "seed"),
        (G(content="x" * 100_000, style="proud", style_intensity=0.5), "unknown content id"),
    ]
    for req, text in gen_cases:
        r = c.call(GenerateMotion, "/style_gen/generate", req, timeout=60)
        assert not r.success and text in r.message, (req.content[:40], r.message)

    from human_motion.skeleton import SMPL22_JOINT_NAMES

    def motion(T: int, fill=0.1) -> HumanMotion:
        m = HumanMotion(fps=20.0, num_frames=T, joint_names=list(SMPL22_JOINT_NAMES))
        m.positions = [fill] * (T * 22 * 3)
        return m

    huge = motion(10)
    huge.num_frames = 2_000_000
    nan = motion(40, float("nan"))
    zero_fps = motion(40)
    zero_fps.fps = 0.0
    for m, text in ((huge, "num_frames"), (nan, "NaN"), (zero_fps, "fps"), (motion(1), "frame")):
        r = c.call(RetargetMotion, "/retarget/retarget", RetargetMotion.Request(motion=m, publish=True), timeout=60)
        assert not r.success and text in r.message, r.message

    req = ResetSim.Request(mode=7)
    r = c.call(ResetSim, "/g1/reset", req, timeout=30)
    assert not r.success and "mode" in r.message, r.message
    req = ResetSim.Request(mode=ResetSim.Request.MODE_POSE)
    req.root_pose.orientation.w = float("nan")
    req.joint_positions = [0.0] * 29
    r = c.call(ResetSim, "/g1/reset", req, timeout=30)
    assert not r.success and "NaN" in r.message, r.message
    for force, dur, text in ((Vector3(x=float("nan")), 0.1, "NaN"), (Vector3(x=1e12), 0.1, "too large"),
                             (Vector3(x=10.0), 1e6, "duration")):
        r = c.call(Perturb, "/g1/perturb", Perturb.Request(body="pelvis", force=force, duration_s=dur), timeout=30)
        assert not r.success and text in r.message, r.message

    from styleg1_ros.messages import reference_to_msg
    from training.tracker.synthetic import synthetic_reference

    bad = reference_to_msg(synthetic_reference(1.0))
    bad.num_frames = 1_000_000
    res = c.run_action(TrackReference, "/tracker/track", TrackReference.Goal(reference=bad, reset_to_start=False),
                       timeout=60)
    assert not res.success and "bad reference" in res.reason, res.reason
    bad = reference_to_msg(synthetic_reference(1.0))
    bad.joint_velocities = [float("inf")] * len(bad.joint_velocities)
    res = c.run_action(TrackReference, "/tracker/track", TrackReference.Goal(reference=bad, reset_to_start=False),
                       timeout=60)
    assert not res.success and "bad reference" in res.reason, res.reason

    assert job.dead() is None
    o = job.trial(**GOOD)
    assert o.success, (o.reason, o.stages)
    print(f"\n{len(gen_cases)} + 4 + 5 + 2 malformed requests refused with messages; the next trial: {o.reason}")


def test_fifty_generate_requests_four_at_a_time_are_all_answered_with_flat_memory(job):
    from style_msgs.srv import GenerateMotion

    from styleg1_bringup.client import GraphClient

    pid = job.graph.nodes["style_gen_node"].proc.pid
    req = dict(content="walk", style="proud", style_intensity=0.5, steps=10, duration_s=2.0)
    answers: list = []
    rss: list[tuple[int, float]] = []
    lock = threading.Lock()
    counter = iter(range(50))

    def worker(k: int) -> None:
        with GraphClient(f"load_client_{k}") as cl:
            while True:
                with lock:
                    i = next(counter, None)
                if i is None:
                    return
                r = cl.call(GenerateMotion, "/style_gen/generate", GenerateMotion.Request(seed=i, **req), timeout=120)
                with lock:
                    answers.append((i, r.success, r.motion.num_frames, r.message))
                    rss.append((len(answers), rss_mb(pid)))

    t0 = time.monotonic()
    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(300)
    wall = time.monotonic() - t0
    assert sorted(i for i, *_ in answers) == list(range(50)), "requests lost"
    assert all(ok and n == 40 for _, ok, n, _ in answers), [a for a in answers if not (a[1] and a[2] == 40)][:3]
    r = np.array([m for _, m in rss])
    print(f"\n50 generate requests (10 DDIM steps, 2 s), 4 clients: {wall:.1f} s, node RSS after request "
          f"1/10/25/50: {r[0]:.1f} / {r[9]:.1f} / {r[24]:.1f} / {r[-1]:.1f} MB")
    # flat: after warm-up (first 10 answers) the resident set grows by less than 20 MB over 40 requests
    assert r[-1] - r[9] < 20.0, f"style_gen_node RSS grew {r[-1] - r[9]:.1f} MB over 40 requests"
    assert job.dead() is None


def test_every_bag_of_the_session_opens(job):
    """Every bag of the module's graph so far opens (the killed recorder's after repair), and a bag that
    recorded a trial holds its ticks: one /g1/state per 20 ms of the trial at least."""
    from styleg1_bringup.bag import read_bag

    o, last = closed_trial_bag(job, **GOOD)  # this test's own trial: at least one bag with a trial in it
    assert o.success, o.reason
    counts = []
    for bag in job.bags[:-1]:  # the earlier bags' recorders were killed or stopped
        d = read_bag(bag, ["/g1/state", "/tracker/status"])
        counts.append((bag.name, len(d["/g1/state"]), len(d["/tracker/status"])))
        assert len(d["/g1/state"]) >= 1, bag  # a reset announces the state to every (re)started recorder
        if bag == last:
            assert len(d["/g1/state"]) >= GOOD["duration_s"] * 50, counts[-1]
    print(f"\nbags (name, /g1/state, /tracker/status messages): {counts}")


def test_a_bag_of_the_session_gives_the_full_report(job, tmp_path):
    """The analysis command's core (the demo's report) from a bag alone: tracker outcome, reference and
    executed FSF / A_pos / J_pos, plot."""
    from styleg1_bringup.analysis import bag_report

    o, bag = closed_trial_bag(job, **GOOD)
    assert o.success, o.reason
    rep = bag_report(bag, tmp_path / "report", video=True)
    # the video is rendered and decodes: ~25 fps over the 3 s trial, no blank frame (the report turns a render
    # error into "not rendered: ...", which must not happen here)
    from tests.media import decode_mp4

    assert not str(rep["video"]).startswith("not rendered"), rep["video"]
    frames = decode_mp4(rep["video"])
    assert abs(frames.shape[0] - 25 * GOOD["duration_s"]) <= 5, frames.shape
    assert frames.shape[1:3] == (720, 1280), frames.shape
    assert min(f.std() for f in frames) > 5
    # a 3 s trial at 50 Hz: one status per control tick, ending IDLE after "completed"
    assert rep["tracker"]["status_messages"] >= 0.95 * GOOD["duration_s"] * 50
    assert rep["tracker"]["final_mode"] == "idle", rep["tracker"]
    assert np.isfinite(rep["tracker"]["tracking_error_mean"])
    for k in ("reference_metrics", "executed_metrics"):
        assert rep[k]["a_pos"] > 0 and rep[k]["j_pos"] > 0 and rep[k]["fsf_m_per_frame"] >= 0, rep[k]
    assert rep["executed_metrics"]["fps"] == pytest.approx(50.0, rel=0.01)
    assert (tmp_path / "report" / "trial.png").stat().st_size > 10_000
    # what the judges read at each stage (generated, G1 reference, executed), for the style and content asked for
    st = rep["style"]
    assert (st["style_label"], st["content_label"]) == (GOOD["style"], GOOD["content"]), st
    assert len(st["judges"]) == 2, st
    for judge in st["judges"].values():
        assert set(judge) == {"generated", "reference", "executed"}, judge
        for stage, v in judge.items():
            assert abs(v["frames"] - 20 * GOOD["duration_s"]) <= 2, (stage, v)
            assert 0.0 <= v["style_target_p"] <= v["style_named_p"] <= 1.0 and v["style_target"] == GOOD["style"]
            assert v["style_hit"] == (v["style_named"] == GOOD["style"])
    # the generated walk and its G1 reference are read as a walk by at least one judge (CRA 96 / 85 % on the
    # test split; the executed motion's content is what the tracker still loses, reports/evaluation/report.md)
    for stage in ("generated", "reference"):
        assert any(j[stage]["content_hit"] for j in st["judges"].values()), (stage, st)
    print(f"\nreport of {bag.name}: tracker {rep['tracker']}, reference {rep['reference_metrics']}, "
          f"executed {rep['executed_metrics']}, judges {[(k, v['style_named'], v['content_named']) for j in st['judges'].values() for k, v in j.items()]}")
