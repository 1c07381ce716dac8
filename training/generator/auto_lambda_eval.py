"""Auto lambda against fixed lambdas on held-out walking actions: simulated SR, SRA, the predictor's calibration, the
added latency (issue 19).

    python -m training.generator.auto_lambda_eval --actions 32 --rollouts 16 --out reports/evaluation/auto_lambda.json

Actions: dataset-2 test walking content clips x an exemplar of another style x seed (``protocol.select_actions``),
the first ``--seconds`` of each. Each is generated as the node serves it (``PRODUCT_SAMPLER``) at lambda 0.5, at 0.75,
and with auto lambda up to 1 (``tracker_node.executability``, bound 95 %, 4 predictor rollouts on seeds of its own);
each reference is then tracked ``--rollouts`` times on the evaluation's seeds (``training.tracker.evaluate``, 1 kHz
PD, the bridge's randomisation, pushes). A reference the retargeter refuses counts as that many failures. SRA by the
evaluation network on the generated features. Calibration: the predictor's 4-rollout estimate of every reference
beside its measured SR.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from styleg1_common.paths import DEPLOYED_TRACKER_POLICY


def main(argv=None) -> int:
    import torch

    from g1_sim_bridge.sim import G1Sim
    from human_motion import eval_nets as E
    from retarget_node.core import retarget_generated_why
    from tracker_node.executability import ExecutabilityPredictor, IntensityConfig, choose_intensity
    from style_gen_node.pipeline import PRODUCT_SAMPLER, GeneratorBundle
    from training.tracker.evaluate import evaluate

    from . import common as C
    from .protocol import WALKING, select_actions
    from .scores import recognition_scores

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--actions", type=int, default=32)
    ap.add_argument("--rollouts", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--fixed", type=float, nargs="*", default=[0.5, 0.75])
    ap.add_argument("--max-lambda", type=float, default=1.0)
    ap.add_argument("--min-success", type=float, default=0.95)
    ap.add_argument("--policy", type=Path, default=Path(DEPLOYED_TRACKER_POLICY))
    ap.add_argument("--eval-net", type=Path, default=Path("models/eval/motion_eval_net.pt"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    t_all = time.time()
    index = C.load_index(None, 0, None)
    pool = select_actions(index, 400, a.seed, split="test", dataset="dataset-2")
    actions = [x for x in pool if x.content_label in WALKING][:a.actions]
    frames = int(round(a.seconds * 20))
    bundle = GeneratorBundle.load()
    predictor = ExecutabilityPredictor(G1Sim(), a.policy if a.policy.is_file() else None)
    net, ck = E.load_eval_net(a.eval_net)

    def generate(x, lam):
        xc = bundle.normalize(index.data(x.content).features[:frames])[None]
        emb = bundle.style_embedding(bundle.normalize(index.data(x.exemplar).features))[None]
        f, j = bundle.stylize(xc, emb, lam, x.seed, PRODUCT_SAMPLER)
        return f[0].numpy(), j[0].numpy()

    def to_reference(j, name):
        return retarget_generated_why(j, name, 20.0)

    configs = [f"fixed {lam:g}" for lam in a.fixed] + ["auto"]
    per = {c: {"feats": [], "refs": [], "lam": [], "predicted": []} for c in configs}
    auto_wall = []
    for i, x in enumerate(actions):
        for lam in a.fixed:
            f, j = generate(x, lam)
            ref, _ = to_reference(j, f"a{i}-l{lam:g}")
            p = predictor.predict(ref)[0] if ref is not None else 0.0
            d = per[f"fixed {lam:g}"]
            d["feats"].append(f), d["refs"].append(ref), d["lam"].append(lam), d["predicted"].append(p)
        t0 = time.perf_counter()
        made = {}

        def make_reference(lam, x=x, i=i, made=made):
            f, j = generate(x, lam)
            ref, why = to_reference(j, f"a{i}-auto")
            made[lam] = (f, ref)
            return ref, why

        choice = choose_intensity(make_reference, predictor, a.max_lambda, IntensityConfig(min_success=a.min_success))
        auto_wall.append(time.perf_counter() - t0)
        lam = choice.lam if choice.lam is not None else 0.0  # nothing passed: the weakest, counted as it does
        f, ref = made[lam] if lam in made else (generate(x, lam)[0], None)
        d = per["auto"]
        d["feats"].append(f), d["refs"].append(ref), d["lam"].append(lam)
        d["predicted"].append(choice.predicted if choice.lam is not None else 0.0)
        print(f"[auto_lambda] action {i + 1}/{len(actions)}: auto {lam:g} ({'; '.join(choice.report())}) "
              f"{auto_wall[-1]:.1f} s", flush=True)

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for c in configs:
            d = per[c]
            files, where = [], []
            for k, ref in enumerate(d["refs"]):
                if ref is not None:
                    f = Path(tmp) / f"{c.replace(' ', '_')}_{k:03d}.npz"
                    ref.save(f)
                    files.append(f)
                    where.append(k)
            measured = np.zeros(len(actions))
            if files:
                ev = evaluate(a.policy if a.policy.is_file() else None, files, a.rollouts, a.workers, seed=a.seed)
                by_id = {d["refs"][k].reference_id: k for k in where}
                for r in ev["results"]:
                    measured[by_id[r["reference"]]] += r["success"] / a.rollouts
            rec = recognition_scores(net, ck, d["feats"], actions, None)
            row = {"config": c, "SR": float(measured.mean()), "SRA": rec["SRA"], "CRA": rec["CRA"],
                   "leakage": rec["SRA_content_style"], "infeasible": int(sum(r is None for r in d["refs"])),
                   "mean_lambda": float(np.mean(d["lam"])), "lambdas": d["lam"],
                   "predicted": [float(p) for p in d["predicted"]], "measured": measured.tolist()}
            rows.append(row)
            print(f"[auto_lambda] {c}: SR {100 * row['SR']:.1f} %, SRA {100 * row['SRA']:.1f} %, CRA "
                  f"{100 * row['CRA']:.1f} %, mean lambda {row['mean_lambda']:.2f}, infeasible {row['infeasible']}",
                  flush=True)
    # calibration over every reference: predicted (4 rollouts) vs measured (--rollouts)
    pred = np.concatenate([r["predicted"] for r in rows])
    meas = np.concatenate([r["measured"] for r in rows])
    bins = []
    for lo, hi in ((0.0, 0.5), (0.5, 0.75), (0.75, 0.95), (0.95, 1.01)):
        m = (pred >= lo) & (pred < hi)
        if m.any():
            bins.append({"predicted_in": [lo, min(hi, 1.0)], "n": int(m.sum()), "predicted_mean": float(pred[m].mean()),
                         "measured_mean": float(meas[m].mean())})
            print(f"[auto_lambda] predicted {lo:.2f}-{min(hi, 1.0):.2f}: {int(m.sum())} references, measured SR "
                  f"{100 * meas[m].mean():.1f} % (predicted {100 * pred[m].mean():.1f} %)", flush=True)
    res = {"actions": len(actions), "seconds": a.seconds, "rollouts": a.rollouts, "min_success": a.min_success,
           "max_lambda": a.max_lambda, "rows": rows, "calibration": bins,
           "auto_latency_s": {"mean": float(np.mean(auto_wall)), "p90": float(np.percentile(auto_wall, 90))},
           "wall_s": time.time() - t_all}
    print(f"[auto_lambda] auto lambda latency: mean {res['auto_latency_s']['mean']:.1f} s, p90 "
          f"{res['auto_latency_s']['p90']:.1f} s per request; wall {res['wall_s']:.0f} s", flush=True)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
