"""The paper's evaluation in one command: generation tables, the lambda sweep and the tracker table.

    python -m training.evaluate_all --actions 64 --rollouts 4 --out reports/evaluation

1. Generation (paper tables 2 and 4, and the lambda sweep): ``training.generator.evaluate`` on the
   held-out test split: full model, regularisation ablations and the modulation-only baseline, FMD / CRA /
   SRA / FSF / A_pos / J_pos, and the simulated success rate of the generated walking-type motions
   retargeted to the G1 and tracked by the shipped policy (``--rollouts`` per motion).
2. Tracker (paper table 3): every tracking policy that exists among the table's variants, on the held-out
   real walking references (retargeted test split) and on the stylized references the full generator made in
   step 1, the same references and seeds for each policy; PD playback of the reference as the floor.

Both cores (``--workers``); resumable (each step caches under ``<out>/cache``); writes ``<out>/report.md``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

TRACKER_VARIANTS = {  # paper table 3 name -> checkpoint (those not trained yet are listed as such)
    "SP-original": Path("models/tracker/walk_generalist/policy.pt"),
    "SP-stylized": Path("models/tracker/sp_stylized/policy.pt"),
    "SE-only": Path("models/tracker/experts"),  # <cluster>/policy.pt, each reference tracked by its cluster's expert
    "CD-generalist": Path("models/tracker/cd_generalist/policy.pt"),
}
WALK_CONTENTS = ["walk", "walk-turn-left", "walk-turn-right"]


def is_trained(ckpt: Path) -> bool:
    """A policy file, or a folder of cluster experts with at least one ``<cluster>/policy.pt``."""
    return ckpt.is_file() or (ckpt.is_dir() and any(ckpt.glob("*/policy.pt")))


def real_test_refs(refs: Path, split: Path, max_refs: int) -> list[Path]:
    from g1_robot.reference import G1Reference
    from training.tracker.train import clip_content

    allowed = set(json.loads(split.read_text())["splits"]["test"])
    files = [f for f in sorted(refs.rglob("*.npz")) if f.stem in allowed and clip_content(f.stem) in WALK_CONTENTS]
    files = [f for f in files if G1Reference.stored_feasibility(f)[0]]
    return files[:max_refs] if max_refs else files


def tracker_table(out: Path, real: list[Path], stylized: list[Path], rollouts: int, workers: int) -> list[dict]:
    from training.tracker.evaluate import evaluate, policy_fingerprint

    rows = []
    cache = out / "cache" / f"tracker_r{rollouts}"
    cache.mkdir(parents=True, exist_ok=True)
    for name, ckpt in [("PD playback", None), *TRACKER_VARIANTS.items()]:
        if ckpt is not None and not is_trained(ckpt):
            rows.append({"variant": name, "note": f"not trained ({ckpt} missing)"})
            continue
        row = {"variant": name, "checkpoint": str(ckpt) if ckpt else "-"}
        for label, files in (("real", real), ("stylized", stylized)):
            f = cache / f"{name.replace(' ', '_')}_{label}.json"
            r = json.loads(f.read_text()) if f.is_file() else None
            if r is not None and r.get("policy_sha") != policy_fingerprint(ckpt):
                print(f"[evaluate_all] {f.name}: computed with another policy, evaluating again", flush=True)
                r = None
            if r is None and files:
                r = evaluate(ckpt, files, rollouts, workers)
                r.pop("results", None)
                f.write_text(json.dumps(r, indent=2))
            elif r is None:
                r = {"sim_success_rate": float("nan"), "tracking_error": float("nan"), "rollouts": 0}
            row[label] = r
            print(f"[evaluate_all] tracker {name} on {label}: SR {r['sim_success_rate']:.3f}, "
                  f"error {r['tracking_error']:.4f} ({r['rollouts']} rollouts)", flush=True)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.evaluate_all", description=__doc__.splitlines()[0])
    ap.add_argument("--actions", type=int, default=64, help="generated motions per variant / lambda (paper: 16-64)")
    ap.add_argument("--rollouts", type=int, default=4, help="simulated rollouts per motion (paper: 64-256)")
    ap.add_argument("--refs", type=Path, default=Path(".cache/references"))
    ap.add_argument("--split", type=Path, default=Path("models/eval/split.json"))
    ap.add_argument("--max-real-refs", type=int, default=0)
    ap.add_argument("--tracker-rollouts", type=int, default=None, help="rollouts per reference for the tracker "
                    "table (default: --rollouts)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("reports/evaluation"))
    a = ap.parse_args(argv)
    from training.generator import evaluate as GE

    t0 = time.monotonic()
    a.out.mkdir(parents=True, exist_ok=True)
    gen_args = ["--actions", str(a.actions), "--sim-rollouts", str(a.rollouts), "--workers", str(a.workers),
                "--out", str(a.out / "generation")]
    GE.main(gen_args)
    gen = json.loads((a.out / "generation" / "report.json").read_text())
    full = [v for v in gen["variants"] if v["name"].startswith("full_")]
    stylized = sorted((a.out / "generation" / "cache").rglob(f"{full[0]['name']}_refs/*.npz")) if full else []
    real = real_test_refs(a.refs, a.split, a.max_real_refs) if a.refs.is_dir() else []
    tr_rollouts = a.tracker_rollouts or a.rollouts
    rows = tracker_table(a.out, real, stylized, tr_rollouts, a.workers)
    cmd = " ".join(["python -m training.evaluate_all"] + (argv if argv is not None else sys.argv[1:]))
    md = [f"# StyleG1 evaluation report", "", f"Command: `{cmd}` (wall {time.monotonic() - t0:.0f} s on this machine).",
          "", (a.out / "generation" / "report.md").read_text().split("\n", 2)[2].replace("](sweep.png)", "](generation/sweep.png)").replace("Command:", "Generation step:", 1), "",
          "## Tracker (paper table 3)", "",
          f"Real: {len(real)} held-out retargeted walking references (test split: {', '.join(WALK_CONTENTS)}); "
          f"stylized: the {len(stylized)} walking-type references the full generator made above. {tr_rollouts} seeded "
          "rollouts per reference at 1 kHz PD with domain randomisation and velocity pushes; the same seeds for "
          "every policy.", "",
          "| variant | SR real | tracking error real | SR stylized | tracking error stylized | rollouts |",
          "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if "note" in r:
            md.append(f"| {r['variant']} | {r['note']} | | | | |")
            continue
        re_, st = r["real"], r["stylized"]
        md.append(f"| {r['variant']} | {100 * re_['sim_success_rate']:.1f} % | {re_['tracking_error']:.4f} | "
                  f"{100 * st['sim_success_rate']:.1f} % | {st['tracking_error']:.4f} | "
                  f"{re_['rollouts']} + {st['rollouts']} |")
    (a.out / "report.md").write_text("\n".join(md) + "\n")
    (a.out / "tracker.json").write_text(json.dumps(rows, indent=2, default=float))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
