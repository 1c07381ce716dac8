"""Shared training utilities: device, seeds, resumable state, CSV curves, progress lines, batch samplers."""

from __future__ import annotations

import csv
import os
import random
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from human_motion import dataset as D
from human_motion import features as F


def select_device(name: str = "auto") -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def start_run(a) -> tuple[torch.device, float]:
    """A trainer's first lines: torch's thread count (``--threads``), every seed (``--seed``), the device
    (``--device``) -> (device, the run's start time)."""
    torch.set_num_threads(a.threads)
    seed_everything(a.seed)
    return select_device(a.device), time.time()


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    if torch.cuda.is_available():
        torch.cuda.manual_seed_all(seed)


def atomic_save(obj, path: str | os.PathLike) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def save_state(path: Path, step: int, model: torch.nn.Module, opt: torch.optim.Optimizer, extra: dict | None = None) -> None:
    atomic_save({"step": step, "model": model.state_dict(), "opt": opt.state_dict(),
                 "torch_rng": torch.get_rng_state(), "extra": extra or {}}, path)


def load_state(path: Path, model: torch.nn.Module, opt: torch.optim.Optimizer, device: torch.device) -> tuple[int, dict]:
    """Resume from ``path`` if it exists; returns (step, extra) (0, {} when starting fresh)."""
    if not path.is_file():
        return 0, {}
    st = torch.load(path, map_location=device, weights_only=True)
    model.load_state_dict(st["model"])
    opt.load_state_dict(st["opt"])
    torch.set_rng_state(st["torch_rng"].cpu())
    return int(st["step"]), dict(st.get("extra", {}))


class Ema:
    """An exponential moving average of a model's floating-point weights (what gets exported when on).

    Single checkpoints of the denoiser 200 steps apart scored FMD 827, 831, 650, 699 and 762 on the same validation
    actions; the average of the weights is what a lever should be judged and shipped by
    (reports/evaluation/fmd_probe.md)."""

    def __init__(self, model: torch.nn.Module, decay: float) -> None:
        if not 0.0 < decay < 1.0:
            raise ValueError(f"EMA decay must be in (0, 1), got {decay}")
        self.decay = decay
        self.shadow = {k: v.detach().clone().float() for k, v in model.state_dict().items() if v.is_floating_point()}

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        for k, v in model.state_dict().items():
            if k in self.shadow:
                self.shadow[k].mul_(self.decay).add_(v.detach().float(), alpha=1.0 - self.decay)

    def state_dict(self) -> dict:
        return {k: v.clone() for k, v in self.shadow.items()}

    def load_state_dict(self, sd: dict) -> None:
        missing = set(self.shadow) - set(sd)
        if missing:
            raise ValueError(f"EMA state lacks {sorted(missing)[:3]}")
        self.shadow = {k: sd[k].detach().clone().float().to(self.shadow[k].device) for k in self.shadow}

    class _Applied:
        def __init__(self, ema: "Ema", model: torch.nn.Module) -> None:
            self.ema, self.model = ema, model

        def __enter__(self):
            self.backup = {k: v.detach().clone() for k, v in self.model.state_dict().items()}
            self.model.load_state_dict({**self.backup, **{k: v.to(self.backup[k].dtype) for k, v in self.ema.shadow.items()}})
            return self.model

        def __exit__(self, *exc) -> None:
            self.model.load_state_dict(self.backup)

    def applied(self, model: torch.nn.Module) -> "Ema._Applied":
        """``with ema.applied(model):`` the model holds the averaged weights (restored afterwards)."""
        return Ema._Applied(self, model)


class CurveLog:
    """Append-only CSV of training curves (one row per logged step); survives resumes."""

    def __init__(self, path: Path, fields: Sequence[str], resume_step: int) -> None:
        self.path, self.fields = Path(path), ["step", "wall_s", *fields]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        rows = []
        if self.path.is_file() and resume_step > 0:
            with open(self.path, newline="") as fh:
                rows = [r for r in csv.DictReader(fh) if int(r["step"]) <= resume_step]
        with open(self.path, "w", newline="") as fh:
            w = csv.DictWriter(fh, self.fields)
            w.writeheader()
            w.writerows(rows)

    def add(self, step: int, wall_s: float, **vals) -> None:
        with open(self.path, "a", newline="") as fh:
            csv.DictWriter(fh, self.fields).writerow({"step": step, "wall_s": f"{wall_s:.1f}",
                                                      **{k: f"{v:.6g}" for k, v in vals.items()}})


class Progress:
    """Plain progress lines (no tqdm dependency): step, rate, ETA and the latest values."""

    def __init__(self, name: str, total: int, start: int, every: int) -> None:
        self.name, self.total, self.every = name, total, max(1, every)
        self.t0, self.s0 = time.time(), start

    def __call__(self, step: int, **vals) -> None:
        if step % self.every and step != self.total:
            return
        rate = (step - self.s0) / max(1e-9, time.time() - self.t0)
        eta = (self.total - step) / max(rate, 1e-9)
        parts = " ".join(f"{k} {v:.4g}" for k, v in vals.items())
        print(f"[{self.name}] step {step}/{self.total} {parts} ({rate:.2f} it/s, ETA {eta / 60:.1f} min)", flush=True)


def load_index(data: str | None, seed: int, cache: str | None = None) -> D.MotionIndex:
    index = D.MotionIndex.build(data, seed=seed, cache_dir=cache)
    index.preload()
    return index


class WindowSampler:
    """Random normalised windows of training clips for the VAE: a clip uniformly, a length uniformly in
    [min_len, max_len] (capped by the clip), a random start. Deterministic in (seed, step)."""

    def __init__(self, feats: Sequence[np.ndarray], stats: F.FeatureStats, max_len: int, min_len: int, seed: int) -> None:
        self.x = [stats.normalize(f.astype(np.float64)).astype(np.float32) for f in feats if f.shape[0] >= min(min_len, 16)]
        self.max_len, self.min_len, self.seed = max_len, min_len, seed

    def batch(self, step: int, size: int) -> tuple[torch.Tensor, torch.Tensor]:
        rng = np.random.default_rng([self.seed, step])
        picks = []
        for _ in range(size):
            x = self.x[int(rng.integers(len(self.x)))]
            hi = min(self.max_len, x.shape[0])
            L = int(rng.integers(min(self.min_len, hi), hi + 1))
            s = int(rng.integers(0, x.shape[0] - L + 1))
            picks.append(x[s:s + L])
        T = max(p.shape[0] for p in picks)
        out = np.zeros((size, T, F.FEATURE_DIM), dtype=np.float32)
        mask = np.zeros((size, T), dtype=bool)
        for i, p in enumerate(picks):
            out[i, :len(p)] = p
            mask[i, :len(p)] = True
        return torch.from_numpy(out), torch.from_numpy(mask)


def half_weights(state_dict: dict) -> dict:
    """float16 copies of the floating-point tensors: the shipped file stays at a few MB, and
    ``load_state_dict`` casts them back into the float32 parameters (the resume state keeps float32)."""
    return {k: (v.half() if v.is_floating_point() else v) for k, v in state_dict.items()}


def collate(items: list[dict]) -> dict:
    out = {}
    for k in items[0]:
        v = [it[k] for it in items]
        out[k] = torch.stack(v) if isinstance(v[0], torch.Tensor) else v
    return out


def masked_smooth_l1(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """SmoothL1 over the valid frames (``mask`` (B, T)); any trailing dims are averaged."""
    e = torch.nn.functional.smooth_l1_loss(a, b, reduction="none")
    e = e.reshape(e.shape[0], e.shape[1], -1).mean(-1)
    m = mask.to(e.dtype)
    return (e * m).sum() / m.sum().clamp_min(1.0)


def add_run_args(p, *, state_dir: Path | None, steps: int, batch: int, lr: float, val_every: int,
                 export_every: int | None = None, state_help: str | None = None) -> None:
    """The options every generator trainer shares: where to write, data, seed and size, schedule, device,
    logging and checkpoint periods (each trainer adds its own losses and inputs)."""
    from .configs import SIZES

    p.add_argument("--out", type=Path, default=Path("models/generator"))
    p.add_argument("--state-dir", type=Path, default=state_dir, help=state_help)
    p.add_argument("--data", default=None)
    p.add_argument("--cache", default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size", choices=sorted(SIZES), default="default")
    p.add_argument("--steps", type=int, default=steps)
    p.add_argument("--batch", type=int, default=batch)
    p.add_argument("--lr", type=float, default=lr)
    p.add_argument("--device", default="auto")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--log-every", type=int, default=50)
    p.add_argument("--save-every", type=int, default=500)
    p.add_argument("--val-every", type=int, default=val_every)
    if export_every is not None:
        p.add_argument("--export-every", type=int, default=export_every,
                       help="also write the loadable checkpoint (0: only at the end)")


def train_loop(a, model: torch.nn.Module, opt, step: int, state: Path, wall0: float,
               batch_loss: Callable[[int], tuple[torch.Tensor, dict]], validate: Callable[[], dict], log: "CurveLog",
               prog: "Progress", write: Callable[[int, dict, float], Path], save_extra: dict | Callable[[], dict] = None,
               shown: tuple[str, ...] | None = None, after_backward: Callable[[], None] | None = None,
               after_step: Callable[[], None] | None = None, main: bool = True) -> tuple[Path | None, dict]:
    """Every generator trainer's loop (VAE, style encoder, denoiser, baselines): one gradient-clipped (norm 1)
    AdamW step per ``batch_loss(step)`` (-> loss, logged parts), then on the periods of ``a`` (val_every,
    log_every, save_every, export_every where the trainer has it) validation, curves, progress, the resumable state
    (``save_extra``: a dict, or a function called at each save) and the loadable export (``write(step, vals,
    wall_s)``); a last validation and export at the end. ``after_backward`` (e.g. averaging gradients across
    ranks) runs before the clip, ``after_step`` (e.g. the EMA update) after the step; a rank that is not ``main``
    only steps (no validation, curves, state or export; returns (None, {})).
    Resume: ``step`` and ``wall0`` come from the state this run loaded (``load_state``)."""
    vals: dict = {}
    t0 = time.time()
    export_every = int(getattr(a, "export_every", 0) or 0)
    while step < a.steps:
        loss, parts = batch_loss(step)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if after_backward is not None:
            after_backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        if after_step is not None:
            after_step()
        step += 1
        if not main:
            continue
        if step % a.val_every == 0 or step == a.steps:
            vals = validate()
        if step % a.log_every == 0 or step == a.steps:
            log.add(step, wall0 + time.time() - t0, **parts, **vals)
        prog(step, **{k: v for k, v in parts.items() if shown is None or k in shown}, **vals)
        if step % a.save_every == 0 or step == a.steps:
            extra = save_extra() if callable(save_extra) else dict(save_extra or {})
            save_state(state, step, model, opt, {"wall_s": wall0 + time.time() - t0, **extra})
            if export_every and step % export_every == 0:
                write(step, vals, wall0 + time.time() - t0)
    if not main:
        return None, {}
    vals = validate()
    return write(step, vals, wall0 + time.time() - t0), vals
