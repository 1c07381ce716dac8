"""The main job in realtime over many seeds, each beside its lockstep run (issue 15's acceptance figures).

    python -m benchmarks.realtime_seeds --seeds 10 [--busy 1] [--robot unitree-sim] --out runs/realtime_seeds

For each seed: ``styleg1_bringup.demo --no-video --realtime --seed S`` and the same request in lockstep (or the
lockstep run of a previous call, ``--lockstep-from DIR``). Reported per seed: realtime success, the realtime /
lockstep tracking-error ratio, stale-hold and fall states of the bridge while the tracker was tracking, the
bridge's PD figures and state->command latency, the tracker's control-tick compute time and the executed path;
with ``--robot unitree-sim`` (the hardware bridge in front of the simulated G1) also the safety faults raised while
the trial ran, /g1/state -> lowcmd latency, the lowcmd period and the commands later than 1.5 periods.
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
    ap.add_argument("--robot", choices=("sim", "unitree-sim"), default="sim")
    ap.add_argument("--lockstep-from", type=Path, default=None,
                    help="reuse the lockstep runs (ls-SEED/summary.json) of an earlier call instead of running them")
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
            robot = ["--robot", a.robot]
            rt = run(parse_args(["--no-video", "--realtime", "--seed", str(seed), "--out", str(a.out / f"rt-{seed}"),
                                 *robot]))
            prev = a.lockstep_from / f"ls-{seed}" / "summary.json" if a.lockstep_from else None
            if prev is not None and prev.is_file():
                ls = json.loads(prev.read_text())
            else:
                ls = run(parse_args(["--no-video", "--seed", str(seed), "--out", str(a.out / f"ls-{seed}"), *robot]))
            h = trial_holds(a.out / f"rt-{seed}")
            b = rt.get("bridge") or {}
            hw = rt.get("hw_bridge") or {}
            path = rt.get("path") or {}
            row = {"seed": seed, "realtime_success": rt["success"], "realtime_reason": rt["reason"],
                   "lockstep_success": ls["success"], "error_realtime": rt["tracking_error"],
                   "error_lockstep": ls["tracking_error"],
                   "error_ratio": rt["tracking_error"] / ls["tracking_error"] if ls["tracking_error"] else float("nan"),
                   **{f"trial_{k}": v for k, v in h.items()},
                   "pd_period_p99_ms": (b.get("ticks") or {}).get("p99_ms"),
                   "pd_missed_fraction": (b.get("ticks") or {}).get("missed_fraction"),
                   "bridge_cpu_share": b.get("cpu_share"),
                   "state_to_command_p99_ms": (b.get("state_to_command") or {}).get("p99_ms"),
                   "trial_state_to_command_p99_ms": (b.get("state_to_command_during_trial") or {}).get("p99_ms"),
                   "tracker_compute_p99_ms": ((rt.get("tracker_latency") or {}).get("compute") or {}).get("p99_ms"),
                   "displacement_ratio": path.get("displacement_ratio"), "heading_error_deg": path.get("heading_error_deg")}
            if a.robot == "unitree-sim":
                row.update({"hw_faults_during_trial": hw.get("faults_during_trial"),
                            "hw_state_to_lowcmd_p99_ms": (hw.get("state_to_lowcmd") or {}).get("p99_ms"),
                            "hw_trial_state_to_lowcmd_p99_ms":
                                (hw.get("state_to_lowcmd_during_trial") or {}).get("p99_ms"),
                            "hw_lowcmd_period_p99_ms": (hw.get("lowcmd_period") or {}).get("p99_ms"),
                            "hw_missed_lowcmds": hw.get("missed_lowcmds"), "hw_bridge_cpu_share": hw.get("cpu_share")})
            rows.append(row)
            print(json.dumps(row), flush=True)
    finally:
        stop.set()
        for h in hogs:
            h.join(2)
    ok = [r for r in rows if r["realtime_success"]]
    within = [r for r in ok if abs(r["error_ratio"] - 1.0) <= 0.15]
    summary = {"robot": a.robot, "busy_processes": a.busy, "seeds": len(rows), "realtime_completed": len(ok),
               "error_within_15pct_of_lockstep": len(within),
               "stale_hold_states_in_trials": int(sum(r["trial_stale_hold"] for r in rows)),
               "trial_states": int(sum(r["trial_states"] for r in rows)),
               "pd_period_p99_ms_max": max((r["pd_period_p99_ms"] or 0) for r in rows),
               "pd_missed_fraction_max": max((r["pd_missed_fraction"] or 0) for r in rows),
               "bridge_cpu_share_max": max((r["bridge_cpu_share"] or 0) for r in rows),
               "state_to_command_p99_ms_median": float(np.median([r["state_to_command_p99_ms"] for r in rows
                                                                  if r["state_to_command_p99_ms"] is not None]))
               if any(r["state_to_command_p99_ms"] is not None for r in rows) else None,
               "trial_state_to_command_p99_ms_median": float(np.median([r["trial_state_to_command_p99_ms"] for r in rows
                                                                        if r["trial_state_to_command_p99_ms"]]))
               if any(r["trial_state_to_command_p99_ms"] for r in rows) else None}
    if a.robot == "unitree-sim":
        hw_rows = [r for r in rows if r.get("hw_state_to_lowcmd_p99_ms") is not None]
        summary.update({
            "hw_faults_during_trials": int(sum(len(r["hw_faults_during_trial"] or []) for r in rows)),
            "hw_state_to_lowcmd_p99_ms_median": float(np.median([r["hw_state_to_lowcmd_p99_ms"] for r in hw_rows]))
            if hw_rows else None,
            "hw_trial_state_to_lowcmd_p99_ms_median": float(np.median([r["hw_trial_state_to_lowcmd_p99_ms"]
                                                                       for r in rows if r["hw_trial_state_to_lowcmd_p99_ms"]]))
            if any(r["hw_trial_state_to_lowcmd_p99_ms"] for r in rows) else None,
            "hw_lowcmd_period_p99_ms_max": max((r["hw_lowcmd_period_p99_ms"] or 0) for r in rows),
            "hw_missed_lowcmds_total": int(sum(r["hw_missed_lowcmds"] or 0 for r in rows)),
            "hw_bridge_cpu_share_max": max((r["hw_bridge_cpu_share"] or 0) for r in rows)})
    (a.out / "summary.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=2))
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
