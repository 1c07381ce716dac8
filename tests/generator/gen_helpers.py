"""Helpers of the generator tests: tiny randomly initialised models saved as a checkpoint set."""

from __future__ import annotations

import os
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from style_gen_node.library import build_library  # noqa: E402
from style_gen_node.models.common import checkpoint_payload  # noqa: E402
from style_gen_node.models.denoiser import Denoiser  # noqa: E402
from style_gen_node.models.style_encoder import StyleEncoder  # noqa: E402
from style_gen_node.models.vae import MotionVAE  # noqa: E402
from human_motion.features import FEATURE_DIM, FeatureStats  # noqa: E402
from style_gen_node.pipeline import GeneratorBundle, save_checkpoint  # noqa: E402
from training.generator.configs import SIZES, VARIANTS, denoiser_config  # noqa: E402

torch.set_num_threads(1)


def synthetic_features(T: int, seed: int) -> np.ndarray:
    """Raw 263-dim features of a smooth made-up motion (root height ~0.9 m, small slow joint offsets)."""
    rng = np.random.default_rng(seed)
    base = rng.normal(0.0, 0.05, (4, FEATURE_DIM))
    t = np.linspace(0, 1, T)[:, None]
    x = base[0] + base[1] * np.sin(6 * t) + base[2] * np.cos(11 * t)
    x[:, 3] = 0.9
    x[:, 1:3] = [0.0, 0.05]
    return x


def tiny_models(seed: int = 0, fusion_variant: str = "full"):
    torch.manual_seed(seed)
    sz = SIZES["tiny"]
    vae = MotionVAE(sz["vae"])
    enc = StyleEncoder(sz["style_encoder"])
    den = Denoiser(denoiser_config("tiny", vae.cfg, enc.cfg.embed_dim, VARIANTS[fusion_variant]))
    return vae, enc, den


def write_tiny_checkpoints(d: Path, trained: bool, seed: int = 0, library: bool = True) -> Path:
    """A consistent tiny checkpoint set (+ library with content 'walk' (6 s) and style 'proud') in ``d``."""
    vae, enc, den = tiny_models(seed)
    stats = FeatureStats(mean=np.zeros(FEATURE_DIM), std=np.ones(FEATURE_DIM))
    vu, su = uuid.uuid4().hex, uuid.uuid4().hex
    save_checkpoint(d / "vae.pt", checkpoint_payload("vae", vae, vae.cfg, trained, uid=vu, meta={"test": True},
                                                     stats_mean=torch.zeros(FEATURE_DIM), stats_std=torch.ones(FEATURE_DIM)))
    save_checkpoint(d / "style_encoder.pt", checkpoint_payload("style_encoder", enc, enc.cfg, trained, uid=su, meta={}))
    save_checkpoint(d / "denoiser.pt", checkpoint_payload("denoiser", den, den.cfg, trained, uid=uuid.uuid4().hex,
                                                          meta={}, vae_uid=vu, style_encoder_uid=su))
    if library:
        b = GeneratorBundle(vae, enc, den, stats).to("cpu")
        lib = build_library(b, {"walk": (synthetic_features(120, 1), "synthetic walk")},
                            {"proud": [(synthetic_features(60, 2), "synthetic a"), (synthetic_features(80, 3), "synthetic b")]},
                            vu, su)
        save_checkpoint(d / "library.pt", lib)
    return d


def short_bvh(src: Path, dst: Path, frames: int) -> Path:
    """A copy of ``src`` cut to ``frames`` frames."""
    lines = src.read_text().splitlines()
    i = next(k for k, l in enumerate(lines) if l.strip() == "MOTION")
    out = lines[:i + 1] + [f"Frames:\t{frames}", lines[i + 2]] + lines[i + 3:i + 3 + frames]
    dst.write_text("\n".join(out) + "\n")
    return dst


def overfit(loss_fn, params, steps: int = 40, lr: float = 3e-3) -> list[float]:
    """Adam on one fixed batch: the losses (a trainer's loss must fall on data it can memorise)."""
    opt = torch.optim.Adam(params, lr=lr)
    losses = []
    for _ in range(steps):
        loss = loss_fn()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses
