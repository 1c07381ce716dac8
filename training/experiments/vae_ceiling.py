"""How much style and content the VAE keeps: the ceiling of any denoiser's SRA / CRA.

    python -m training.experiments.vae_ceiling --vae models/generator/vae.pt --split test

The evaluation network's style and content accuracy on the split's clips (>= 3 s, first 10 s) and on their
VAE reconstructions (posterior mean, decoded to the same length), beside the kinematics the generation table
reports (FSF, A_pos, J_pos, foot-contact fraction, floor-aligned) and the joint error of the reconstruction.
A generated motion is a decoded latent, so it cannot be more recognisable, or keep more foot contacts, than
the reconstruction of a real clip. Needs only the VAE checkpoint (so a new VAE is judged before any denoiser
is trained on it).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.experiments.vae_ceiling", description=__doc__.splitlines()[0])
    ap.add_argument("--vae", type=Path, default=Path("models/generator/vae.pt"))
    ap.add_argument("--eval-net", type=Path, default=Path("models/eval/motion_eval_net.pt"))
    ap.add_argument("--split", default="test")
    ap.add_argument("--dataset", default=None, help="one data set only (e.g. dataset-2, the primary protocol's)")
    ap.add_argument("--data", default=None)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    import torch

    import numpy as np

    from human_motion import eval_nets as E
    from human_motion import features as F
    from style_gen_node.pipeline import load_checkpoint, vae_from_checkpoint

    from training.generator import common as C
    from training.generator.scores import kinematic_scores

    torch.set_num_threads(a.threads)
    index = C.load_index(a.data, 0)
    vae, stats = vae_from_checkpoint(load_checkpoint(a.vae, "vae"))
    vae.eval()
    net, ck = E.load_eval_net(a.eval_net)
    styles, contents = list(ck["styles"]), list(ck["contents"])
    clips = [c for c in index.clips(a.split) if index.data(c).features.shape[0] >= 60
             and (a.dataset is None or c.dataset == a.dataset)]
    real, rec, joints = [], [], {"real": [], "vae_reconstruction": []}
    for c in clips:
        f = index.data(c).features[:vae.cfg.max_frames]
        x = torch.as_tensor(stats.normalize(np.asarray(f, np.float64)), dtype=torch.float32)[None]
        with torch.no_grad():
            r = stats.denormalize(vae.decode(vae.encode_mean(x), x.shape[1])[0].numpy().astype(np.float64))
        real.append(f)
        rec.append(r)
        joints["real"].append(F.joints_from_features(f))
        joints["vae_reconstruction"].append(F.joints_from_features(r))
    joint_err = [float(np.linalg.norm(jr - jf, axis=-1).mean())
                 for jr, jf in zip(joints["vae_reconstruction"], joints["real"])]
    sl = [styles.index(c.style) for c in clips]
    cl = [contents.index(c.content) for c in clips]
    out = {"clips": len(clips), "split": a.split}
    # FMD against the train split's clips of the same data sets (lever_eval's reference): a generated set cannot be
    # closer to real motion than the reconstructions of real clips are
    sets = {c.dataset for c in clips}
    ref = [index.data(c).features[:vae.cfg.max_frames] for c in index.clips("train")
           if c.dataset in sets and index.data(c).features.shape[0] >= 60]
    ref_emb = E.score_clips(net, ref)["embedding"]
    for name, feats in (("real", real), ("vae_reconstruction", rec)):
        o = E.score_clips(net, feats)
        kin = kinematic_scores(joints[name])
        out[name] = {"style_accuracy": E.accuracy(o["style_logits"], sl),
                     "content_accuracy": E.accuracy(o["content_logits"], cl), "FMD_vs_train": E.fmd(o["embedding"], ref_emb),
                     **kin}
        print(f"{name}: style accuracy {out[name]['style_accuracy']:.3f}, content accuracy "
              f"{out[name]['content_accuracy']:.3f}, FMD vs train {out[name]['FMD_vs_train']:.0f}, FSF {kin['FSF']:.4f}, A_pos {kin['A_pos']:.3f}, "
              f"J_pos {kin['J_pos']:.3f}, contact fraction {kin['contact_fraction']:.3f} ({len(clips)} {a.split} clips)")
    out["vae_reconstruction"]["joint_error_m"] = float(np.mean(joint_err))
    print(f"reconstruction joint error {np.mean(joint_err) * 100:.1f} cm (root included)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
