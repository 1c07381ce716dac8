"""Part-wise style measured: the upper body styled, the legs kept (``GenerateMotion.style_parts = "upper"``).

    python -m training.generator.parts_eval --actions 64 --out reports/evaluation/parts.json

On the dataset-2 test protocol's actions (λ 1, the node's 20 DDIM steps): the whole-body result and its upper-body
composite (``human_motion.parts.compose``, as the node does) against the content clip: mean joint-position error
of the leg joints and of the upper-body joints to the content (metres, root-relative, as J(.) gives them), and
the share the judges recognise as the exemplar's style.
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

    from human_motion.features import joints_from_features
    from human_motion.parts import LEG_JOINTS, UPPER_JOINTS, compose
    from style_gen_node.pipeline import GeneratorBundle

    from . import common as C
    from .protocol import SAMPLER_NAMES, generate_set, sampler_of, select_actions
    from .scores import load_judges, style_hits

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--judges", type=Path, nargs="+", default=list(JUDGES))
    ap.add_argument("--actions", type=int, default=64)
    ap.add_argument("--guidance", type=float, default=1.0)
    ap.add_argument("--steps", type=int, default=None, help="schedule length (default: the node's sampler's)")
    ap.add_argument("--sampler", choices=SAMPLER_NAMES, default="content",
                    help="content: the node's sampler (style_gen_node.pipeline.PRODUCT_SAMPLER); content-unlocked: its content "
                         "start as decoded (no rigid skeleton, foot lock or ramp near lambda 0); noise: the paper's DDIM "
                         "from pure noise")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.time()
    index = C.load_index(None, 0, None)
    actions = select_actions(index, a.actions, 0, split="test", dataset="dataset-2")
    bundle = GeneratorBundle.load(a.model_dir)
    gen = generate_set(bundle, index, actions, a.guidance, a.steps, sampler=sampler_of(a.sampler))
    content = [index.data(x.content).features[:x.frames].astype(np.float64) for x in actions]
    sets = {"content": content, "whole body": [g["features"].astype(np.float64) for g in gen],
            "upper body only": [compose(c, g["features"].astype(np.float64), "upper") for c, g in zip(content, gen)]}
    judges = load_judges(a.judges)

    def err(f, c, joints):
        jf, jc = joints_from_features(f), joints_from_features(c)
        rel = lambda j: j - j[:, :1]  # noqa: E731 - root-relative: the part, not the path
        return float(np.linalg.norm(rel(jf)[:, joints] - rel(jc)[:, joints], axis=-1).mean())

    rows = []
    for name, feats in sets.items():
        row = {"set": name, "leg_error_m": float(np.mean([err(f, c, list(LEG_JOINTS)) for f, c in zip(feats, content)])),
               "upper_error_m": float(np.mean([err(f, c, list(UPPER_JOINTS)) for f, c in zip(feats, content)]))}
        for k, (net, ck) in enumerate(judges, start=1):
            row[f"SRA_judge{k}"] = style_hits(net, ck, feats, [x.target_style for x in actions])
        rows.append(row)
        print(f"[parts_eval] {name}: " + ", ".join(f"{k} {v:.4f}" for k, v in row.items() if k != "set"), flush=True)
    res = {"actions": len(actions), "guidance": a.guidance, "steps": a.steps, "sampler": a.sampler, "rows": rows,
           "wall_s": time.time() - t0}
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
