"""The hardware path in realtime over DDS: the simulated G1 behind lowcmd / lowstate at 500 Hz, g1_hw_bridge, and
the tracker answering every /g1/state (its idle hold between trials), for ``DURATION_S`` of wall time.

Figures: /g1/state -> the first lowcmd carrying its answer (p50 / p99; what the hardware path adds to the
tracker's own latency is the 2 ms lowcmd tick plus DDS), the bridge's CPU share, the gaps between lowstate
arrivals as the bridge sees them (what the stale rule of 3 periods = 6 ms has to live with on this machine), and
the faults the safety machine raised. The direct bridge's state -> command figures are bench_realtime's.
"""
from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from styleg1_bringup.client import GraphClient
from styleg1_bringup.graph import Graph, python_module
from styleg1_ros.params import ros_params

DURATION_S = 6.0
# the stale rule of the bench run: 3 periods (6 ms, the default) damps the robot here within a second, since
# lowstate reaches the bridge with gaps of 11 ms at p99 on these 2 shared cores (the figures below say so);
# 50 periods (100 ms) keeps the loop running long enough to measure the latency
BENCH_STALE_PERIODS = 50


def run() -> list[tuple[str, float, str]]:
    from style_msgs.srv import ResetSim

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        stats, sim_stats = tmp / "hw.json", tmp / "sim.json"
        with Graph(tmp / "logs") as g:
            g.start(python_module("unitree_sim", "g1_sim_bridge.unitree_sim",
                                  *ros_params(mode="realtime", stats_out=sim_stats)))
            g.start(python_module("g1_hw_bridge", "g1_hw_bridge.node",
                                  *ros_params(mode="realtime", sim_reset=True, stale_periods=BENCH_STALE_PERIODS,
                                              stats_out=stats)))
            g.start(python_module("tracker_node", "tracker_node.node", *ros_params(mode="realtime")), wait_ready=120)
            client = GraphClient("bench_hw")
            try:
                res = client.call(ResetSim, "/g1/reset", ResetSim.Request(mode=ResetSim.Request.MODE_DEFAULT),
                                  timeout=30)
                if not res.success:
                    raise RuntimeError(f"reset through the hardware bridge refused: {res.message}")
                t_reset = time.monotonic()
                time.sleep(DURATION_S)
            finally:
                client.close()
            g.stop(order=["tracker_node", "g1_hw_bridge", "unitree_sim"])
        s, sim = json.loads(stats.read_text()), json.loads(sim_stats.read_text())
    lat, gap = s["state_to_lowcmd"], s["lowstate_gap"]
    if not lat:
        raise RuntimeError(f"no /g1/state was answered through the hardware bridge: {s}")
    return [
        ("hw_state_to_lowcmd_p50_ms", lat["p50_ms"], f"ms (/g1/state -> first lowcmd with its answer, realtime, "
                                                     f"{lat['n']} states, tracker idle hold)"),
        ("hw_state_to_lowcmd_p99_ms", lat["p99_ms"], "ms"),
        ("hw_bridge_cpu_share", s["cpu_share"], "of one core (500 Hz lowcmd + lowstate, CRC both ways)"),
        ("hw_lowstate_gap_p99_ms", gap["p99_ms"], "ms (between lowstate arrivals at the bridge; nominal 2 ms)"),
        ("hw_lowstate_gap_max_ms", gap["max_ms"], "ms"),
        ("hw_sim_lowstate_gap_p99_ms", sim["lowstate_gap"]["p99_ms"], "ms (between the simulated robot's lowstate "
                                                                      "publications)"),
        ("hw_safety_faults_after_reset", float(sum(float(f.split(":")[0]) >= t_reset for f in s["faults"])),
         f"faults in {DURATION_S:.0f} s at 500 Hz after the reset (stale = {BENCH_STALE_PERIODS} periods; the "
         f"robot collapses in damping before it)"),
    ]


if __name__ == "__main__":
    for k, v, u in run():
        print(f"{k}: {v:.4g} {u}")
