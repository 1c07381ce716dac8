"""Train the physics-aware multi-condition latent denoiser (or one of its ablations / the baseline).

    python -m training.generator.train_diffusion --config full --out models/generator --steps 20000
    (--config no_contact | no_smooth | no_both | mcm_ldm; see training/generator/configs.py)

Needs the frozen ``<out>/vae.pt`` and ``<out>/style_encoder.pt``. Self-reconstruction training as in
MCM-LDM: the content window (root removed) -> VAE posterior mean = content condition; its normalised
dims 0:3 = trajectory; an exemplar window from ANOTHER clip of the same style -> frozen style encoder =
style condition; target x0 = VAE posterior mean of the content window. With ``--pair-prob p`` a share p of
the items takes the content condition from the same content performed in another style (paired transfer,
see ``StyleTransferDataset``), so the style condition carries what the content latent lacks. Loss = MSE(eps, eps_hat)
+ w_contact * L_contact + w_smooth * L_smooth, the physics terms computed on the decoded
x0_hat = (x_t - sqrt(1 - a_t) eps_hat) / sqrt(a_t) -> frozen decoder -> de-normalise -> J(.), weighted per
sample by alpha_bar_t (default) or 1[t < 300]. The style embedding is replaced by zeros with probability
p_drop (classifier-free guidance). Resumable; writes ``<out>/denoiser.pt`` (full) or
``<out>/denoiser_<config>.pt`` and ``<state-dir>/curves.csv``.
"""

from __future__ import annotations

import argparse
import sys
import time
import uuid
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from style_gen_node.diffusion import NoiseSchedule
from style_gen_node.models.common import checkpoint_payload, count_parameters
from style_gen_node.models.denoiser import Denoiser
from style_gen_node.models.style_encoder import StyleEncoder
from style_gen_node.models.vae import MotionVAE
from training import distributed
from training import datasets as TD
from human_motion import features as F
from style_gen_node.pipeline import STYLE_FILE, VAE_FILE, load_checkpoint, remove_root

from . import common as C
from . import physics as P
from .configs import VARIANTS, Variant, denoiser_config


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    C.add_run_args(p, state_dir=None, steps=20000, batch=32, lr=1e-4, val_every=1000, export_every=1000,
                   state_help="default runs/generator/diffusion_<config>")
    p.add_argument("--config", choices=sorted(VARIANTS), default="full")
    p.add_argument("--w-contact", type=float, default=None, help="override the config's weight")
    p.add_argument("--w-smooth", type=float, default=None)
    p.add_argument("--physics-weighting", choices=["alpha_bar", "threshold", "none"], default=None)
    p.add_argument("--p-drop", type=float, default=None)
    p.add_argument("--w-style", type=float, default=None, help="style loss weight on the decoded x0_hat (frozen style "
                   "encoder, not a judge); 0 = off")
    p.add_argument("--export", type=Path, default=None, help="write the loadable checkpoint here instead of "
                   "<out>/denoiser[_<config>].pt (lever trials beside the shipped set)")
    p.add_argument("--init", type=Path, default=None, help="start a fresh run from this loadable denoiser checkpoint "
                   "(fine-tuning; ignored when the state dir already holds a state)")
    p.add_argument("--ema", type=float, default=0.0,
                   help="keep an exponential moving average of the weights with this decay (e.g. 0.995) and export "
                        "it instead of the last step's weights; 0 = off")
    p.add_argument("--pair-prob", type=float, default=0.0,
                   help="share of training items whose content condition comes from the same content in another "
                        "style (the dataset docstring says why); 0 = pure self-reconstruction")
    return p.parse_args(argv)


class Frozen:
    """The frozen VAE + style encoder + statistics the denoiser trains against."""

    def __init__(self, vae: MotionVAE, enc: StyleEncoder, mean: torch.Tensor, std: torch.Tensor, stats: F.FeatureStats):
        self.vae, self.enc, self.mean, self.std, self.stats = vae.eval(), enc.eval(), mean, std, stats
        for m in (vae, enc):
            for p in m.parameters():
                p.requires_grad_(False)

    @torch.no_grad()
    def conditions(self, b: dict, device) -> dict:
        x, m = b["content"].to(device), b["mask"].to(device)
        # the content condition's window: another style's take of the same content for a paired item
        src, src_m = b.get("source", b["content"]).to(device), b.get("source_mask", b["mask"]).to(device)
        return {"x": x, "mask": m, "traj": b["traj"].to(device),
                "z0": self.vae.encode_mean(x, m),
                "content_latent": self.vae.encode_mean(remove_root(src, self.stats), src_m),
                "style": self.enc.embed(b["exemplar"].to(device), b["exemplar_mask"].to(device)),
                # the target window's own embedding: what the style loss pulls the decoded motion towards
                "style_target": self.enc.embed(x, m)}

    def joints(self, x_norm: torch.Tensor) -> torch.Tensor:
        return F.recover_from_ric(x_norm * self.std + self.mean)


def diffusion_loss(den: Denoiser, fz: Frozen, sched: NoiseSchedule, c: dict, v: Variant,
                   gen: torch.Generator | None = None, t: torch.Tensor | None = None) -> tuple[torch.Tensor, dict]:
    z0 = c["z0"]
    B, dev = z0.shape[0], z0.device
    if t is None:
        t = torch.randint(0, sched.num_train_timesteps, (B,), generator=gen).to(dev)
    noise = torch.randn(z0.shape, generator=gen).to(dev)
    drop = (torch.rand(B, generator=gen) < v.p_drop).to(dev)
    x_t = sched.q_sample(z0, t, noise)
    eps = den(x_t, t, c["content_latent"], c["traj"], c["mask"], c["style"], drop_style=drop)
    l_mse = torch.mean((eps - noise) ** 2)
    total = l_mse
    parts = {"mse": l_mse.item()}
    if v.decodes:
        ab = sched.alpha_bar(t)
        w = P.timestep_weight(ab, t, v.physics_weighting, v.physics_t_max)
        x0_hat = sched.predict_x0(x_t, t, eps)
        rec = fz.vae.decode(x0_hat, c["x"].shape[1], c["mask"])
    if v.physics:
        q_pred, q_ref = fz.joints(rec), fz.joints(c["x"])
        if v.w_contact > 0:
            lc = (w * P.contact_loss(q_pred, q_ref, c["mask"])).mean()
            total = total + v.w_contact * lc
            parts["contact"] = lc.item()
        if v.w_smooth > 0:
            ls = (w * P.smoothness_loss(q_pred, q_ref, c["mask"])).mean()
            total = total + v.w_smooth * ls
            parts["smooth"] = ls.item()
    if v.w_style > 0:
        # only where the style condition was given: a dropped item has no style to match
        keep = (~drop).to(w.dtype)
        cos = (fz.enc.embed(rec, c["mask"]) * c["style_target"]).sum(-1)
        l_style = (keep * w * (1.0 - cos)).sum() / keep.sum().clamp(min=1.0)
        total = total + v.w_style * l_style
        parts["style"] = l_style.item()
    parts["loss"] = total.item()
    return total, parts


def load_frozen(out: Path, device) -> tuple[Frozen, dict, dict]:
    v = load_checkpoint(out / VAE_FILE, "vae")
    s = load_checkpoint(out / STYLE_FILE, "style_encoder")
    for name, ck in (("vae", v), ("style encoder", s)):
        if not ck.get("trained"):
            print(f"[diffusion] WARNING: the {name} checkpoint is flagged untrained", flush=True)
    vae = MotionVAE.from_config_dict(v["config"])
    vae.load_state_dict(v["state_dict"])
    enc = StyleEncoder.from_config_dict(s["config"])
    enc.load_state_dict(s["state_dict"])
    stats = F.FeatureStats(np.asarray(v["stats_mean"], np.float64), np.asarray(v["stats_std"], np.float64))
    fz = Frozen(vae.to(device), enc.to(device), torch.as_tensor(stats.mean, dtype=torch.float32, device=device),
                torch.as_tensor(stats.std, dtype=torch.float32, device=device), stats)
    return fz, v, s


def export(a, variant: Variant, den: Denoiser, cfg, index, vck: dict, sck: dict, step: int, wall_s: float,
           vals: dict) -> Path:
    """Write the loadable checkpoint; called at every save so an interrupted run still ships its latest weights."""
    meta = {"steps": step, "batch": a.batch, "lr": a.lr, "size": a.size, "seed": a.seed,
            "train_wall_s": wall_s, "split_sha1": index.record()["sha1"],
            "params": count_parameters(den), "variant": asdict(variant), **vals}
    dev = next(den.parameters()).device
    payload = checkpoint_payload("denoiser", den.cpu(), cfg, trained=step > 0, uid=uuid.uuid4().hex, meta=meta,
                                 vae_uid=vck["uid"], style_encoder_uid=sck["uid"])
    den.to(dev)
    payload["state_dict"] = C.half_weights(payload["state_dict"])
    out = a.export or a.out / variant.out_file
    C.atomic_save(payload, out)
    return out


def export_averaged(a, variant: Variant, den: Denoiser, ema, cfg, index, vck: dict, sck: dict, step: int,
                    wall_s: float, vals: dict) -> Path:
    """``export`` of the weight average when one is kept (its decay in the meta), else of the weights."""
    if ema is None:
        return export(a, variant, den, cfg, index, vck, sck, step, wall_s, vals)
    with ema.applied(den):
        return export(a, variant, den, cfg, index, vck, sck, step, wall_s, {**vals, "ema": ema.decay})


def resume(state: Path, den: Denoiser, opt, device, vae_uid: str) -> tuple[int, dict]:
    """Continue from ``state`` only if it was trained against this VAE: a denoiser state of another latent
    would either not load (other shape) or silently learn on top of a meaningless start."""
    if state.is_file():
        st = torch.load(state, map_location="cpu", weights_only=True)
        old = st.get("extra", {}).get("vae_uid")
        if old is not None and old != vae_uid:
            raise SystemExit(f"{state} was trained against another VAE (uid {old}, now {vae_uid}): "
                             f"pass a new --state-dir or remove it to start over")
        try:
            return C.load_state(state, den, opt, device)
        except RuntimeError as e:
            raise SystemExit(f"{state} does not fit this denoiser ({str(e).splitlines()[0]}): "
                             f"pass a new --state-dir or remove it to start over") from e
    return C.load_state(state, den, opt, device)


def main(argv=None) -> int:
    a = parse_args(argv)
    torch.set_num_threads(a.threads)
    C.seed_everything(a.seed)
    # under torchrun: one rank per process, --batch items each (the global batch is batch x ranks), gradients
    # averaged (training/distributed.py); rank 0 alone logs, saves and exports
    d = distributed.init(C.select_device(a.device))
    device = distributed.device_for(C.select_device(a.device))
    t_start = time.time()
    variant = VARIANTS[a.config]
    over = {k: val for k, val in (("w_contact", a.w_contact), ("w_smooth", a.w_smooth),
                                  ("physics_weighting", a.physics_weighting), ("p_drop", a.p_drop),
                                  ("w_style", a.w_style)) if val is not None}
    variant = replace(variant, **over)
    state_dir = a.state_dir or Path(f"runs/generator/diffusion_{variant.name}")
    fz, vck, sck = load_frozen(a.out, device)
    index = C.load_index(a.data, a.seed, a.cache)
    W = fz.vae.cfg.max_frames
    train_ds = TD.StyleTransferDataset(index, "train", window=W, exemplar_len=fz.enc.cfg.window, stats=fz.stats,
                                      target="same", seed=a.seed, pair_prob=a.pair_prob)
    val_ds = TD.StyleTransferDataset(index, "val", window=W, exemplar_len=fz.enc.cfg.window, stats=fz.stats,
                                    target="same", exemplar_split="val", random_crop=False, seed=a.seed)
    cfg = denoiser_config(a.size, fz.vae.cfg, fz.enc.cfg.embed_dim, variant)
    den = Denoiser(cfg).to(device)
    sched = NoiseSchedule()
    opt = torch.optim.AdamW(den.parameters(), lr=a.lr, weight_decay=1e-4)
    state = state_dir / "last.pt"
    step, extra = resume(state, den, opt, device, vck["uid"])
    if step == 0 and a.init is not None:
        ick = load_checkpoint(a.init, "denoiser")
        if ick.get("vae_uid") != vck["uid"] or ick.get("style_encoder_uid") != sck["uid"]:
            raise SystemExit(f"--init {a.init} was trained against another VAE / style encoder")
        den.load_state_dict({k: v.float() for k, v in ick["state_dict"].items()})
        extra = {"init": str(a.init), "init_steps": int(ick.get("meta", {}).get("steps", 0))}
        print(f"[diffusion:{variant.name}] fine-tuning from {a.init} ({extra['init_steps']} steps)", flush=True)
    init_rec = {k: extra[k] for k in ("init", "init_steps") if k in extra}
    wall0 = float(extra.get("wall_s", 0.0))
    # the step from which items were paired (a run may switch pairing on when it resumes)
    pair_from = extra.get("pair_from_step")
    if a.pair_prob > 0 and pair_from is None:
        pair_from = step
    schedule = {"pair_prob": a.pair_prob, "pair_from_step": pair_from, **init_rec}
    distributed.broadcast_module(den)
    ema = C.Ema(den, a.ema) if a.ema > 0 else None
    if ema is not None and "ema" in extra:
        ema.load_state_dict(extra["ema"])
    elif ema is not None and step:
        print(f"[diffusion:{variant.name}] the state has no weight average yet: it starts from step {step}", flush=True)
    extra.pop("ema", None)
    if step and d.is_main:
        print(f"[diffusion:{variant.name}] resuming from {state} at step {step}", flush=True)
    if d.is_main:
        print(f"[diffusion:{variant.name}] {count_parameters(den) / 1e6:.2f} M parameters, fusion {cfg.fusion}, "
              f"{len(train_ds)} clips, device {device}, variant {asdict(variant)}"
              + (f", {d.world} ranks x batch {a.batch}" if d.enabled else ""), flush=True)
    log = C.CurveLog(state_dir / "curves.csv", ["loss", "mse", "contact", "smooth", "style", "val_mse"], step)
    prog = C.Progress(f"diffusion:{variant.name}", a.steps, step, a.log_every)
    gen = torch.Generator().manual_seed(a.seed * 1000 + step + 7919 * d.rank)
    # fixed validation batch and timesteps
    vb = C.collate([val_ds[i] for i in range(min(len(val_ds), 64))])
    vcond = fz.conditions(vb, device)
    vt = torch.linspace(0, sched.num_train_timesteps - 1, vcond["z0"].shape[0]).long().to(device)

    def batch_loss(step: int):
        train_ds.set_epoch(step)
        rng = np.random.default_rng([a.seed, step, d.rank] if d.enabled else [a.seed, step])
        b = C.collate([train_ds[int(i)] for i in rng.integers(0, len(train_ds), a.batch)])
        return diffusion_loss(den, fz, sched, fz.conditions(b, device), variant, gen)

    def validate() -> dict:
        den.eval()
        with torch.no_grad():
            _, vp = diffusion_loss(den, fz, sched, vcond, replace(variant, p_drop=0.0),
                                   torch.Generator().manual_seed(123), t=vt)
        den.train()
        return {"val_mse": vp["mse"]}

    out, _ = C.train_loop(
        a, den, opt, step, state, wall0, batch_loss, validate, log, prog,
        lambda s, v, w: export_averaged(a, variant, den, ema, cfg, index, vck, sck, s, w, {**v, **schedule}),
        save_extra=lambda: {"vae_uid": vck["uid"], **schedule, **({"ema": ema.state_dict()} if ema else {})},
        after_backward=lambda: distributed.average_gradients(den),
        after_step=(lambda: ema.update(den)) if ema is not None else None, main=d.is_main)
    if not d.is_main:
        return 0
    print(f"[diffusion:{variant.name}] wrote {out} ({time.time() - t_start:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
