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
