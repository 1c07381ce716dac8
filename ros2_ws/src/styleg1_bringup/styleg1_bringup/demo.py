"""The main job: stylized motion -> G1 reference -> tracked on the simulated G1 -> rosbag2 + report.

Stages that are not built yet are named, not faked: until the generator, retargeter and tracker nodes
exist, the demo runs what does exist end to end (the bridge holding the G1 standing in lockstep, recorded
to a bag, with a plot and summary) and says which stages of the main job are still missing.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

STAGES = {
    "generate (style_gen_node)": "style_gen_node.node",
    "retarget (retarget_node)": "retarget_node.node",
    "track (tracker_node)": "tracker_node.node",
}


def available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="styleg1_bringup.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="run folder (default runs/demo-<time>)")
    args = ap.parse_args(argv)
    out = args.out or Path("runs") / f"demo-{time.strftime('%Y%m%d-%H%M%S')}"
    missing = [name for name, mod in STAGES.items() if not available(mod)]
    print("StyleG1 main job")
    for name, mod in STAGES.items():
        print(f"  {'ready  ' if name not in missing else 'MISSING'}  {name}")
    print("  ready    simulate + record (g1_sim_bridge, trial_recorder)")
    if missing:
        print(f"\nNot built yet: {', '.join(missing)}. Running the part that exists: the simulated G1 "
              f"holding its default pose for 10 s in lockstep, recorded to a rosbag2.\n", flush=True)
        from styleg1_bringup.trial import run_stand_trial

        res = run_stand_trial(out, mode="lockstep", duration=10.0)
        print(json.dumps({k: v for k, v in asdict(res).items() if k in ("success", "reason", "sim_time_s",
                                                                       "wall_s", "analysis")}, indent=2))
        print(f"\nrun folder: {out}  (bag/, trial.png, summary.json, logs/)")
        print("main job incomplete: stylized generation, retargeting and tracking are not implemented yet.")
        return 0 if res.success else 1
    raise SystemExit("all stages present but the end-to-end demo pipeline is not wired yet")


if __name__ == "__main__":
    sys.exit(main())
