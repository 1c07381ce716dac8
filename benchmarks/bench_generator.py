"""Generator latency of one ~10 s motion: the node's sampler (``gen_latency_s``) beside the paper's 50 guided DDIM
steps from pure noise, in the same process.

Measured end to end as the node runs it: style embedding of a 3 s exemplar, content latent, trajectory
and condition encodings (once per sample), the guided DDIM steps (cond + uncond as one batch), VAE decode
and J(.) to joint positions. The node's sampler (``style_gen_node.pipeline.PRODUCT_SAMPLER``) at lambda 1: the
content's latent noised to 0.75 of the schedule, guidance weight 2 (both passes), 8 of a 10-step schedule. Uses the shipped checkpoints in models/generator when present, else the
default configuration with random weights (the latency depends on the architecture, not the weights;
the unit string says which).
"""
from __future__ import annotations

import os
import statistics
import time

import numpy as np
import torch

from style_gen_node.models.common import count_parameters
from human_motion.features import FeatureStats
from style_gen_node.pipeline import GeneratorBundle, NotTrained


def _bundle() -> tuple[GeneratorBundle, str]:
    try:
        b = GeneratorBundle.load()
        return b, "shipped checkpoints" if b.trained else "shipped checkpoints (flagged untrained)"
    except NotTrained:
        from style_gen_node.models.denoiser import Denoiser
        from style_gen_node.models.style_encoder import StyleEncoder
        from style_gen_node.models.vae import MotionVAE
        from training.generator.configs import SIZES, VARIANTS, denoiser_config

        torch.manual_seed(0)
        vae, enc = MotionVAE(SIZES["default"]["vae"]), StyleEncoder(SIZES["default"]["style_encoder"])
        den = Denoiser(denoiser_config("default", vae.cfg, enc.cfg.embed_dim, VARIANTS["full"]))
        stats = FeatureStats(np.zeros(263), np.ones(263))
        return GeneratorBundle(vae, enc, den, stats).to("cpu"), "default config, random weights (no checkpoint)"


def _one(b: GeneratorBundle, B: int, T: int, steps: int, guidance: float, sampler=None) -> float:
    g = torch.Generator().manual_seed(0)
    content = torch.randn(B, T, 263, generator=g)
    exemplar = torch.randn(60, 263, generator=g)
    t0 = time.perf_counter()
    with torch.inference_mode():
        emb = b.style_embedding(exemplar)[None].expand(B, -1)
        if sampler is not None:  # the node's path: lambda through the sampler
            feats, joints = b.stylize(content, emb, guidance, seed=0, sampler=sampler)
        else:
            feats, joints = b.generate(content, emb, guidance, seed=0, steps=steps)
    dt = time.perf_counter() - t0
    assert joints.shape == (B, T, 22, 3)
    return dt


def run(threads: int = 1, repeats: int = 7) -> list[tuple[str, float, str]]:
    torch.set_num_threads(threads)
    b, what = _bundle()
    T = min(200, b.max_frames)
    lam = 2.0  # != 0, 1: both guidance passes run
    _one(b, 1, T, 50, lam)  # warm-up
    lat = statistics.median(_one(b, 1, T, 50, lam) for _ in range(repeats))
    _one(b, 16, T, 50, lam)
    b16 = statistics.median(_one(b, 16, T, 50, lam) for _ in range(max(2, repeats // 3))) / 16
    params = count_parameters(b.denoiser) / 1e6
    desc = (f"{T / 20:g} s motion, 50 DDIM steps, CFG lambda {lam:g} (2 passes batched), decoded to joints, "
            f"{threads} thread(s), {what}, denoiser {params:.1f} M ({b.denoiser.cfg.fusion})")
    from style_gen_node.pipeline import PRODUCT_SAMPLER as S

    _one(b, 1, T, 0, 1.0, S)
    node = statistics.median(_one(b, 1, T, 0, 1.0, S) for _ in range(repeats))
    node16 = statistics.median(_one(b, 16, T, 0, 1.0, S) for _ in range(max(2, repeats // 3))) / 16
    ndesc = (f"the node's sampler at lambda 1: from the content at {S.start:g}, weight {S.weight(1.0):g}, "
             f"{S.steps}-step schedule, {T / 20:g} s motion, {threads} thread(s), {what}")
    rows = [
        ("gen_latency_s", node, f"s (batch 1, median of {repeats}; {ndesc}; ratio to 50 noise-start steps "
                                f"{node / lat:.2f}; paper 0.24 s on 2x RTX 3080 Ti)"),
        ("gen_latency_s_per_motion_b16", node16, f"s per motion (batch 16; {ndesc})"),
        ("gen_latency_s_50steps", lat, f"s (batch 1, median of {repeats}; {desc})"),
        ("gen_latency_s_50steps_per_motion_b16", b16, f"s per motion (batch 16; {desc})"),
    ]
    # the fewer-step DDIM samplers whose quality reports/evaluation/report.md compares with 50 steps
    for steps in (20, 10):
        _one(b, 1, T, steps, lam)
        lat_s = statistics.median(_one(b, 1, T, steps, lam) for _ in range(repeats))
        rows.append((f"gen_latency_s_{steps}steps", lat_s, f"s (batch 1, median of {repeats}; as gen_latency_s_50steps with "
                     f"{steps} DDIM steps from noise; ratio to 50 steps {lat_s / lat:.2f})"))
    if threads == 1 and len(os.sched_getaffinity(0)) >= 2:
        # the same on both cores of this machine (the node's --threads 2), beside the 1-thread figure
        torch.set_num_threads(2)
        _one(b, 1, T, 50, lam)
        lat2 = statistics.median(_one(b, 1, T, 50, lam) for _ in range(repeats))
        torch.set_num_threads(threads)
        rows.append(("gen_latency_s_50steps_2threads", lat2, f"s (batch 1, median of {repeats}; as gen_latency_s_50steps "
                                                             f"on 2 threads)"))
    return rows


if __name__ == "__main__":
    for k, v, u in run():
        print(f"{k}: {v:.4g} {u}")
