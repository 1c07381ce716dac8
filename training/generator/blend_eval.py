"""Blended styles measured: does the style move towards each exemplar with its weight?

    python -m training.generator.blend_eval --actions 64 --out reports/evaluation/blends.json

The dataset-2 test protocol's actions (content clip x exemplar A of another style x seed), each with a second
exemplar B of a third dataset-2 style from the test split; the style condition is ``A*w + B*(1-w)``
(``style_gen_node.blend``, the node's own blend) for w in 0, 0.25, 0.5, 0.75, 1, the same seed and noise for every
w. Reports, per w, the share of results the judge (and the second judge) recognises as A's style and as B's.
Judges score only; nothing is trained or selected on them.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from .scores import JUDGES


def main(argv=None) -> int:
    import torch

    from style_gen_node.blend import blend_embeddings
    from style_gen_node.pipeline import GeneratorBundle

    from . import common as C
    from .protocol import SAMPLER_NAMES, generate_set, sampler_of, select_actions
    from .scores import load_judges, style_hits

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--judges", type=Path, nargs="+", default=list(JUDGES))
    ap.add_argument("--actions", type=int, default=64)
    ap.add_argument("--weights", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75, 1.0])
    ap.add_argument("--guidance", type=float, default=1.0)
    ap.add_argument("--steps", type=int, default=None, help="schedule length (default: the node's sampler's)")
    ap.add_argument("--sampler", choices=SAMPLER_NAMES, default="content",
                    help="content: the node's sampler (style_gen_node.pipeline.PRODUCT_SAMPLER); content-unlocked: its content "
                         "start as decoded (no rigid skeleton, foot lock or ramp near lambda 0); noise: the paper's DDIM "
                         "from pure noise")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    t0 = time.time()
    index = C.load_index(None, 0, None)
    actions = select_actions(index, a.actions, a.seed, split="test", dataset="dataset-2")
    rng = np.random.default_rng(a.seed + 1)
    pool: dict[str, list] = {}
    for c in index.clips("test"):
        if c.dataset == "dataset-2" and index.data(c).features.shape[0] >= 60:
            pool.setdefault(c.style, []).append(c)
    second = []
    for x in actions:
        styles = sorted(s for s in pool if s not in (x.target_style, x.content_style))
        s = styles[int(rng.integers(len(styles)))]
        second.append(pool[s][int(rng.integers(len(pool[s])))])
    bundle = GeneratorBundle.load(a.model_dir)
    emb = lambda key: bundle.style_embedding(bundle.normalize(index.data(key).features)).cpu()  # noqa: E731
    ea = {x.exemplar: emb(x.exemplar) for x in actions}
    eb = {c.key: emb(c.key) for c in second}
    judges = load_judges(a.judges)
    rows = []
    for w in a.weights:
        by_action = {id(x): blend_embeddings([ea[x.exemplar], eb[c.key]], [w, 1.0 - w]) for x, c in zip(actions, second)}
        gen = generate_set(bundle, index, actions, a.guidance, a.steps, embed=lambda x: by_action[id(x)],
                           sampler=sampler_of(a.sampler))
        row = {"weight_A": w}
        feats = [g["features"] for g in gen]
        for k, (net, ck) in enumerate(judges, start=1):
            row[f"towards_A_judge{k}"] = style_hits(net, ck, feats, [x.target_style for x in actions])
            row[f"towards_B_judge{k}"] = style_hits(net, ck, feats, [c.style for c in second])
        rows.append(row)
        print(f"[blend_eval] w_A {w:.2f}: " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in row.items() if k != "weight_A"),
              flush=True)
    res = {"actions": len(actions), "guidance": a.guidance, "steps": a.steps, "sampler": a.sampler, "rows": rows,
           "wall_s": time.time() - t0}
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
