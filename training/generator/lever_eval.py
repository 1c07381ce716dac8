"""Short-trial evaluation of a denoiser on the VALIDATION split (levers are chosen here, never on test).

    python -m training.generator.lever_eval --denoiser runs/levers/pair1/denoiser.pt --actions 48 \\
        --guidance 0 1 --out runs/levers/pair1/val.json

Actions are dataset-2 validation content clips (>= 3 s, first 10 s) x an exemplar of ANOTHER dataset-2 style
from the validation split x a seed, the protocol of issue 14's primary figure. Reports, per guidance: SRA
(exemplar's style recognised), leakage (the content's own style recognised), CRA and FMD against the real
validation clips, all by the frozen evaluation network; the network never enters training or selection of
anything but this lever table, which a person reads.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np



def dataset2_actions(index, n: int, seed: int = 0, split: str = "val"):
    """Issue 14's primary protocol: dataset-2 contents, each with a dataset-2 exemplar of another style."""
    from .protocol import select_actions

    return select_actions(index, n, seed, split=split, dataset="dataset-2")


def bone_length_std_mm(joints) -> float:
    """Bone-length variation of one motion: each bone's standard deviation over the frames, mean over the 21 bones
    (mm; every real clip of the data: 0)."""
    from human_motion.skeleton import bone_lengths

    return float(1e3 * bone_lengths(np.asarray(joints, dtype=np.float64))[:, 1:].std(0).mean())


def main(argv=None) -> int:
    import torch

    from human_motion import eval_nets as E
    from style_gen_node.pipeline import GeneratorBundle

    from . import common as C
    from .protocol import generate_set
    from .scores import kinematic_scores, recognition_scores

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--denoiser", type=Path, default=None, help="default: <model-dir>/denoiser.pt")
    ap.add_argument("--eval-net", type=Path, default=Path("models/eval/motion_eval_net.pt"))
    ap.add_argument("--judge2", type=Path, default=None,
                    help="a second, independently trained judge (e.g. models/eval/judge_gru/motion_eval_net.pt): "
                         "SRA / leakage / CRA by it too")
    ap.add_argument("--actions", type=int, default=48)
    ap.add_argument("--guidance", type=float, nargs="*", default=[0.0, 1.0])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--strength", type=float, nargs="*", default=[0.0],
                    help="start from the content's latent noised to this fraction of the schedule (0: pure noise); "
                         "each value is a run")
    ap.add_argument("--split", default="val", help="val for lever trials; test only for the final report")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fmd-reference", default="train", help="split whose real dataset-2 clips FMD compares with")
    ap.add_argument("--foot-lock", action="store_true",
                    help="apply the node's foot lock (human_motion.foot_lock.lock_features) to every generated motion")
    ap.add_argument("--served", action="store_true",
                    help="generate as the node serves (style_gen_node.pipeline.PRODUCT_SAMPLER: --guidance values are "
                         "lambda, the content start and its ramp near lambda 0, the rigid skeleton and the foot lock; "
                         "--strength, --steps, --rigid and --foot-lock are the sampler's then)")
    ap.add_argument("--rigid", choices=("rig", "own"), default=None,
                    help="re-pose every generated motion on constant bone lengths first (human_motion.rigid: the "
                         "data's rig, or the motion's own median lengths; before the foot lock where both are on)")
    ap.add_argument("--rigid-method", choices=("project", "chain"), default="project")
    ap.add_argument("--reextract", action="store_true",
                    help="also FMD of features extracted again from the generated joints (re-posed on the canonical "
                         "skeleton; training.experiments.reextract_probe says why it differs)")
    ap.add_argument("--smooth", type=float, default=None,
                    help="with --served: the sampler's temporal low-pass (sigma in frames; default: the node's)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    t0 = time.time()
    index = C.load_index(None, 0, None)
    actions = dataset2_actions(index, a.actions, seed=a.seed, split=a.split)
    den = a.denoiser.resolve() if a.denoiser else (a.model_dir / "denoiser.pt").resolve()
    import os
    rel = os.path.relpath(den, a.model_dir.resolve())
    bundle = GeneratorBundle.load(a.model_dir, denoiser_file=rel)
    net, ck = E.load_eval_net(a.eval_net)
    net2, ck2 = E.load_eval_net(a.judge2) if a.judge2 else (None, None)
    # FMD against the dataset-2 clips of another split (default train), so that the real content clips, whose
    # FMD is the reference figure, are not part of the set they are compared with (that gave 42 on val)
    real = [index.data(c).features for c in index.clips(a.fmd_reference) if c.dataset == "dataset-2"
            and index.data(c).features.shape[0] >= 60]
    real_emb = E.score_clips(net, real)["embedding"]
    # the reference FMD: the real content clips themselves (the generator keeps their trajectories) against
    # the real validation set; issue 14 asks for generated FMD <= 2x this
    content_feats = [index.data(x.content).features[:x.frames] for x in actions]
    real_content_fmd = E.fmd(E.score_clips(net, content_feats)["embedding"], real_emb)
    print(f"[lever_eval] {a.split} split, {len(actions)} dataset-2 actions; real content clips: FMD "
          f"{real_content_fmd:.0f}", flush=True)
    from human_motion import features as F

    def reextracted_fmd(joints: list) -> float:
        return E.fmd(E.score_clips(net, [F.extract_features(j).astype(np.float32) for j in joints])["embedding"],
                     real_emb)

    if a.reextract:
        real_content_fmd_re = reextracted_fmd([F.joints_from_features(f) for f in content_feats])
        print(f"[lever_eval] real content clips, features extracted again from their joints: FMD "
              f"{real_content_fmd_re:.0f}", flush=True)
    rows = []
    if a.served:
        from dataclasses import replace as _replace

        from style_gen_node.pipeline import PRODUCT_SAMPLER

        served = PRODUCT_SAMPLER if a.smooth is None else _replace(PRODUCT_SAMPLER, smooth=a.smooth)
        a.strength, a.rigid, a.foot_lock = [served.start], None, False
    for strength, g in [(st, g) for st in a.strength for g in a.guidance]:
        if a.served:
            gen = generate_set(bundle, index, actions, g, None, sampler=served)
            strength = served.start_at(g)
        else:
            gen = generate_set(bundle, index, actions, g, a.steps, strength=strength)
        for x in gen:
            x["bone_length_std_mm"] = bone_length_std_mm(x["joints"])
        if a.rigid:
            from human_motion.rigid import rigid_features

            for x in gen:
                f, j = rigid_features(x["features"], a.rigid, a.rigid_method)
                x["moved_m"] = float(np.linalg.norm(j - x["joints"], axis=-1).mean())
                x["features"], x["joints"] = f.astype(np.float32), j.astype(np.float32)
        if a.foot_lock:
            from human_motion.foot_lock import lock_features

            for x in gen:
                f, j = lock_features(x["features"])
                x["features"], x["joints"] = f.astype(np.float32), j.astype(np.float32)
        r = recognition_scores(net, ck, [x["features"] for x in gen], actions, real_emb)
        k = kinematic_scores([x["joints"] for x in gen])
        row = {"guidance": g, "strength": strength, "SRA": r["SRA"], "leakage": r["SRA_content_style"], "CRA": r["CRA"], "FMD": r["FMD"],
               **k, "bone_length_std_mm_decoded": float(np.mean([x["bone_length_std_mm"] for x in gen])),
               "bone_length_std_mm": float(np.mean([bone_length_std_mm(x["joints"]) for x in gen]))}
        if a.rigid:
            row["rigid_moved_m"] = float(np.mean([x["moved_m"] for x in gen]))
        if a.reextract:
            row["FMD_reextracted"] = reextracted_fmd([x["joints"] for x in gen])
        if net2 is not None:
            r2 = recognition_scores(net2, ck2, [x["features"] for x in gen], actions, real_emb=None)
            row.update(SRA_judge2=r2["SRA"], leakage_judge2=r2["SRA_content_style"], CRA_judge2=r2["CRA"])
            print(f"[lever_eval]   judge 2 ({a.judge2.parent.name}): SRA {100 * r2['SRA']:.1f} % leakage "
                  f"{100 * r2['SRA_content_style']:.1f} % CRA {100 * r2['CRA']:.1f} %", flush=True)
        rows.append(row)
        print(f"[lever_eval] {den.name} start {strength:g} {'lambda' if a.served else 'guidance weight'} {g}: SRA {100 * row['SRA']:.1f} % leakage {100 * row['leakage']:.1f} % "
              f"CRA {100 * row['CRA']:.1f} % FMD {row['FMD']:.0f}"
              + (f" (re-extracted {row['FMD_reextracted']:.0f})" if a.reextract else "")
              + f" FSF {row['FSF']:.4f} A_pos {row['A_pos']:.3f} J_pos {row['J_pos']:.3f} contact "
                f"{row['contact_fraction']:.2f} bone-length std {row['bone_length_std_mm']:.2f} mm (decoded "
                f"{row['bone_length_std_mm_decoded']:.2f})", flush=True)
    res = {"denoiser": str(den), "actions": len(actions), "split": a.split, "rows": rows, "foot_lock": a.foot_lock, "rigid": a.rigid, "served": a.served, "smooth": a.smooth,
           "real_content_fmd": real_content_fmd,
           "real_content_fmd_reextracted": real_content_fmd_re if a.reextract else None, "fmd_reference": a.fmd_reference,
           "meta": bundle.denoiser_meta if hasattr(bundle, "denoiser_meta") else {}, "wall_s": time.time() - t0}
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
