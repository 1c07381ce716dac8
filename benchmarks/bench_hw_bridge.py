"""The hardware path in realtime over DDS: the simulated G1 behind lowcmd / lowstate (lowstate at 500 Hz, as the
G1), g1_hw_bridge, and the tracker answering every /g1/state (its idle hold between trials), for ``DURATION_S`` of
wall time, twice in one run: the bridge as shipped (a lowcmd for every policy target, a 50 Hz stream otherwise, stale
lowstate after 60 ms) and a 500 Hz Python lowcmd loop (Unitree's C++ examples' rate) for comparison, whose own
stale rule of 3 of its periods (6 ms) damps the robot here within a second, so it runs with 100 ms to be measured.

Figures per configuration: /g1/state -> the first lowcmd carrying its answer (p50 / p99), the lowcmd stream's
period (p50 / p99 / max: its jitter) and the commands later than 1.5 periods, the bridge's CPU share, the gaps
between lowstate arrivals as the bridge sees them (what its stale rule has to live with on this machine), and the
faults the safety machine raised after the reset. The direct bridge's state -> command figures are bench_realtime's.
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
# (figure-name prefix, bridge parameters, what it is)
CONFIGS = (("hw", {}, "shipped: lowcmd per policy target + 50 Hz, stale 60 ms"),
           ("hw500", {"lowcmd_rate": 500.0, "stale_s": 0.1}, "500 Hz lowcmd loop, stale 100 ms"))


def _one(tmp: Path, params: dict) -> tuple[dict, dict, float]:
    from style_msgs.srv import ResetSim

    stats, sim_stats = tmp / "hw.json", tmp / "sim.json"
    with Graph(tmp / "logs") as g:
        g.start(python_module("unitree_sim", "g1_sim_bridge.unitree_sim",
                              *ros_params(mode="realtime", stats_out=sim_stats)))
        g.start(python_module("g1_hw_bridge", "g1_hw_bridge.node",
                              *ros_params(mode="realtime", sim_reset=True, stats_out=stats, **params)))
        g.start(python_module("tracker_node", "tracker_node.node", *ros_params(mode="realtime")), wait_ready=120)
        client = GraphClient("bench_hw")
        try:
            res = client.call(ResetSim, "/g1/reset", ResetSim.Request(mode=ResetSim.Request.MODE_DEFAULT), timeout=30)
            if not res.success:
                raise RuntimeError(f"reset through the hardware bridge refused: {res.message}")
            t_reset = time.monotonic()
            time.sleep(DURATION_S)
        finally:
            client.close()
        g.stop(order=["tracker_node", "g1_hw_bridge", "unitree_sim"])
    return json.loads(stats.read_text()), json.loads(sim_stats.read_text()), t_reset


def run() -> list[tuple[str, float, str]]:
    rows = []
    for prefix, params, what in CONFIGS:
        with tempfile.TemporaryDirectory() as tmp:
            s, sim, t_reset = _one(Path(tmp), params)
        lat, gap, per = s["state_to_lowcmd"], s["lowstate_gap"], s["lowcmd_period"]
        if not lat:
            raise RuntimeError(f"no /g1/state was answered through the hardware bridge ({what}): {s}")
        nominal = 1e3 / s["lowcmd_rate_hz"]
        faults = float(sum(float(f.split(":")[0]) >= t_reset for f in s["faults"]))
        rows += [
            (f"{prefix}_state_to_lowcmd_p50_ms", lat["p50_ms"], f"ms (/g1/state -> first lowcmd with its answer, "
                                                               f"{lat['n']} states, tracker idle hold; {what})"),
            (f"{prefix}_state_to_lowcmd_p99_ms", lat["p99_ms"], "ms"),
            (f"{prefix}_lowcmd_period_p50_ms", per["p50_ms"], f"ms (nominal {nominal:.0f} ms)"),
            (f"{prefix}_lowcmd_period_p99_ms", per["p99_ms"], "ms"),
            (f"{prefix}_lowcmd_period_max_ms", per["max_ms"], "ms"),
            (f"{prefix}_missed_lowcmds", float(s["missed_lowcmds"]), f"lowcmds later than 1.5 periods of {per['n']}"),
            (f"{prefix}_bridge_cpu_share", s["cpu_share"], "of one core (lowcmd stream + 500 Hz lowstate, CRC both ways)"),
            (f"{prefix}_lowstate_gap_p99_ms", gap["p99_ms"], "ms (between lowstate arrivals at the bridge; nominal 2 ms)"),
            (f"{prefix}_lowstate_gap_max_ms", gap["max_ms"], "ms"),
            (f"{prefix}_sim_lowstate_gap_p99_ms", sim["lowstate_gap"]["p99_ms"],
             "ms (between the simulated robot's lowstate publications)"),
            (f"{prefix}_safety_faults_after_reset", faults, f"faults in {DURATION_S:.0f} s after the reset "
                                                            f"(stale after {1e3 * s['stale_s']:.0f} ms)"),
        ]
    return rows


if __name__ == "__main__":
    for k, v, u in run():
        print(f"{k}: {v:.4g} {u}")
