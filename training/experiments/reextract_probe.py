"""Where the generated features and the served joints disagree (the report's "What FMD measures").

    python -m training.experiments.reextract_probe --split val --actions 48 --out runs/reextract_probe.json

The judges read root-relative joints (dims 0:67, ``human_motion.eval_nets``), i.e. the served joints. FMD (judge 1)
of the node's motions at ``--lam`` (foot lock and rigid skeleton off, so the denoiser's own output is probed), of the
same motions' features extracted again from their joints (``human_motion.features.extract_features``, the
extraction that made the real clips' features), of the real content clips and of their round trip; then each
feature block of the raw features replaced by the re-extracted one and the reverse (only the blocks the judge
reads can matter); the generated and real skeletons' bone-length variation and how far the round trip moves the
joints; then the raw features smoothed in time (a test of "it is jitter"). Validation split by
default; nothing here trains or selects anything.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

#: the 263-dim feature blocks (HumanML3D layout)
BLOCKS: dict[str, tuple[int, int]] = {"root": (0, 4), "ric": (4, 67), "rot": (67, 193), "vel": (193, 259),
                                      "contact": (259, 263)}


def swapped(a: list[np.ndarray], b: list[np.ndarray], block: str) -> list[np.ndarray]:
    """``a`` with ``block`` taken from ``b`` (clip by clip, equal lengths)."""
    lo, hi = BLOCKS[block]
    out = []
    for x, y in zip(a, b):
        z = x.copy()
        z[:, lo:hi] = y[:, lo:hi]
        out.append(z)
    return out


def main(argv: list[str] | None = None) -> int:
    import torch

    from human_motion import eval_nets as E
    from human_motion import features as F
    from style_gen_node.pipeline import PRODUCT_SAMPLER, GeneratorBundle

    from training.generator import common as C
    from training.generator.lever_eval import dataset2_actions
    from training.generator.protocol import generate_set

    ap = argparse.ArgumentParser(prog="training.experiments.reextract_probe", description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="val")
    ap.add_argument("--actions", type=int, default=48)
    ap.add_argument("--lam", type=float, default=1.0)
    ap.add_argument("--sigmas", type=float, nargs="*", default=[0.7, 1.0, 1.5, 2.0])
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--eval-net", type=Path, default=Path("models/eval/motion_eval_net.pt"))
    ap.add_argument("--data", default=None)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    index = C.load_index(a.data, 0, None)
    actions = dataset2_actions(index, a.actions, seed=0, split=a.split)
    bundle = GeneratorBundle.load(a.model_dir)
    net, _ = E.load_eval_net(a.eval_net)
    real = [index.data(c).features for c in index.clips("train") if c.dataset == "dataset-2"
            and index.data(c).features.shape[0] >= 60]
    real_emb = E.score_clips(net, real)["embedding"]

    def fmd(feats: list[np.ndarray]) -> float:
        return float(E.fmd(E.score_clips(net, [f.astype(np.float32) for f in feats])["embedding"], real_emb))

    from human_motion.skeleton import SMPL22_PARENTS

    def bone_std(j: np.ndarray) -> float:
        """Mean over bones of each bone length's standard deviation over time (0 for a rigid skeleton)."""
        return float(np.mean([np.linalg.norm(j[:, i] - j[:, p], axis=-1).std()
                              for i, p in enumerate(SMPL22_PARENTS) if p >= 0]))

    def shift(f: np.ndarray, g: np.ndarray) -> float:
        """Mean joint displacement (m) between two feature sets' root-relative joints (ric)."""
        return float(np.linalg.norm((f[:, 4:67] - g[:, 4:67]).reshape(len(f), 21, 3), axis=-1).mean())

    content = [index.data(x.content).features[:x.frames].astype(np.float64) for x in actions]
    gen = generate_set(bundle, index, actions, a.lam, None, sampler=replace(PRODUCT_SAMPLER, foot_lock=False, rigid=False,
                                                                              smooth=0.0))
    raw = [g["features"][:-1].astype(np.float64) for g in gen]  # extraction drops the last frame
    again = [F.extract_features(g["joints"]) for g in gen]
    res = {"split": a.split, "actions": len(actions), "lambda": a.lam,
           "real_contents": fmd(content),
           "real_contents_reextracted": fmd([F.extract_features(F.joints_from_features(f)) for f in content]),
           "generated": fmd(raw), "generated_reextracted": fmd(again),
           "raw_with_reextracted_block": {b: fmd(swapped(raw, again, b)) for b in BLOCKS},
           "reextracted_with_raw_block": {b: fmd(swapped(again, raw, b)) for b in BLOCKS},
           # the judges read root-relative joints from dims 0:67 only, so the blocks above 67 cannot matter; what
           # the round trip changes in the joints: the canonical re-pose (fixed bone lengths, naive IK)
           "bone_length_std_m": {"generated": float(np.mean([bone_std(g["joints"]) for g in gen])),
                                 "real": float(np.mean([bone_std(F.joints_from_features(f)) for f in content]))},
           "joint_shift_m": {"generated": float(np.mean([shift(f, x) for f, x in zip(raw, again)])),
                             "real": float(np.mean([shift(f[:-1], F.extract_features(F.joints_from_features(f)))
                                                    for f in content]))},
           "smoothed": {}}
    for s in a.sigmas:
        sm = []
        for f in raw:
            g = f.copy()
            g[:, :259] = F.gaussian_smooth(g[:, :259], s)
            sm.append(g)
        res["smoothed"][str(s)] = fmd(sm)
    print(json.dumps(res, indent=1))
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
