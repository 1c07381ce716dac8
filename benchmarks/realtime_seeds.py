"""The main job in realtime over many seeds, each beside its lockstep run (issue 15's acceptance figures).

    python -m benchmarks.realtime_seeds --seeds 10 [--busy 1] --out runs/realtime_seeds

For each seed: ``styleg1_bringup.demo --no-video --realtime --seed S`` and the same request in lockstep.
Reported per seed: realtime success, the realtime / lockstep tracking-error ratio, stale-hold and fall
states of the bridge while the tracker was tracking, the bridge's PD figures and state->command latency.
``--busy N`` starts N busy-loop processes (one core each) for the whole run, the "one extra busy process"
condition. Not part of ``make bench`` (about a minute per seed); the figures in the issue notes come from it.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np


def _spin(stop) -> None:
    x = 0
    while not stop.is_set():
        for _ in range(100_000):
            x += 1


def trial_holds(run: Path) -> dict:
    from styleg1_bringup.analysis import trial_window
    from styleg1_bringup.bag import read_bag

    w = trial_window(run / "bag")
    st = read_bag(run / "bag", ["/g1/state"])["/g1/state"]
    if w is None:
        return {"states": 0, "stale_hold": 0, "fall": 0}
    inside = (st.t_ns >= w[0]) & (st.t_ns <= w[1])
    s = st["status"][inside]
    return {"states": int(inside.sum()), "stale_hold": int((s == 1).sum()), "fall": int((s >= 2).sum())}


def main(argv=None) -> int:
    from styleg1_bringup.demo import parse_args, run

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--busy", type=int, default=0, help="busy-loop processes to run alongside")
    ap.add_argument("--out", type=Path, default=Path(f"runs/realtime_seeds-{time.strftime('%Y%m%d-%H%M%S')}"))
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    stop = mp.Event()
    hogs = [mp.Process(target=_spin, args=(stop,), daemon=True) for _ in range(a.busy)]
    for h in hogs:
        h.start()
    rows = []
    try:
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            rt = run(parse_args(["--no-video", "--realtime", "--seed", str(seed), "--out", str(a.out / f"rt-{seed}")]))
            ls = run(parse_args(["--no-video", "--seed", str(seed), "--out", str(a.out / f"ls-{seed}")]))
            h = trial_holds(a.out / f"rt-{seed}")
            b = rt.get("bridge") or {}
            row = {"seed": seed, "realtime_success": rt["success"], "realtime_reason": rt["reason"],
                   "lockstep_success": ls["success"], "error_realtime": rt["tracking_error"],
                   "error_lockstep": ls["tracking_error"],
                   "error_ratio": rt["tracking_error"] / ls["tracking_error"] if ls["tracking_error"] else float("nan"),
                   **{f"trial_{k}": v for k, v in h.items()},
                   "pd_period_p99_ms": (b.get("ticks") or {}).get("p99_ms"),
                   "pd_missed_fraction": (b.get("ticks") or {}).get("missed_fraction"),
                   "bridge_cpu_share": b.get("cpu_share"),
                   "state_to_command_p99_ms": (b.get("state_to_command") or {}).get("p99_ms")}
            rows.append(row)
            print(json.dumps(row), flush=True)
    finally:
        stop.set()
        for h in hogs:
            h.join(2)
    ok = [r for r in rows if r["realtime_success"]]
    within = [r for r in ok if abs(r["error_ratio"] - 1.0) <= 0.15]
    summary = {"busy_processes": a.busy, "seeds": len(rows), "realtime_completed": len(ok),
               "error_within_15pct_of_lockstep": len(within),
               "stale_hold_states_in_trials": int(sum(r["trial_stale_hold"] for r in rows)),
               "trial_states": int(sum(r["trial_states"] for r in rows)),
               "pd_period_p99_ms_max": max((r["pd_period_p99_ms"] or 0) for r in rows),
               "pd_missed_fraction_max": max((r["pd_missed_fraction"] or 0) for r in rows),
               "bridge_cpu_share_max": max((r["bridge_cpu_share"] or 0) for r in rows),
               "state_to_command_p99_ms_median": float(np.median([r["state_to_command_p99_ms"] for r in rows
                                                                  if r["state_to_command_p99_ms"] is not None]))}
    (a.out / "summary.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=2))
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
