"""Blended styles: several exemplars with weights ("70 % proud + 30 % tired") as one style condition.

A request's style may be ``proud*0.7 + tired*0.3`` (library ids, the data's own names or BVH paths). Weights are
shares: given, they must all be given and sum to 1 (a blend that sums to 1.3 is a typo, refused rather than
silently rescaled); ``proud + tired`` without any weight means equal shares. The condition is the weighted sum of the
components' style embeddings rescaled to their mean norm: the denoiser was trained on single exemplars'
embeddings, whose norm it has seen, and a plain sum of two different unit vectors is shorter than either.
"""
from __future__ import annotations

import math
from typing import Sequence

import torch


def is_blend(spec: str) -> bool:
    return "+" in spec or "*" in spec


def parse_blend(spec: str) -> list[tuple[str, float]]:
    """``"proud*0.7 + tired*0.3"`` -> [("proud", 0.7), ("tired", 0.3)]; ``"proud + tired"`` -> equal shares;
    ValueError says what is wrong."""
    parts, given = [], []
    for item in spec.split("+"):
        item = item.strip()
        if not item:
            raise ValueError(f"empty component in style blend {spec!r}")
        given.append("*" in item)
        name, _, w = item.rpartition("*") if "*" in item else (item, "", "1")
        try:
            weight = float(w)
        except ValueError:
            raise ValueError(f"style blend weight {w!r} of {name.strip()!r} is not a number") from None
        if not math.isfinite(weight) or weight < 0:
            raise ValueError(f"style blend weight of {name.strip()!r} must be finite and >= 0, got {w}")
        parts.append((name.strip(), weight))
    total = sum(w for _, w in parts)
    if total <= 0:
        raise ValueError(f"style blend {spec!r} has no positive weight")
    if any(given):
        if not all(given):
            missing = [n for (n, _), g in zip(parts, given) if not g]
            raise ValueError(f"style blend {spec!r}: give every component a share or none ({missing} have none)")
        if abs(total - 1.0) > 1e-3:
            raise ValueError(f"style blend weights of {spec!r} sum to {total:g}, not 1: give shares such as "
                             f"proud*0.7 + tired*0.3")
    return [(n, w / total) for n, w in parts]


def blend_embeddings(embeddings: Sequence[torch.Tensor], weights: Sequence[float]) -> torch.Tensor:
    """Weighted sum of (D,) style embeddings, rescaled to their mean norm."""
    if len(embeddings) != len(weights) or not embeddings:
        raise ValueError("one weight per embedding, at least one")
    e = torch.stack([x.float() for x in embeddings])
    w = torch.tensor([float(v) for v in weights], dtype=e.dtype)[:, None]
    mixed = (w * e).sum(0)
    target = (w[:, 0] * e.norm(dim=-1)).sum()
    return mixed * (target / mixed.norm().clamp(min=1e-8))
