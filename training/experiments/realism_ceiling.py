"""Where the generated motion stops looking like mocap: the realism of each stage, on the test split's actions.

    python -m training.experiments.realism_ceiling --split test --actions 64 [--out reports/evaluation/realism_ceiling.json]

For dataset-2 actions (a content clip, an exemplar of another style, and the real clip of the same content in the
exemplar's style: the oracle), the judges' Fréchet motion distance (FMD: the Fréchet distance between the Gaussians
fitted to two sets of judge embeddings) between sets, with the kinematics beside it (bone-length variation: each
bone's standard deviation over a motion's frames, mean over the 21 bones; J_pos: mean jerk of the joint positions;
FSF: foot skating):

- the real content clips and the oracle clips (a change of performer and style, no model: the reference scale);
- the VAE alone: each content clip encoded (posterior mean) and decoded, against its content clips;
- the served motion at lambda 0 (the product sampler: from the content's latent noised to 0.75) against the content
  clips, decoded as it leaves the denoiser and as served (rigid skeleton and foot lock: ``Sampler.finish``);
- the served motion at lambda 1 against the oracle clips, the same two ways.

Walking contents and every content apart. The issue's targets read: lambda 0 to the contents <= 0.5 x the oracle's
FMD to the contents; lambda 1 to the oracle <= 1.5 x the same.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.experiments.realism_ceiling", description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="test")
    ap.add_argument("--actions", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-ramp", action="store_true", help="serve lambda 0 from the start 0.75 too (start_ramp 0)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    import torch

    from human_motion import eval_nets as E
    from human_motion.features import joints_from_features
    from style_gen_node.pipeline import PRODUCT_SAMPLER, GeneratorBundle
    from styleg1_common.paths import JUDGES
    from training.generator import common as C
    from training.generator.lever_eval import bone_length_std_mm
    from training.generator.protocol import WALKING, generate_set, select_actions
    from training.generator.scores import kinematic_scores

    torch.set_num_threads(a.threads)
    t0 = time.time()
    index = C.load_index(None, 0, None)
    bundle = GeneratorBundle.load()
    judges = [E.load_eval_net(p)[0] for p in JUDGES]
    clips = {(c.content, c.style): c for split in ("test", "val", "train") for c in index.clips(split)
             if c.dataset == "dataset-2"}
    pool = select_actions(index, 4 * a.actions, a.seed, split=a.split, dataset="dataset-2")
    actions, oracles = [], []
    for x in pool:  # the actions that have an oracle clip (the same content in the target style)
        o = clips.get((x.content_label, x.target_style))
        if o is not None and len(actions) < a.actions:
            actions.append(x)
            oracles.append(o)
    content = [index.data(x.content).features[:x.frames] for x in actions]
    oracle = [index.data(o.key).features[:x.frames] for o, x in zip(oracles, actions)]
    vae = bundle.vae
    recon = []
    for f in content:
        x = bundle.normalize(f)[None]
        with torch.no_grad():
            r = vae.decode(vae.encode_mean(x.to(bundle.device)), x.shape[1])
        recon.append(bundle.stats.denormalize(r)[0].cpu().numpy().astype(np.float32))
    served_sampler = dataclasses.replace(PRODUCT_SAMPLER, ramp=0.0) if a.no_ramp else PRODUCT_SAMPLER
    raw = dataclasses.replace(served_sampler, foot_lock=False, rigid=False, smooth=0.0)  # as decoded
    sets = {"content": content, "oracle": oracle, "vae_reconstruction": recon}
    for lam in (0.0, 1.0):
        gen = generate_set(bundle, index, actions, lam, None, sampler=raw)
        sets[f"lambda{lam:g}_decoded"] = [g["features"] for g in gen]
        served = [served_sampler.finish(torch.as_tensor(g["features"])[None].double(),
                                         torch.as_tensor(g["joints"])[None].double()) for g in gen]
        sets[f"lambda{lam:g}_served"] = [f[0].numpy().astype(np.float32) for f, _ in served]
    pairs = [("oracle", "content"), ("vae_reconstruction", "content"), ("lambda0_decoded", "content"),
             ("lambda0_served", "content"), ("lambda1_decoded", "oracle"), ("lambda1_served", "oracle"),
             ("lambda1_served", "content")]
    groups = {"walking": [i for i, x in enumerate(actions) if x.content_label in WALKING],
              "all": list(range(len(actions)))}
    emb = {name: [E.score_clips(net, feats)["embedding"] for net in judges] for name, feats in sets.items()}
    res: dict = {"split": a.split, "actions": len(actions), "walking_actions": len(groups["walking"]),
                 "judges": [str(p) for p in JUDGES], "fmd": {}, "kinematics": {}}
    for g, idx in groups.items():
        res["fmd"][g] = {f"{p} vs {q}": [E.fmd(emb[p][k][idx], emb[q][k][idx]) for k in range(len(judges))]
                         for p, q in pairs}
        res["kinematics"][g] = {}
        for name, feats in sets.items():
            joints = [joints_from_features(np.asarray(feats[i], np.float64)) for i in idx]
            res["kinematics"][g][name] = {**kinematic_scores(joints),
                                          "bone_length_std_mm": float(np.mean([bone_length_std_mm(j) for j in joints]))}
        ref = res["fmd"][g]["oracle vs content"]
        print(f"[realism] {g} ({len(idx)} actions); FMD judge 1 / judge 2; x = the oracle's FMD to the contents")
        for key, v in res["fmd"][g].items():
            print(f"  {key:34s} {v[0]:7.0f} / {v[1]:6.0f}   ({v[0] / ref[0]:.2f}x / {v[1] / ref[1]:.2f}x)")
        for name, k in res["kinematics"][g].items():
            print(f"  {name:20s} bone-length std {k['bone_length_std_mm']:.2f} mm, J_pos {k['J_pos']:.3f}, "
                  f"FSF {k['FSF']:.4f}")
    res["wall_s"] = time.time() - t0
    if a.out:
        a.out.write_text(json.dumps(res, indent=1))
    print(f"[realism] {time.time() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
