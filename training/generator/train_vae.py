"""Train the motion VAE (SmoothL1 features + SmoothL1 joints via J(.) + KL), then freeze it.

    python -m training.generator.train_vae --out models/generator --steps 20000

Data: random 40-200-frame windows of the training split (normalised with its statistics). Resumable:
the state is saved every ``--save-every`` steps to ``--state-dir`` and the same command continues.
Writes ``<out>/vae.pt`` (config, weights, feature statistics, ``trained``, ``uid``, meta) and
``<state-dir>/curves.csv``.
"""

from __future__ import annotations

import argparse
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import torch

from style_gen_node.models.common import checkpoint_payload, count_parameters
from style_gen_node.models.vae import MotionVAE, kl_divergence
from human_motion import features as F
from style_gen_node.pipeline import VAE_FILE

from . import common as C
from . import physics as P
from .configs import SIZES


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    C.add_run_args(p, state_dir=Path("runs/generator/vae"), steps=20000, batch=32, lr=2e-4, val_every=1000, export_every=0)
    p.add_argument("--min-len", type=int, default=40)
    p.add_argument("--w-rec", type=float, default=1.0)
    p.add_argument("--w-joint", type=float, default=1.0)
    p.add_argument("--w-kl", type=float, default=1e-4)
    p.add_argument("--w-vel", type=float, default=0.0,
                   help="L1 on joint velocities of J(x) (m/frame): keeps stance feet still, which the "
                        "feature loss alone smooths into gliding")
    p.add_argument("--w-contact", type=float, default=0.0,
                   help="the diffusion's contact loss (training/generator/physics.py) on J(reconstruction) against "
                        "the input's stance frames: a decoder that cannot plant a stance foot caps every denoiser's FSF")
    return p.parse_args(argv)


def vae_loss(vae: MotionVAE, x: torch.Tensor, mask: torch.Tensor, mean: torch.Tensor, std: torch.Tensor,
             w_rec: float = 1.0, w_joint: float = 1.0, w_kl: float = 1e-4, w_vel: float = 0.0,
             w_contact: float = 0.0) -> tuple[torch.Tensor, dict]:
    rec, mu, logvar = vae(x, mask)
    l_rec = C.masked_smooth_l1(rec, x, mask)
    j_rec = F.recover_from_ric(rec * std + mean)
    j_ref = F.recover_from_ric(x * std + mean)
    l_joint = C.masked_smooth_l1(j_rec, j_ref, mask)
    l_kl = kl_divergence(mu, logvar)
    total = w_rec * l_rec + w_joint * l_joint + w_kl * l_kl
    parts = {"rec": l_rec.item(), "joint": l_joint.item(), "kl": l_kl.item()}
    if w_vel > 0:
        both = (mask[:, 1:] & mask[:, :-1]).to(j_rec.dtype)
        dv = ((j_rec[:, 1:] - j_rec[:, :-1]) - (j_ref[:, 1:] - j_ref[:, :-1])).abs().mean((-1, -2))
        l_vel = (dv * both).sum() / both.sum().clamp_min(1.0)
        total = total + w_vel * l_vel
        parts["vel"] = l_vel.item()
    if w_contact > 0:
        l_con = P.contact_loss(j_rec, j_ref, mask).mean()
        total = total + w_contact * l_con
        parts["contact"] = l_con.item()
    return total, {"loss": total.item(), **parts}


@torch.no_grad()
def evaluate(vae: MotionVAE, sampler: C.WindowSampler, mean, std, device, batches: int = 4, batch: int = 32) -> dict:
    vae.eval()
    from human_motion import metrics as M

    errs, feats, contact = [], [], []
    for i in range(batches):
        x, m = sampler.batch(10_000_000 + i, batch)
        x, m = x.to(device), m.to(device)
        rec = vae.decode(vae.encode_mean(x, m), x.shape[1], m)
        d = (F.recover_from_ric(rec * std + mean) - F.recover_from_ric(x * std + mean)).norm(dim=-1).mean(-1)
        errs.append((d * m).sum().item() / m.sum().item())
        feats.append(((rec - x).abs().mean(-1) * m).sum().item() / m.sum().item())
        for k in range(x.shape[0]):  # foot-contact frames (paper rule) kept by the reconstruction
            n = int(m[k].sum())
            jr = F.recover_from_ric(rec[k:k + 1, :n] * std + mean)[0].cpu().numpy()
            contact.append(M.contact_frames(jr[:, list(M.FEET)] - [0, jr[:, list(M.FEET), 1].min(), 0], "y").mean())
    vae.train()
    return {"val_joint_err_cm": 100 * float(np.mean(errs)), "val_feat_l1": float(np.mean(feats)),
            "val_contact_frac": float(np.mean(contact))}


def export(a, vae: MotionVAE, cfg, stats, index, step: int, wall_s: float, vals: dict) -> Path:
    """The loadable checkpoint (a new uid each time: denoisers trained on an older export refuse to load)."""
    meta = {"steps": step, "batch": a.batch, "lr": a.lr, "size": a.size, "seed": a.seed,
            "w_joint": a.w_joint, "w_vel": a.w_vel, "w_kl": a.w_kl, "w_contact": a.w_contact,
            "train_wall_s": wall_s, "split_sha1": index.record()["sha1"],
            "params": count_parameters(vae), **vals}
    dev = next(vae.parameters()).device
    payload = checkpoint_payload("vae", vae.cpu(), cfg, trained=step > 0, uid=uuid.uuid4().hex, meta=meta,
                                 stats_mean=torch.as_tensor(stats.mean), stats_std=torch.as_tensor(stats.std))
    vae.to(dev)
    payload["state_dict"] = C.half_weights(payload["state_dict"])
    C.atomic_save(payload, a.out / VAE_FILE)
    return a.out / VAE_FILE


def main(argv=None) -> int:
    a = parse_args(argv)
    device, t_start = C.start_run(a)
    index = C.load_index(a.data, a.seed, a.cache)
    stats = index.feature_stats("train")
    cfg = SIZES[a.size]["vae"]
    train = C.WindowSampler([index.data(c).features for c in index.clips("train")], stats, cfg.max_frames, a.min_len, a.seed)
    val = C.WindowSampler([index.data(c).features for c in index.clips("val")], stats, cfg.max_frames, a.min_len, a.seed + 1)
    mean = torch.as_tensor(stats.mean, dtype=torch.float32, device=device)
    std = torch.as_tensor(stats.std, dtype=torch.float32, device=device)
    vae = MotionVAE(cfg).to(device)
    opt = torch.optim.AdamW(vae.parameters(), lr=a.lr, weight_decay=1e-4)
    state = a.state_dir / "last.pt"
    try:
        step, extra = C.load_state(state, vae, opt, device)
    except RuntimeError as e:
        raise SystemExit(f"{state} does not fit the '{a.size}' VAE ({str(e).splitlines()[0]}): pass another "
                         f"--state-dir or remove it to start over") from e
    wall0 = float(extra.get("wall_s", 0.0))
    shipped = a.out / VAE_FILE
    if step >= a.steps and shipped.is_file() and \
            torch.load(shipped, map_location="cpu", weights_only=True).get("meta", {}).get("steps") == step:
        # re-exporting would give the same weights a new uid and orphan every denoiser trained on them
        print(f"[vae] {shipped} is already at step {step} (--steps {a.steps}): nothing to do", flush=True)
        return 0
    if step:
        print(f"[vae] resuming from {state} at step {step}", flush=True)
    print(f"[vae] {count_parameters(vae) / 1e6:.2f} M parameters, {len(train.x)} training clips, device {device}", flush=True)
    log = C.CurveLog(a.state_dir / "curves.csv", ["loss", "rec", "joint", "kl", "vel", "contact", "val_joint_err_cm", "val_feat_l1",
                                                   "val_contact_frac"], step)
    prog = C.Progress("vae", a.steps, step, a.log_every)
    def batch_loss(step: int):
        x, m = train.batch(step, a.batch)
        return vae_loss(vae, x.to(device), m.to(device), mean, std, a.w_rec, a.w_joint, a.w_kl, a.w_vel, a.w_contact)

    out, vals = C.train_loop(a, vae, opt, step, state, wall0, batch_loss, lambda: evaluate(vae, val, mean, std, device),
                             log, prog, lambda s, v, w: export(a, vae, cfg, stats, index, s, w, v))
    print(f"[vae] wrote {out}: {vals} ({time.time() - t_start:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
