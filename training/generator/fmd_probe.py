"""Probe where the generator's FMD is lost (validation split only; nothing here is used by the node).

    python -m training.generator.fmd_probe --split val --actions 48 --threads 1 --mode all --out runs/fmd_probe/probe.json

Modes: schedule (print the DDIM schedule), stats (latent statistics: real vs sampled), onestep (noise real
latents to t, predict x0 in one step, decode), sdedit (DDIM from the noised content latent at t_start),
sampler (sampler variants from pure noise: spacing, scale), all.
Every generated set uses the protocol's actions (content x exemplar of another style x seed), the same
start noise per action, and is scored like lever_eval (SRA / leakage / CRA / FMD vs the train split's real
dataset-2 clips, FSF).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch


def build(a):
    from human_motion import eval_nets as E
    from style_gen_node.pipeline import GeneratorBundle

    from . import common as C
    from .protocol import select_actions

    index = C.load_index(None, 0, None)
    actions = select_actions(index, a.actions, a.seed, split=a.split, dataset="dataset-2")
    bundle = GeneratorBundle.load(a.model_dir, denoiser_file=a.denoiser)
    net, ck = E.load_eval_net(a.eval_net)
    real = [index.data(c).features for c in index.clips("train") if c.dataset == "dataset-2"
            and index.data(c).features.shape[0] >= 60]
    real_emb = E.score_clips(net, real)["embedding"]
    return index, actions, bundle, net, ck, real_emb


class Probe:
    def __init__(self, a):
        self.a = a
        self.index, self.actions, self.b, self.net, self.ck, self.real_emb = build(a)
        b = self.b
        self.sched = b.schedule
        self.x, self.emb, self.own_emb, self.noise = [], [], [], []
        for act in self.actions:
            x = b.normalize(self.index.data(act.content).features[:act.frames])[None]
            self.x.append(x)
            self.emb.append(b.style_embedding(b.normalize(self.index.data(act.exemplar).features))[None])
            self.own_emb.append(b.style_embedding(x[0])[None])
            g = torch.Generator().manual_seed(int(act.seed))
            self.noise.append(torch.randn(1, b.denoiser.cfg.latent_tokens, b.denoiser.cfg.latent_dim, generator=g))
        with torch.no_grad():
            self.z0 = [b.vae.encode_mean(x) for x in self.x]  # full (root kept) latent: the training target space
            self.cl = [b.content_latent(x) for x in self.x]  # root-removed content condition
        self.rows = []
        self.trace = None

    # ------------------------------------------------------------------ scoring
    def score(self, name: str, feats: list[np.ndarray], t0: float, **extra) -> dict:
        from human_motion import features as F

        from .scores import kinematic_scores, recognition_scores

        r = recognition_scores(self.net, self.ck, feats, self.actions, self.real_emb)
        joints = [F.recover_from_ric(torch.as_tensor(f)).numpy() for f in feats]
        k = kinematic_scores(joints)
        row = {"what": name, "FMD": r["FMD"], "SRA": r["SRA"], "leakage": r["SRA_content_style"], "CRA": r["CRA"],
               "FSF": k["FSF"], "contact": k["contact_fraction"], "wall_s": time.time() - t0, **extra}
        self.rows.append(row)
        print(f"[probe] {name:58s} FMD {row['FMD']:6.0f} SRA {100 * row['SRA']:5.1f} leak {100 * row['leakage']:5.1f} "
              f"CRA {100 * row['CRA']:5.1f} FSF {row['FSF']:.4f} contact {row['contact']:.2f} ({row['wall_s']:.0f} s)",
              flush=True)
        return row

    root_dims: tuple = ()  # raw feature dims copied from the content clip after decoding (trajectory override)

    def decode(self, z: torch.Tensor, i: int) -> np.ndarray:
        T = self.x[i].shape[1]
        with torch.no_grad():
            f = self.b.stats.denormalize(self.b.vae.decode(z, T))[0].numpy().astype(np.float32)
        if self.root_dims:
            real = self.index.data(self.actions[i].content).features[:T]
            d = list(self.root_dims)
            f[:, d] = real[:, d]
        return f

    def cond(self, i: int, own_style: bool = False):
        x = self.x[i]
        from style_gen_node.pipeline import trajectory

        return self.b.denoiser.encode_conditions(self.cl[i], trajectory(x), None,
                                                 self.own_emb[i] if own_style else self.emb[i])

    # ------------------------------------------------------------------ a general DDIM sampler
    @torch.no_grad()
    def sample(self, i: int, ts: list[int], guidance: float, x_init: torch.Tensor, own_style: bool = False,
               final_x0: bool = False, clip: float | None = None, eta: float = 0.0, gen=None,
               pad_fix: bool = False, rescale: bool = False, struct_t: int | None = None,
               struct_w: float = 1.0) -> torch.Tensor:
        """DDIM over descending timesteps ``ts``; the step after ts[k] goes to ts[k+1] (alpha_bar 1 after the last)."""
        from style_gen_node.diffusion import branches_for, guide

        den = self.b.denoiser
        cond = self.cond(i, own_style)
        br = branches_for(guidance)
        if hasattr(den, "set_traj"):
            from style_gen_node.pipeline import trajectory
            den.set_traj(trajectory(self.x[i]), None, rows=2 if br == "both" else 1)
        plan = den.plan(cond, torch.as_tensor(ts, dtype=torch.int64), br)
        ac = self.sched.alphas_cumprod
        x = x_init.clone()
        x0 = x
        for n, t in enumerate(ts):
            if br == "both":
                e = den.step(plan, n, torch.cat([x, x]))
                eps = guide(e[:1], e[1:], guidance)
            else:
                eps = den.step(plan, n, x)
            ab = float(ac[t])
            abp = float(ac[ts[n + 1]]) if n + 1 < len(ts) else 1.0
            x0 = (x - (1 - ab) ** 0.5 * eps) / ab ** 0.5
            if struct_t is not None and t >= struct_t:
                # content-structure guidance: x0_hat's per-dim clip statistics (style) on the content latent's
                # normalised temporal pattern (timing / steps), blended by struct_w; eps re-derived
                nv = token_valid(self.x[i].shape[1], x.shape[1])
                zc = self.z0[i][:, :nv]
                v = x0[:, :nv]
                pat = (zc - zc.mean(1, keepdim=True)) / zc.std(1, keepdim=True).clamp(min=1e-3)
                tgt = pat * v.std(1, keepdim=True) + v.mean(1, keepdim=True)
                x0 = x0.clone()
                x0[:, :nv] = v + struct_w * (tgt - v)
                eps = (x - ab ** 0.5 * x0) / (1 - ab) ** 0.5
            if self.trace is not None:
                self.trace.setdefault(n, []).append(x0.clone())
            if pad_fix:  # tokens past the clip's end are exactly 0 in every training target: inpaint them
                nv = token_valid(self.x[i].shape[1], x.shape[1])
                x0[:, nv:] = 0.0
                eps = (x - ab ** 0.5 * x0) / (1 - ab) ** 0.5
            if clip is not None:
                x0 = x0.clamp(-clip, clip)
                eps = (x - ab ** 0.5 * x0) / (1 - ab) ** 0.5
            if eta > 0 and n + 1 < len(ts):
                sig = eta * ((1 - abp) / (1 - ab) * (1 - ab / abp)) ** 0.5
                x = abp ** 0.5 * x0 + max(1 - abp - sig ** 2, 0) ** 0.5 * eps + sig * torch.randn(x.shape, generator=gen)
            else:
                x = abp ** 0.5 * x0 + (1 - abp) ** 0.5 * eps
        return x0 if final_x0 else x

    def run_set(self, name: str, ts_fn, guidance: float, start: str = "noise", t_start: int | None = None,
                **kw) -> dict:
        """start: 'noise' (pure N(0, I)), 'content' (q_sample of the content's latent at t_start)."""
        t0 = time.time()
        feats, zs = [], []
        for i in range(len(self.actions)):
            ts = ts_fn()
            if start == "noise":
                xi = self.noise[i]
            else:
                ab = float(self.sched.alphas_cumprod[ts[0]])
                zsrc = self.z0[i] if start == "content" else self.zex_tiled[i]
                xi = ab ** 0.5 * zsrc + (1 - ab) ** 0.5 * self.noise[i]
            gen = torch.Generator().manual_seed(int(self.actions[i].seed) + 1)
            z = self.sample(i, ts, guidance, xi, gen=gen, **kw)
            zs.append(z)
            feats.append(self.decode(z, i))
        self.last_z = zs
        return self.score(name, feats, t0, guidance=guidance)


# ---------------------------------------------------------------------- timestep lists
def leading(sched, steps: int) -> list[int]:
    return sched.ddim_timesteps(steps).tolist()


def trailing(sched, steps: int) -> list[int]:
    T = sched.num_train_timesteps
    return [int(round(T - k * T / steps)) - 1 for k in range(steps)]


def from_tstart(sched, steps: int, t_start: int) -> list[int]:
    """The leading schedule's steps below t_start, with t_start itself first."""
    ts = [t for t in leading(sched, steps) if t < t_start]
    return [t_start] + ts


def token_valid(T: int, S: int, patch: int = 8) -> int:
    return min(S, -(-T // patch))


def latent_stats(p: Probe, sets: dict[str, list[torch.Tensor]]) -> dict:
    """Per-dim mean/std over valid tokens (tokens covering real frames) of each latent set."""
    out = {}
    for name, zs in sets.items():
        v = torch.cat([z[0, :token_valid(p.x[i].shape[1], z.shape[1])] for i, z in enumerate(zs)])  # (N, 16)
        pad = [z[0, token_valid(p.x[i].shape[1], z.shape[1]):] for i, z in enumerate(zs)]
        pad = torch.cat(pad) if any(len(q) for q in pad) else torch.zeros(0, v.shape[1])
        # temporal smoothness: mean |z_k+1 - z_k| over valid tokens
        dif = torch.cat([(z[0, 1:token_valid(p.x[i].shape[1], z.shape[1])] - z[0, :token_valid(p.x[i].shape[1], z.shape[1]) - 1]).abs()
                         for i, z in enumerate(zs)])
        out[name] = {"mean": v.mean(0).tolist(), "std": v.std(0).tolist(), "overall_std": float(v.std()),
                     "rms": float(v.pow(2).mean().sqrt()), "token_norm": float(v.norm(dim=-1).mean()),
                     "pad_rms": float(pad.pow(2).mean().sqrt()) if len(pad) else 0.0, "n_tokens": int(len(v)),
                     "temporal_absdiff": float(dif.mean())}
        s = out[name]
        print(f"[stats] {name:28s} overall std {s['overall_std']:.3f} rms {s['rms']:.3f} token norm {s['token_norm']:.2f} "
              f"pad rms {s['pad_rms']:.3f} |dz_k| {s['temporal_absdiff']:.3f}  per-dim std "
              + " ".join(f"{q:.2f}" for q in s['std']), flush=True)
        print(f"[stats] {'':28s} per-dim mean " + " ".join(f"{q:+.2f}" for q in s['mean']), flush=True)
    return out


# ---------------------------------------------------------------------- short retraining trial: time-aligned trajectory
def traj_tokens(traj: torch.Tensor, mask: torch.Tensor | None, S: int = 25, patch: int = 8) -> torch.Tensor:
    """(B, T, 3) normalised root channels -> (B, S, 3 * patch): token k holds frames [8k, 8k + 8), like the aligned VAE."""
    B, T, _ = traj.shape
    if mask is None:
        mask = torch.ones(B, T, dtype=torch.bool, device=traj.device)
    x = traj * mask[..., None].to(traj.dtype)
    full = S * patch
    if T < full:
        x = torch.cat([x, x.new_zeros(B, full - T, 3)], dim=1)
    return x[:, :full].reshape(B, S, 3 * patch)


def make_aligned_traj_denoiser(cfg):
    import torch.nn as nn

    from style_gen_node.models.denoiser import Denoiser

    class AlignedTrajDenoiser(Denoiser):
        """The shipped denoiser + the trajectory added to each latent token's input, time-aligned (token k gets the
        root channels of frames 8k..8k+7), through a zero-initialised MLP (starts as the loaded model)."""

        def __init__(self, cfg):
            super().__init__(cfg)
            d = cfg.d_model
            self.traj_tok = nn.Sequential(nn.Linear(3 * 8, d), nn.SiLU(), nn.Linear(d, d))
            nn.init.zeros_(self.traj_tok[2].weight)
            nn.init.zeros_(self.traj_tok[2].bias)
            self._traj_add = None

        def set_traj(self, traj, mask, rows: int = 1):
            a = self.traj_tok(traj_tokens(traj, mask, self.cfg.latent_tokens))
            self._traj_add = a.repeat(rows, 1, 1) if rows > 1 else a

        def _run(self, x_t, prefix, sa, ff, kv, final):
            S = self.cfg.latent_tokens
            x = self.x_in(x_t) + self.x_pos
            if self._traj_add is not None:
                x = x + self._traj_add
            if prefix is not None:
                x = torch.cat([prefix, x], dim=1)
            for b, m1, m2, kvb in zip(self.blocks, sa, ff, kv):
                x = b(x, m1, m2, kvb)
            x = x[:, -S:]
            shift, scale = final.chunk(2, dim=-1)
            return self.head(_mod(self.final_norm(x), shift, scale))

        def forward(self, x_t, t, content_latent, traj, traj_mask, style, drop_style=None, uncond=False):
            self.set_traj(traj, traj_mask)
            return self.forward_with(x_t, t, self.encode_conditions(content_latent, traj, traj_mask, style),
                                     drop_style, uncond)

    from style_gen_node.models.denoiser import _modulate as _mod
    return AlignedTrajDenoiser(cfg)


def train_trial(argv) -> int:
    """python -m training.generator.fmd_probe train --arch aligned_traj|shipped --steps 800 --out runs/fmd_probe/x.pt"""
    from dataclasses import replace

    from training import datasets as TD
    from style_gen_node.models.denoiser import Denoiser

    from . import common as C
    from .configs import VARIANTS
    from .train_diffusion import diffusion_loss, load_frozen

    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", choices=["aligned_traj", "shipped"], default="aligned_traj")
    ap.add_argument("--init", type=Path, default=Path("models/generator/denoiser.pt"))
    ap.add_argument("--steps", type=int, default=800)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--pair-prob", type=float, default=1.0)
    ap.add_argument("--w-style", type=float, default=3.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--ema", type=float, default=0.0, help="also keep an EMA of the weights (saved as <out>_ema.pt)")
    ap.add_argument("--keep-every", type=int, default=0, help="also save <out>_<step>.pt every this many steps")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    C.seed_everything(a.seed)
    fz, vck, sck = load_frozen(Path("models/generator"), torch.device("cpu"))
    ick = torch.load(a.init, map_location="cpu", weights_only=True)
    cfg = Denoiser.from_config_dict(ick["config"]).cfg
    den = make_aligned_traj_denoiser(cfg) if a.arch == "aligned_traj" else Denoiser(cfg)
    missing, unexpected = den.load_state_dict({k: v.float() for k, v in ick["state_dict"].items()}, strict=False)
    print(f"[trial] {a.arch}: init {a.init} (new params: {missing}, unexpected {unexpected})", flush=True)
    variant = replace(VARIANTS["full"], w_style=a.w_style)
    index = C.load_index(None, 0, None)  # the split is a function of the index seed: always the shipped split (seed 0)
    W = fz.vae.cfg.max_frames
    ds = TD.StyleTransferDataset(index, "train", window=W, exemplar_len=fz.enc.cfg.window, stats=fz.stats,
                                 target="same", seed=a.seed, pair_prob=a.pair_prob)
    opt = torch.optim.AdamW(den.parameters(), lr=a.lr, weight_decay=1e-4)
    from style_gen_node.diffusion import NoiseSchedule
    sched = NoiseSchedule()
    gen = torch.Generator().manual_seed(a.seed * 1000 + 12345)
    den.train()
    ema = {k: v.detach().clone() for k, v in den.state_dict().items()} if a.ema > 0 else None
    t0 = time.time()
    acc = {}
    for step in range(1, a.steps + 1):
        ds.set_epoch(100000 + step)
        rng = np.random.default_rng([a.seed, 100000 + step])
        b = C.collate([ds[int(i)] for i in rng.integers(0, len(ds), a.batch)])
        loss, parts = diffusion_loss(den, fz, sched, fz.conditions(b, "cpu"), variant, gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(den.parameters(), 1.0)
        opt.step()
        if ema is not None:
            with torch.no_grad():
                for k, v in den.state_dict().items():
                    if v.is_floating_point():
                        ema[k].mul_(a.ema).add_(v.detach(), alpha=1.0 - a.ema)
        if a.keep_every and step % a.keep_every == 0:
            torch.save({"arch": a.arch, "config": ick["config"], "state_dict": den.state_dict(), "steps": step},
                       a.out.with_name(f"{a.out.stem}_{step}.pt"))
            if ema is not None:
                torch.save({"arch": a.arch, "config": ick["config"], "state_dict": ema, "steps": step},
                           a.out.with_name(f"{a.out.stem}_ema_{step}.pt"))
        for k, v in parts.items():
            acc[k] = acc.get(k, 0.0) + v
        if step % 50 == 0:
            print(f"[trial] step {step} " + " ".join(f"{k} {v / 50:.4f}" for k, v in acc.items())
                  + f" ({time.time() - t0:.0f} s)", flush=True)
            acc = {}
        if step % 200 == 0 or step == a.steps:
            a.out.parent.mkdir(parents=True, exist_ok=True)
            torch.save({"arch": a.arch, "config": ick["config"], "state_dict": den.state_dict(), "steps": step}, a.out)
    print(f"[trial] wrote {a.out} ({time.time() - t0:.0f} s)", flush=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--denoiser", default="denoiser.pt")
    ap.add_argument("--eval-net", type=Path, default=Path("models/eval/motion_eval_net.pt"))
    ap.add_argument("--split", default="val")
    ap.add_argument("--actions", type=int, default=48)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--mode", nargs="+", default=["all"])
    ap.add_argument("--tstart", type=float, nargs="*", default=[0.3, 0.5, 0.7, 0.9])
    ap.add_argument("--tone", type=float, nargs="*", default=[0.1, 0.3, 0.5, 0.7, 0.9])
    ap.add_argument("--lambdas", type=float, nargs="*", default=[1.0, 2.0])
    ap.add_argument("--trial", type=Path, default=None, help="a checkpoint written by the train subcommand")
    ap.add_argument("--out", type=Path, default=None)
    argv_ = sys.argv[1:] if argv is None else argv
    if argv_ and argv_[0] == "train":
        torch.set_num_threads(1)
        return train_trial(argv_[1:])
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    t0 = time.time()
    modes = set(a.mode)
    allm = "all" in modes
    p = Probe(a)
    if a.trial is not None:
        from style_gen_node.models.denoiser import Denoiser
        tk = torch.load(a.trial, map_location="cpu", weights_only=True)
        cfg = Denoiser.from_config_dict(tk["config"]).cfg
        den = make_aligned_traj_denoiser(cfg) if tk["arch"] == "aligned_traj" else Denoiser(cfg)
        den.load_state_dict(tk["state_dict"])
        den.eval()
        for q in den.parameters():
            q.requires_grad_(False)
        p.b.denoiser = den
        print(f"[probe] trial denoiser {a.trial} ({tk['arch']}, {tk['steps']} steps)", flush=True)
    sched, S = p.sched, a.steps
    res: dict = {"split": a.split, "actions": len(p.actions), "steps": S, "denoiser": a.denoiser}
    print(f"[probe] setup {time.time() - t0:.0f} s, {len(p.actions)} actions", flush=True)

    if allm or "schedule" in modes:
        ts = leading(sched, S)
        res["schedule_leading"] = [(t, float(sched.alphas_cumprod[t]), sched.prev_alpha_bar(t, S)) for t in ts]
        for t, ab, abp in res["schedule_leading"]:
            print(f"[schedule] t {t:4d} alpha_bar {ab:.5f} sqrt {ab ** 0.5:.4f}  prev_alpha_bar {abp:.5f}")
        print(f"[schedule] alpha_bar[999] {float(sched.alphas_cumprod[999]):.5f} trailing {trailing(sched, S)}")

    # the real references on the same actions: real content clips and their VAE reconstructions
    if allm or "ref" in modes:
        t1 = time.time()
        p.score("real content clips", [p.index.data(x.content).features[:x.frames].astype(np.float32) for x in p.actions], t1)
        t1 = time.time()
        p.score("VAE reconstruction decode(encode(real))", [p.decode(p.z0[i], i) for i in range(len(p.actions))], t1)

    if allm or "baseline" in modes:
        for g in (0.0, 1.0):
            p.run_set(f"baseline DDIM{S} leading, noise, lambda {g}", lambda: leading(sched, S), g)
            res[f"z_lambda{g}"] = p.last_z

    if allm or "stats" in modes:
        if "z_lambda0.0" not in res:
            for g in (0.0, 1.0):
                p.run_set(f"baseline DDIM{S} leading, noise, lambda {g}", lambda: leading(sched, S), g)
                res[f"z_lambda{g}"] = p.last_z
        # training-distribution latents: train dataset-2 clips, first 200 frames, like the targets z0
        tr = [c for c in p.index.clips("train") if c.dataset == "dataset-2" and p.index.data(c).features.shape[0] >= 60][:200]
        with torch.no_grad():
            ztr = [p.b.vae.encode_mean(p.b.normalize(p.index.data(c).features[:200])[None]) for c in tr]
        # stats over valid tokens needs per-item lengths: use a throwaway probe-like list
        class _P:
            x = [torch.zeros(1, min(p.index.data(c).features.shape[0], 200), 1) for c in tr]
        st = latent_stats(p, {"real z0 (val contents)": p.z0, "content cond (root removed)": p.cl,
                              "sampled lambda 0": res["z_lambda0.0"], "sampled lambda 1": res["z_lambda1.0"]})
        st.update(latent_stats(_P, {"real z0 (train, 200 clips)": ztr}))
        res["latent_stats"] = st
    res.pop("z_lambda0.0", None)
    res.pop("z_lambda1.0", None)

    if allm or "onestep" in modes:
        # denoiser accuracy: x0 from one eps prediction at t, own style (the training situation), and the exemplar's
        for f in a.tone:
            t = int(f * (sched.num_train_timesteps - 1))
            for own in (True, False):
                t1 = time.time()
                feats, err = [], []
                for i in range(len(p.actions)):
                    ab = float(sched.alphas_cumprod[t])
                    xt = ab ** 0.5 * p.z0[i] + (1 - ab) ** 0.5 * p.noise[i]
                    if hasattr(p.b.denoiser, "set_traj"):
                        from style_gen_node.pipeline import trajectory
                        p.b.denoiser.set_traj(trajectory(p.x[i]), None)
                    with torch.no_grad():
                        eps = p.b.denoiser.forward_with(xt, torch.tensor([t]), p.cond(i, own), uncond=False)
                    x0 = (xt - (1 - ab) ** 0.5 * eps) / ab ** 0.5
                    nv = token_valid(p.x[i].shape[1], x0.shape[1])
                    err.append(float((x0 - p.z0[i])[0, :nv].pow(2).mean()))
                    feats.append(p.decode(x0, i))
                p.score(f"one-step x0 from q(z0,t={t}) {'own style' if own else 'exemplar style'}", feats, t1,
                        t=t, x0_mse=float(np.mean(err)))
                print(f"[probe]   latent MSE(x0_hat, z0) {np.mean(err):.4f}", flush=True)

    if allm or "sdedit" in modes:
        for f in a.tstart:
            t = int(f * (sched.num_train_timesteps - 1))
            for g in (1.0,):
                p.run_set(f"SDEdit from q(content z0, t={t}) lambda {g}", lambda: from_tstart(sched, S, t), g,
                          start="content")

    if allm or "sampler" in modes:
        p.run_set(f"DDIM{S} trailing (t=999 first), lambda 1", lambda: trailing(sched, S), 1.0)
        p.run_set(f"DDIM{S} leading, final x0, lambda 1", lambda: leading(sched, S), 1.0, final_x0=True)
        p.run_set("DDIM1000 (every t), lambda 1", lambda: list(range(999, -1, -1)), 1.0) if "slow" in modes else None
        p.run_set(f"DDIM{S} leading eta=1 (DDPM-like), lambda 1", lambda: leading(sched, S), 1.0, eta=1.0)

    if allm or "root" in modes:
        for dims, lab in (((0,), "yaw vel"), ((0, 1, 2), "yaw + xz vel"), ((0, 1, 2, 3), "yaw + xz vel + root y")):
            p.root_dims = dims
            for g in (0.0, 1.0):
                p.run_set(f"baseline lambda {g} + content {lab} (dims {dims})", lambda: leading(sched, S), g)
            p.score(f"VAE recon + content {lab}", [p.decode(p.z0[i], i) for i in range(len(p.actions))], time.time())
        p.root_dims = ()

    if allm or "oracle" in modes:
        # a perfect transfer: a real clip of the same content label in the target style (same split, dataset-2)
        pool = [c for c in p.index.clips(a.split) if c.dataset == "dataset-2" and p.index.data(c).features.shape[0] >= 60]
        pool2 = [c for c in p.index.clips(a.split) if c.dataset == "dataset-2" and p.index.data(c).features.shape[0] >= 20]
        feats, miss = [], 0
        for k, x in enumerate(p.actions):
            c = [q for q in pool if q.content == x.content_label and q.style == x.target_style] or \
                [q for q in pool2 if q.content == x.content_label and q.style == x.target_style]
            miss += not c
            c = c[k % len(c)] if c else [q for q in pool if q.content == x.content_label][k % 3]
            feats.append(p.index.data(c).features[:200].astype(np.float32))
        print(f"[oracle] {miss} actions without a same-split clip of (content, target style)")
        p.score("ORACLE real clip (content label, target style)", feats, time.time())
        # FMD decomposition of the baseline sets
        from human_motion import eval_nets as E

        def parts(emb):
            r = p.real_emb
            mu = float(((emb.mean(0) - r.mean(0)) ** 2).sum())
            return mu, E.fmd(emb, r) - mu, float(np.trace(np.cov(emb, rowvar=False))), float(np.trace(np.cov(r, rowvar=False)))
        sets = {"real content": [p.index.data(x.content).features[:x.frames].astype(np.float32) for x in p.actions],
                "oracle": feats}
        for g in (0.0, 1.0):
            p.run_set(f"baseline lambda {g}", lambda: leading(sched, S), g)
            sets[f"baseline lambda {g}"] = [p.decode(z, i) for i, z in enumerate(p.last_z)]
        for name, f in sets.items():
            emb = E.score_clips(p.net, f)["embedding"]
            mu, cov, tr, trr = parts(emb)
            print(f"[fmd-parts] {name:22s} mean term {mu:7.1f} cov term {cov:7.1f} trace(cov) {tr:7.1f} (real ref {trr:7.1f})")
        # diversity: a second seed per action
        z1 = p.last_z
        p.noise, keep = [torch.randn(n.shape, generator=torch.Generator().manual_seed(9000 + i)) for i, n in enumerate(p.noise)], p.noise
        p.run_set("baseline lambda 1, second seed", lambda: leading(sched, S), 1.0)
        z2 = p.last_z
        p.noise = keep
        d_ss = np.mean([float((a_ - b_).pow(2).mean()) for a_, b_ in zip(z1, z2)])
        d_sr = np.mean([float((a_ - b_).pow(2).mean()) for a_, b_ in zip(z1, p.z0)])
        print(f"[diversity] latent MSE seed-vs-seed {d_ss:.3f}  sample-vs-content z0 {d_sr:.3f}  z0 var {float(torch.cat(p.z0).var()):.3f}")

    if allm or "pad" in modes:
        for g in (0.0, 1.0):
            p.run_set(f"DDIM{S} + pad-token inpainting (x0[pad]=0), lambda {g}", lambda: leading(sched, S), g, pad_fix=True)
        st = latent_stats(p, {"pad-fix sampled lambda 1": p.last_z})
        p.run_set(f"DDIM{S} + pad inpainting, OWN style, lambda 1", lambda: leading(sched, S), 1.0, pad_fix=True,
                  own_style=True)

    if "grid2" in modes:
        for g in (1.0,) + tuple(a.lambdas):
            p.run_set(f"DDIM{S} from noise lambda {g}", lambda: leading(sched, S), g)
        for f in a.tstart:
            t = int(f * (sched.num_train_timesteps - 1))
            for g in a.lambdas:
                p.run_set(f"SDEdit t={t} lambda {g}", lambda: from_tstart(sched, S, t), g, start="content")

    if "clip" in modes:
        for c in (4.0, 6.0):
            p.run_set(f"DDIM{S} x0 clipped to +-{c}, lambda 1", lambda: leading(sched, S), 1.0, clip=c)

    if "grid" in modes:
        for f in (0.8, 0.9, 0.95):
            t = int(f * (sched.num_train_timesteps - 1))
            for g in (1.5, 2.0, 3.0):
                p.run_set(f"SDEdit t={t} lambda {g}", lambda: from_tstart(sched, S, t), g, start="content")
        for g in (1.5, 2.0, 3.0):
            p.run_set(f"DDIM{S} from noise lambda {g}", lambda: leading(sched, S), g)

    if "eta" in modes:
        for steps in (50, 100):
            p.run_set(f"DDIM{steps} eta=1 lambda 1", lambda: leading(sched, steps), 1.0, eta=1.0)
        p.run_set(f"DDIM{S} eta=0.5 lambda 1", lambda: leading(sched, S), 1.0, eta=0.5)

    if "adain" in modes:
        def mstd(z, nv):
            v = z[:, :nv]
            return v.mean(1, keepdim=True), v.std(1, keepdim=True).clamp(min=1e-3)

        def adain(zc, zs, nv_c, nv_s, alpha=1.0):
            mc, sc = mstd(zc, nv_c)
            ms, ss = mstd(zs, nv_s)
            out = zc.clone()
            out[:, :nv_c] = ((zc[:, :nv_c] - mc) / sc) * (sc + alpha * (ss - sc)) + mc + alpha * (ms - mc)
            return out
        with torch.no_grad():
            zex, nex = [], []
            for act in p.actions:
                fe = p.index.data(act.exemplar).features[:200]
                zex.append(p.b.vae.encode_mean(p.b.normalize(fe)[None]))
                nex.append(token_valid(fe.shape[0], 25))
        nvs = [token_valid(x.shape[1], 25) for x in p.x]
        t1 = time.time()
        p.score("latent AdaIN: content z0 with EXEMPLAR latent stats (no diffusion)",
                [p.decode(adain(p.z0[i], zex[i], nvs[i], nex[i]), i) for i in range(len(p.actions))], t1)
        for g in (1.0, 2.0):
            p.run_set(f"baseline lambda {g}", lambda: leading(sched, S), g)
            zg = p.last_z
            for al in (1.0, 0.5):
                t1 = time.time()
                p.score(f"  AdaIN(content z0, stats of generated z) alpha {al} (lambda {g})",
                        [p.decode(adain(p.z0[i], zg[i], nvs[i], nvs[i], al), i) for i in range(len(p.actions))], t1)

    if "clipstats" in modes:
        # per-clip latent statistics (mean / std over valid tokens, per dim): generated vs the oracle's
        pool = [c for c in p.index.clips(a.split) if c.dataset == "dataset-2" and p.index.data(c).features.shape[0] >= 20]
        zor, nor = [], []
        with torch.no_grad():
            for k, x in enumerate(p.actions):
                c = [q for q in pool if q.content == x.content_label and q.style == x.target_style]
                fe = p.index.data(c[k % len(c)]).features[:200]
                zor.append(p.b.vae.encode_mean(p.b.normalize(fe)[None]))
                nor.append(token_valid(fe.shape[0], 25))
        nvs = [token_valid(x.shape[1], 25) for x in p.x]

        def ms(zs, nv):
            m = torch.stack([z[0, :n].mean(0) for z, n in zip(zs, nv)])
            s_ = torch.stack([z[0, :n].std(0) for z, n in zip(zs, nv)])
            d = torch.stack([(z[0, 1:n] - z[0, :n - 1]).abs().mean(0) for z, n in zip(zs, nv)])
            return m, s_, d
        mo, so, do = ms(zor, nor)
        sets = {"content z0": (p.z0, nvs), "oracle z0": (zor, nor)}
        for g in (0.0, 1.0, 2.0):
            p.run_set(f"baseline lambda {g}", lambda: leading(sched, S), g)
            sets[f"gen lambda {g}"] = (p.last_z, nvs)
        p.run_set("trailing lambda 1", lambda: trailing(sched, S), 1.0)
        sets["gen trailing lambda 1"] = (p.last_z, nvs)
        for name, (zs, nv) in sets.items():
            m, s_, d = ms(zs, nv)
            print(f"[clipstats] {name:22s} spread of clip means (std over clips, avg dims) {float(m.std(0).mean()):.3f} "
                  f"mean within-clip std {float(s_.mean()):.3f} mean |dz| {float(d.mean()):.3f} "
                  f"| MSE(clip mean, oracle) {float((m - mo).pow(2).mean()):.3f} MSE(clip std, oracle) {float((s_ - so).pow(2).mean()):.3f}")

    if "sharpen" in modes:
        nvs = [token_valid(x.shape[1], 25) for x in p.x]

        def sharpen(z, nv, k):
            v = z[:, :nv]
            pad = torch.cat([v[:, :1], v, v[:, -1:]], dim=1)
            sm = 0.25 * pad[:, :-2] + 0.5 * pad[:, 1:-1] + 0.25 * pad[:, 2:]
            out = z.clone()
            out[:, :nv] = v + k * (v - sm)
            return out
        for g in (1.0, 0.0):
            p.run_set(f"baseline lambda {g}", lambda: leading(sched, S), g)
            zg = p.last_z
            for k in (0.5, 1.0):
                t1 = time.time()
                p.score(f"  + temporal sharpening k={k} (lambda {g})", [p.decode(sharpen(zg[i], nvs[i], k), i)
                                                                       for i in range(len(p.actions))], t1)
        t1 = time.time()
        p.score("VAE recon with temporal smoothing k=-0.5", [p.decode(sharpen(p.z0[i], nvs[i], -0.5), i)
                                                             for i in range(len(p.actions))], t1)

    if "trace" in modes:
        for g, own in ((1.0, False), (1.0, True)):
            p.trace = {}
            p.run_set(f"baseline lambda {g}{' own style' if own else ''}", lambda: leading(sched, S), g, own_style=own)
            tr, p.trace = p.trace, None
            ts = leading(sched, S)
            for n in (0, 3, 6, 9, 12, 15, 18, 19):
                t1 = time.time()
                p.score(f"  x0_hat at step {n} (t={ts[n]}){' own' if own else ''}", [p.decode(tr[n][i], i) for i in range(len(p.actions))], t1)

    if "struct" in modes:
        for g in (1.0, 2.0):
            for st, w in ((651, 1.0), (801, 1.0), (651, 0.5), (501, 0.5)):
                p.run_set(f"DDIM{S} + content-structure guidance t>={st} w={w}, lambda {g}", lambda: leading(sched, S), g,
                          struct_t=st, struct_w=w)

    if "exstart" in modes:
        p.zex_tiled = []
        with torch.no_grad():
            for i, act in enumerate(p.actions):
                fe = p.index.data(act.exemplar).features[:200]
                ze = p.b.vae.encode_mean(p.b.normalize(fe)[None])
                ne, nc = token_valid(fe.shape[0], 25), token_valid(p.x[i].shape[1], 25)
                z = torch.zeros_like(ze)
                z[:, :nc] = ze[:, torch.arange(nc) % ne]
                p.zex_tiled.append(z)
        for f in (0.7, 0.8, 0.9):
            t = int(f * (sched.num_train_timesteps - 1))
            for g in (1.0, 2.0):
                p.run_set(f"SDEdit from EXEMPLAR latent t={t} lambda {g}", lambda: from_tstart(sched, S, t), g, start="exemplar")

    if "emb60" in modes:
        W = p.b.style_encoder.cfg.window
        keep = p.emb
        p.emb = []
        for act in p.actions:
            xe = p.b.normalize(p.index.data(act.exemplar).features)
            s0 = max(0, (xe.shape[0] - W) // 2)
            p.emb.append(p.b.style_encoder.embed(xe[None, s0:s0 + W]))
        for g in (1.0, 2.0):
            p.run_set(f"style emb from ONE centre 60-frame window (training-like), lambda {g}", lambda: leading(sched, S), g)
        p.emb = keep

    if "condabl" in modes:
        # how much each condition informs x0_hat at high t (own style, real x_t): shuffle one condition across actions
        from style_gen_node.pipeline import trajectory
        N = len(p.actions)
        perm = [(i + 7) % N for i in range(N)]
        for f in (0.5, 0.7, 0.9):
            t = int(f * (sched.num_train_timesteps - 1))
            ab = float(sched.alphas_cumprod[t])
            for what in ("none", "content", "traj", "style_zero"):
                t1 = time.time()
                feats, err = [], []
                for i in range(N):
                    j = perm[i]
                    T = p.x[i].shape[1]
                    cl = p.cl[j] if what == "content" else p.cl[i]
                    if what == "traj":  # trajectory of another clip, cut / padded to this length
                        tj = trajectory(p.x[j])[:, :T]
                        if tj.shape[1] < T:
                            tj = torch.cat([tj, tj[:, -1:].expand(1, T - tj.shape[1], 3)], dim=1)
                    else:
                        tj = trajectory(p.x[i])
                    emb = torch.zeros_like(p.own_emb[i]) if what == "style_zero" else p.own_emb[i]
                    cond = p.b.denoiser.encode_conditions(cl, tj, None, emb)
                    if hasattr(p.b.denoiser, "set_traj"):
                        p.b.denoiser.set_traj(tj, None)
                    xt = ab ** 0.5 * p.z0[i] + (1 - ab) ** 0.5 * p.noise[i]
                    with torch.no_grad():
                        eps = p.b.denoiser.forward_with(xt, torch.tensor([t]), cond, uncond=(what == "style_zero"))
                    x0 = (xt - (1 - ab) ** 0.5 * eps) / ab ** 0.5
                    nv = token_valid(T, 25)
                    err.append(float((x0 - p.z0[i])[0, :nv].pow(2).mean()))
                    feats.append(p.decode(x0, i))
                p.score(f"one-step t={t} own style, shuffled: {what}", feats, t1, x0_mse=float(np.mean(err)))
                print(f"[probe]   latent MSE(x0_hat, z0) {np.mean(err):.4f}", flush=True)

    if allm or "ownstyle" in modes:
        p.run_set(f"DDIM{S} from noise, OWN style (self-reconstruction), lambda 1", lambda: leading(sched, S), 1.0,
                  own_style=True)

    res["rows"] = p.rows
    res["wall_s"] = time.time() - t0
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(res, indent=2, default=float))
    print(f"[probe] done {res['wall_s']:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
