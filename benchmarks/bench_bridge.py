"""Bridge node over DDS: real-time PD loop timing and CPU, lockstep speed (separate processes)."""
from __future__ import annotations

import tempfile
from pathlib import Path

from styleg1_bringup.bag import read_bag
from styleg1_bringup.trial import run_stand_trial


def run() -> list[tuple[str, float, str]]:
    with tempfile.TemporaryDirectory() as tmp:
        rt = run_stand_trial(Path(tmp) / "rt", mode="realtime", duration=5.0)
        ls = run_stand_trial(Path(tmp) / "ls", mode="lockstep", duration=10.0)
        state = read_bag(Path(tmp) / "ls" / "bag", ["/g1/state"])["/g1/state"]
        commanded = state["last_target_sequence"] > 0
        t = state.t_ns[commanded] * 1e-9
        lockstep_rtf = (state.stamp[commanded][-1] - state.stamp[commanded][0]) / (t[-1] - t[0])
    if not (rt.success and ls.success):
        raise RuntimeError(f"bridge trials failed: realtime {rt.reason!r}, lockstep {ls.reason!r}")
    ticks = rt.bridge_stats["ticks"]
    return [
        ("stand_pd_period_p99_error_ms", ticks["p99_ms"], f"ms (realtime stand trial, |state publication interval - "
                                                          f"20 ms|; {ticks['ticks']} PD steps in C, {ticks['missed']} "
                                                          f"reached > 1 ms late)"),
        ("stand_pd_period_p50_error_ms", ticks["p50_ms"], "ms"),
        ("stand_bridge_cpu_share", rt.bridge_stats["cpu_share"], "of one core (realtime stand, pose commander at 50 Hz)"),
        ("bridge_lockstep_realtime_factor", lockstep_rtf,
         "x (simulated s per wall s while commanded, lockstep, commander + recorder over DDS)"),
    ]
