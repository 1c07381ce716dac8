"""The main job in realtime, as a robot would run it: the graph stands for a while, then executes three walks
back to back, and the control path's latency, loop timing and holds are measured (issue 15).

    python -m benchmarks.bench_realtime [--stand-s 60] [--walks 3] [--out runs/bench_realtime]

Printed as ``name: value unit`` lines (``make bench`` runs it with the defaults). A *stale hold* is a state
the bridge published while holding because no target came for 3 periods, counted from the tracker's first
command to its last (before and after, nobody commands the robot on purpose); on the tracker side, a "no robot state"
warning. Realtime on a shared machine is not deterministic: the figures are what this run measured.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

WALKS = (dict(content="walk", style="proud", guidance=0.5, seed=0), dict(content="walk", style="elderly", guidance=1.0, seed=1),
         dict(content="walk", style="exhausted", guidance=0.75, seed=2))


def measure(out: Path, stand_s: float = 60.0, walks: int = 3) -> dict:
    from styleg1_bringup.bag import read_bag
    from styleg1_bringup.demo import MainJob

    res: dict = {"stand_s": stand_s, "trials": []}
    with MainJob(out, realtime=True) as job:
        job.start()
        time.sleep(stand_s)  # the tracker's idle hold keeps the robot standing
        for k in range(walks):
            w = WALKS[k % len(WALKS)]
            o = job.trial(w["content"], w["style"], w["guidance"], w["seed"], 50, 0.0)
            res["trials"].append({"request": w, "success": o.success, "reason": o.reason,
                                  "tracking_error": o.tracking_error, "tracked_s": o.tracked_s})
        time.sleep(1.0)
        job.close()
    bridge = json.loads((out / "bridge_stats.json").read_text())
    tracker = json.loads((out / "tracker_stats.json").read_text())
    bag = read_bag(out / "bag", ["/g1/state", "/g1/joint_targets"])
    state, cmd = bag["/g1/state"], bag["/g1/joint_targets"]
    # from the tracker's first command to its last (the graph stops the tracker before the bridge)
    inside = (state.t_ns >= cmd.t_ns.min()) & (state.t_ns <= cmd.t_ns.max()) if len(cmd) else np.zeros(0, bool)
    st = state["status"][inside]
    res["states_while_commanded"] = int(st.size)
    res["bridge_stale_hold_states"] = int((st == 1).sum())
    res["bridge_fall_states"] = int((st >= 2).sum())
    log = (out / "logs" / "tracker_node.log").read_text()
    res["tracker_stale_state_warnings"] = log.count("no robot state")
    res["bridge"] = bridge
    res["tracker"] = tracker
    return res


def rows(r: dict) -> list[tuple[str, float, str]]:
    b, ticks = r["bridge"], r["bridge"]["ticks"]
    s2c = b["state_to_command"]
    comp = [t["latency"]["compute"]["p99_ms"] for t in r["tracker"]["trials"] if t["latency"].get("compute")]
    age = [t["latency"]["state_age"]["p99_ms"] for t in r["tracker"]["trials"] if t["latency"].get("state_age")]
    ok = sum(t["success"] for t in r["trials"])
    return [
        ("rt_state_to_command_p99_ms", s2c["p99_ms"], f"ms (bridge publishes a state -> the command answering it "
                                                      f"arrives, over DDS; {s2c['n']} commands, p50 {s2c['p50_ms']:.2f}, "
                                                      f"max {s2c['max_ms']:.1f})"),
        ("rt_tracker_compute_p99_ms", max(comp) if comp else float("nan"), "ms (state callback -> targets published, "
                                                                          "worst trial)"),
        ("rt_state_age_p99_ms", max(age) if age else float("nan"), "ms (delivery delay over the fastest seen, worst trial)"),
        ("pd_loop_period_p99_error_ms", ticks["p99_ms"], f"ms (|state publication interval - 20 ms|; {ticks['ticks']} "
                                                         f"PD steps in C)"),
        ("pd_missed_tick_fraction", ticks["missed_fraction"], f"(PD steps reached > 1 ms after due; {ticks['missed']} "
                                                              f"of {ticks['ticks']})"),
        ("bridge_cpu_share", b["cpu_share"], "of one core (realtime bridge during the run)"),
        ("rt_stale_holds", r["bridge_stale_hold_states"] + r["tracker_stale_state_warnings"],
         f"(bridge hold states {r['bridge_stale_hold_states']} of {r['states_while_commanded']}, tracker "
         f"stale-state warnings {r['tracker_stale_state_warnings']}; {r['stand_s']:.0f} s standing + "
         f"{len(r['trials'])} walks)"),
        ("rt_walks_completed", ok, f"of {len(r['trials'])} (errors "
                                   + ", ".join(f"{t['tracking_error']:.4f}" for t in r["trials"]) + ")"),
    ]


def run() -> list[tuple[str, float, str]]:
    with tempfile.TemporaryDirectory() as tmp:
        return rows(measure(Path(tmp) / "rt"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stand-s", type=float, default=60.0)
    ap.add_argument("--walks", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path(f"runs/bench_realtime-{time.strftime('%Y%m%d-%H%M%S')}"))
    a = ap.parse_args(argv)
    r = measure(a.out, a.stand_s, a.walks)
    (a.out / "bench_realtime.json").write_text(json.dumps(r, indent=2, default=str))
    for key, value, unit in rows(r):
        print(f"{key}: {value:.4g} {unit}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
