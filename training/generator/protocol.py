"""The evaluation protocol's actions: (content clip, style exemplar of another style, seed) triples drawn from
a split, and the generated set for them (same actions and same initial noise for every model and lambda, so
differences are the model's)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WALKING = ("walk", "walk-turn-left", "walk-turn-right", "walk-left", "walk-right", "walk-back")


@dataclass(frozen=True)
class Action:
    content: str        # clip key
    exemplar: str       # clip key
    content_label: str
    content_style: str
    target_style: str
    seed: int
    frames: int


def select_actions(index, n: int, seed: int = 0, min_frames: int = 60, max_frames: int = 200,
                   split: str = "test", dataset: str | None = None) -> list[Action]:
    """n actions cycling over the split's content clips (shuffled), each with an exemplar of another style;
    ``dataset`` restricts contents and exemplars to one data set (e.g. "dataset-2")."""
    rng = np.random.default_rng(seed)
    clips = [c for c in index.clips(split) if index.data(c).features.shape[0] >= min_frames
             and (dataset is None or c.dataset == dataset)]
    if not clips:
        raise ValueError(f"no {split} clip has {min_frames} frames")
    by_style: dict[str, list] = {}
    for c in clips:
        by_style.setdefault(c.style, []).append(c)
    order = [clips[i] for i in rng.permutation(len(clips))]
    out = []
    for k in range(n):
        c = order[k % len(order)]
        styles = sorted(s for s in by_style if s != c.style)
        s = styles[int(rng.integers(len(styles)))]
        e = by_style[s][int(rng.integers(len(by_style[s])))]
        out.append(Action(c.key, e.key, c.content, c.style, s, int(rng.integers(2 ** 31 - 1)),
                          int(min(index.data(c).features.shape[0], max_frames))))
    return out


#: --sampler choices of the evaluation scripts: "content" (the node's sampler), "content-unlocked" (its content start
#: from 0.75 at every lambda, as decoded: no ramp near lambda 0, no smoothing, no rigid skeleton, no foot lock -- the denoiser's
#: own motion), "noise" (the paper's sampler: DDIM from pure noise, weight lambda).
SAMPLER_NAMES: tuple[str, ...] = ("content", "content-unlocked", "noise")


def sampler_of(name: str):
    """The ``style_gen_node.pipeline.Sampler`` of a ``SAMPLER_NAMES`` entry."""
    from dataclasses import replace

    from style_gen_node.pipeline import NOISE_SAMPLER, PRODUCT_SAMPLER

    return {"content": PRODUCT_SAMPLER, "content-unlocked": replace(PRODUCT_SAMPLER, foot_lock=False, rigid=False, ramp=0.0,
                                                                 smooth=0.0),
            "noise": NOISE_SAMPLER}[name]


def generate_set(bundle, index, actions: list[Action], guidance: float, steps: int | None, embed=None,
                 strength: float = 0.0, sampler=None) -> list[dict]:
    """Raw features (T, 263) and joints (T, 22, 3, generator frame) per action; same noise per seed.
    ``embed(action)`` overrides the style condition (default: the action's exemplar's embedding). With a
    ``sampler`` (``style_gen_node.pipeline.Sampler``) ``guidance`` is the request's lambda, served as the node
    serves it (``steps`` None: the sampler's); without, ``guidance`` is the raw weight and ``strength`` the start
    (the lever trials' knobs)."""
    import torch

    out = []
    for a in actions:
        x = bundle.normalize(index.data(a.content).features[:a.frames])[None]
        emb = (embed(a) if embed is not None else
               bundle.style_embedding(bundle.normalize(index.data(a.exemplar).features)))[None]
        with torch.no_grad():
            if sampler is not None:
                f, j = bundle.stylize(x, emb, guidance, a.seed, sampler, steps)
            else:
                f, j = bundle.generate(x, emb, guidance, a.seed, steps, strength=strength)
        out.append({"features": f[0].cpu().numpy().astype(np.float32), "joints": j[0].cpu().numpy().astype(np.float32)})
    return out
