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
        assert counts["/g1/state"] > 400 and counts["/reference"] >= 1 and counts["/tracker/status"] > 400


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
