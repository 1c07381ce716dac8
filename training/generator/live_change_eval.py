"""Live style changes measured offline: the splice's joint steps and the spliced references' tracking success.

    python -m training.generator.live_change_eval --rollouts 8 --out reports/evaluation/live_change.json

For each library walking content x style x (lambda before -> after) x splice time, the node's own path without ROS:
``GeneratorService.handle`` -> retarget -> ``GeneratorService.change`` from the splice's generator frame (the executed
latent kept) -> retarget -> ``retarget_node.splice.splice_references`` with the node's 0.5 s cross-fade. Reported per
splice: the largest frame-to-frame joint step around the splice against the running reference's own largest step,
feasibility, and the simulated success of the shipped tracker on the spliced reference beside the unspliced before /
after references (same seeds; tracking a spliced reference from its start is what the tracker does after the swap,
since every frame it had read is unchanged). Writes ``<out>`` (JSON) and ``<out>.md``.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from styleg1_common.paths import DEPLOYED_TRACKER_POLICY

CONTENTS = ("walk", "walk-turn-left", "walk-turn-right", "walk-left", "walk-right")
STYLES = ("proud", "elderly", "exhausted", "happy")
CHANGES = ((0.5, 1.0), (1.0, 0.0))
BLEND_FRAMES = 15   # style_gen_node.node: 0.5 s at 30 Hz (the G1 reference's cross-fade)
HUMAN_BLEND_FRAMES = 10  # and the motion's, 0.5 s at 20 Hz


def main(argv: list[str] | None = None) -> int:
    from retarget_node.core import retarget
    from retarget_node.splice import splice_references, splice_report
    from style_gen_node.service import ChangeRequest, GeneratorService, Request
    from training.tracker.evaluate import evaluate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rollouts", type=int, default=8)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--policy", type=Path, default=Path(DEPLOYED_TRACKER_POLICY))
    ap.add_argument("--out", type=Path, default=Path("reports/evaluation/live_change.json"))
    ap.add_argument("--work", type=Path, default=Path("runs/live_change_eval"))
    a = ap.parse_args(argv)
    a.work.mkdir(parents=True, exist_ok=True)
    for f in a.work.glob("*.npz"):
        f.unlink()  # references of an earlier run (same names, other splices)
    svc = GeneratorService.from_model_dir()
    if svc.not_trained:
        raise SystemExit(svc.not_trained)
    from retarget_node.feasibility import FeasibilityChecker

    checker = FeasibilityChecker()  # one MuJoCo model for every splice
    t0 = time.monotonic()
    rows, files = [], {}
    for content in CONTENTS:
        for si, style in enumerate(STYLES):
            for l0, l1 in CHANGES:
                r = svc.handle(Request(content, style, l0, si))
                if not r.success:
                    raise SystemExit(r.message)
                old = retarget(r.positions.astype(np.float64), 20.0, reference_id=f"{content}-{style}-{l0:g}")
                dur = (old.num_frames - 1) / old.fps
                for ts in np.arange(1.5, dur - 1.0, 1.5):
                    at = int(round(ts * old.fps))
                    c = svc.change(ChangeRequest(r.motion_id, max(1, int(np.floor(at / old.fps * 20.0)) - 1), l1,
                                                 blend_frames=HUMAN_BLEND_FRAMES))
                    if not c.success:
                        raise SystemExit(c.message)
                    new = retarget(c.positions.astype(np.float64), 20.0, reference_id=f"{old.reference_id}-{l1:g}")
                    sp = splice_references(old, new, at, BLEND_FRAMES, reference_id=f"{new.reference_id}@{at}")
                    sp.feasibility = checker.check(sp)
                    rep = splice_report(old, new, sp, at, sp.info["splice"]["blend_frames"])
                    key = sp.reference_id
                    for role, ref in (("spliced", sp), ("before", old), ("after", new)):
                        name = f"{ref.reference_id}.npz"
                        if name not in files:
                            ref.save(a.work / name)
                            files[name] = a.work / name
                    rows.append({"content": content, "style": style, "lambda_before": l0, "lambda_after": l1,
                                 "splice_frame": at, "splice_s": at / old.fps,
                                 "max_splice_step_rad": rep.max_splice_step_rad,
                                 "max_reference_step_rad": rep.max_reference_step_rad,
                                 "max_new_step_rad": rep.max_new_step_rad, "ratio": rep.ratio,
                                 "feasible": bool(sp.feasibility.feasible), "spliced": key,
                                 "before": old.reference_id, "after": new.reference_id})
                    print(f"[live_change_eval] {content} {style} {l0:g}->{l1:g} at {at / old.fps:.1f} s: step ratio "
                          f"{rep.ratio:.2f}, feasible {sp.feasibility.feasible}", flush=True)
    names = sorted(files)
    ev = evaluate(a.policy, [files[n] for n in names], a.rollouts, a.workers, seed=7000) if a.rollouts > 0 else \
        {"results": [], "policy_sha": None}
    by_ref: dict[str, list[bool]] = {}
    for res in ev["results"]:
        by_ref.setdefault(res["reference"], []).append(bool(res["success"]))
    for row in rows:
        for role in ("spliced", "before", "after"):
            s = by_ref.get(row[role], [])
            row[f"sr_{role}"] = float(np.mean(s)) if s else float("nan")
    ratios = np.array([r["ratio"] for r in rows])
    summary = {"splices": len(rows), "rollouts_per_reference": a.rollouts,
               "ratio_median": float(np.median(ratios)), "ratio_p95": float(np.percentile(ratios, 95)),
               "ratio_max": float(ratios.max()), "feasible": float(np.mean([r["feasible"] for r in rows])),
               "sr_spliced": float(np.nanmean([r["sr_spliced"] for r in rows])),
               "sr_before": float(np.nanmean([r["sr_before"] for r in rows])),
               "sr_after": float(np.nanmean([r["sr_after"] for r in rows])),
               "policy": str(a.policy), "policy_sha": ev["policy_sha"], "wall_s": time.monotonic() - t0}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    md = ["# Live style changes, measured offline", "",
          f"`python -m training.generator.live_change_eval --rollouts {a.rollouts}` ({len(rows)} splices: library "
          f"contents {', '.join(CONTENTS)} x styles {', '.join(STYLES)} x lambda "
          + ", ".join(f"{x:g} -> {y:g}" for x, y in CHANGES) + ", a splice every 1.5 s; 0.5 s cross-fade; "
          f"{a.rollouts} seeded rollouts of the shipped walk tracker per reference, the bridge's randomisation and "
          "pushes; wall {:.0f} s)".format(summary["wall_s"]), "",
          "| figure | value |", "| --- | --- |",
          f"| largest joint step around the splice / the running reference's own largest step: median | "
          f"{summary['ratio_median']:.2f} |",
          f"| the same: p95 / max | {summary['ratio_p95']:.2f} / {summary['ratio_max']:.2f} |",
          f"| spliced references feasible | {100 * summary['feasible']:.1f} % |",
          f"| SR spliced (the live change) | {100 * summary['sr_spliced']:.1f} % |",
          f"| SR before (the running motion, unchanged) | {100 * summary['sr_before']:.1f} % |",
          f"| SR after (the regenerated motion retargeted alone, no splice) | {100 * summary['sr_after']:.1f} % |", ""]
    a.out.with_suffix(".md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
