"""The demo's walk through the real robot's path, over DDS: tracker -> g1_hw_bridge -> signed lowcmd -> the
simulated G1 behind Unitree's topics -> lowstate -> g1_hw_bridge -> /g1/state, against the direct simulated
bridge on the same generated reference and seed (both lockstep, so each run is repeatable)."""
from __future__ import annotations

import json

import pytest

from styleg1_bringup.bag import read_bag
from styleg1_bringup.demo import parse_args, run

pytestmark = pytest.mark.ros


def test_demo_walk_through_the_hardware_path_tracks_like_the_direct_bridge(tmp_path):
    out = {}
    for robot in ("sim", "unitree-sim"):
        out[robot] = run(parse_args(["--robot", robot, "--no-video", "--out", str(tmp_path / robot)]))
    sim, hw = out["sim"], out["unitree-sim"]
    assert sim["success"] and hw["success"], (sim["reason"], hw["reason"])
    e_sim, e_hw = sim["tracking_error"], hw["tracking_error"]
    print(f"\ntracking error: direct bridge {e_sim:.5f}, hardware path {e_hw:.5f} ({100 * (e_hw / e_sim - 1):+.1f} %); "
          f"tracking wall time {sim['timings']['track_s']:.1f} s vs {hw['timings']['track_s']:.1f} s")
    assert abs(e_hw - e_sim) <= 0.10 * e_sim
    stats = hw["hw_bridge"]
    assert stats["crc_errors"] == 0 and stats["faults"] == [] and stats["phase"] == "POLICY", stats
    sim_stats = hw["unitree_sim"]
    assert sim_stats["crc_errors"] == 0 and sim_stats["lowcmds"] == stats["lowcmds"]
    # one lowcmd per 2 ms of simulated time since the trial's reset (plus the damping command the bridge sent on
    # meeting the robot, before it)
    assert 0 <= stats["lowcmds"] * 0.002 - sim_stats["sim_time_s"] < 0.0101
    bag = read_bag(tmp_path / "unitree-sim" / "bag")
    states = bag["/g1/state"]
    assert len(states) > 400 and (states["status"] == 0).any()
    diag = json.loads((tmp_path / "unitree-sim" / "summary.json").read_text())["hw_bridge"]
    assert diag["lowstates"] >= diag["lowcmds"]
    assert len(bag["/diagnostics"]) > 0
    # both demo bags are MCAP that the stock reader (mcap + mcap-ros2-support, not rosbags) decodes entirely
    for robot in out:
        counts = decode_with_stock_mcap(tmp_path / robot / "bag")
        print(f"{robot} bag, stock mcap reader: {sum(counts.values())} messages decoded on {len(counts)} topics")
        # one trial, one retargeting: its reference is published once (the service's; no second topic path)
        assert counts["/g1/state"] > 400 and counts["/reference"] == 1 and counts["/tracker/status"] > 400


def test_demo_bag_shows_the_robot_and_its_reference_in_rviz_terms(tmp_path):
    """/robot_description (the URDF, once, latched) and /tf: world -> pelvis and every link from the bridge, the
    reference's tree on frames reference/... from the tracker, at the same stamps."""
    import xml.etree.ElementTree as ET

    from g1_robot.urdf import kinematic_tree

    s = run(parse_args(["--no-video", "--duration", "2", "--out", str(tmp_path / "run")]))
    assert s["success"], s["reason"]
    bag = read_bag(tmp_path / "run" / "bag", ["/robot_description", "/reference_description", "/tf", "/g1/state"])
    desc, ghost_desc = bag["/robot_description"], bag["/reference_description"]
    assert len(desc) == 1 and len(ghost_desc) == 1
    links = {lk.get("name") for lk in ET.fromstring(desc["data"][0]).findall("link")}
    assert links == {lk.name for lk in kinematic_tree()}
    ghost_links = {lk.get("name") for lk in ET.fromstring(ghost_desc["data"][0]).findall("link")}
    assert ghost_links == {"reference/" + n for n in links}
    tf = bag["/tf"]
    children = [{t.child_frame_id for t in msg} for msg in tf["transforms"]]
    robot = [c for c in children if "pelvis" in c]
    ghost = [c for c in children if "reference/pelvis" in c]
    assert robot and all(c == links for c in robot)  # world -> pelvis is in every robot message, every link too
    assert ghost and all(c == {"reference/" + n for n in links} for c in ghost)
    assert len(ghost) >= 0.9 * 2.0 * 50 and len(robot) >= len(ghost)


def decode_with_stock_mcap(bag_dir) -> dict[str, int]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    files = list(bag_dir.glob("*.mcap"))
    assert len(files) == 1, files
    counts: dict[str, int] = {}
    with open(files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0  # a closed file with its index
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            assert decoded is not None
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert sum(counts.values()) == summary.statistics.message_count
    return counts


def test_a_shove_on_the_hardware_path_ends_the_trial_with_a_safety_stop(tmp_path):
    """Lockstep through g1_hw_bridge: a hard push mid-walk tilts the robot past 0.8 rad, the bridge damps the
    motors and says SAFETY_STOP at once, and the tracker ends the trial on it (not on a stale-state timeout)."""
    import threading
    import time

    from geometry_msgs.msg import Vector3
    from style_msgs.msg import TrackingStatus
    from style_msgs.srv import Perturb

    from styleg1_bringup.demo import MainJob
    from styleg1_ros.interfaces import TOPICS

    with MainJob(tmp_path / "run", robot="unitree-sim") as job:
        job.start()
        frames = []
        job.client.node.create_subscription(TrackingStatus, "/tracker/status", lambda m: frames.append(m.frame),
                                            TOPICS["/tracker/status"].qos())
        out = {}
        t = threading.Thread(target=lambda: out.update(o=job.trial("walk", "proud", 0.5, 0, duration_s=6.0)))
        t.start()
        assert job.client.wait_until(lambda: frames and max(frames) >= 20, 120), "the trial did not start"
        r = job.client.call(Perturb, "/g1/perturb", Perturb.Request(body="pelvis", force=Vector3(x=900.0),
                                                                     duration_s=0.3), timeout=30)
        assert r.success, r.message
        t0 = time.monotonic()
        t.join(120)
        o = out["o"]
    assert not o.success and o.reason == "safety stop", o.reason
    stats = json.loads((tmp_path / "run" / "hw_bridge_stats.json").read_text())
    assert stats["phase"] == "DAMPING" and any("tilt" in f for f in stats["faults"]), stats["faults"]
    print(f"\nshove: trial ended '{o.reason}' {time.monotonic() - t0:.1f} s after the push; bridge faults {stats['faults']}")


def test_the_hardware_path_runs_a_walk_in_real_time_with_its_default_safety_rules(tmp_path):
    """The real robot's path at the robot's own pace: the simulated G1 streaming lowstate at 500 Hz, the hardware bridge
    with its shipped rules (a lowcmd per policy target and a 50 Hz floor, lowstate stale after 60 ms): a 4 s walk ends
    completed, with no safety fault while it ran and the command stream at the control period."""
    s = run(parse_args(["--robot", "unitree-sim", "--realtime", "--no-video", "--duration", "4",
                        "--out", str(tmp_path / "rt")]))
    hw = s["hw_bridge"]
    print(f"\nrealtime hardware path: {s['reason']}, tracking error {s['tracking_error']:.4f}; lowcmd period "
          f"{hw['lowcmd_period']}, state -> lowcmd {hw['state_to_lowcmd']}, bridge CPU {hw['cpu_share']:.2f}, "
          f"faults {hw['faults']}")
    assert s["success"], (s["reason"], s["stages"], hw["faults"])
    assert hw["faults_during_trial"] == [], hw["faults"]
    assert hw["crc_errors"] == 0 and hw["lowcmd_rate_hz"] == 50.0 and hw["stale_s"] == pytest.approx(0.06)
    assert 19.0 < hw["lowcmd_period"]["p50_ms"] < 21.0, hw["lowcmd_period"]
    assert hw["missed_lowcmds"] <= 0.1 * hw["lowcmd_period"]["n"], hw
    assert s["unitree_sim"]["crc_errors"] == 0
