"""Small shared building blocks and the config <-> checkpoint helpers of the generator networks."""

from __future__ import annotations

import math
from dataclasses import asdict, fields
from typing import Any, Type, TypeVar

import torch
import torch.nn as nn

T = TypeVar("T")


def config_to_dict(cfg) -> dict:
    return asdict(cfg)


def config_from_dict(cls: Type[T], d: dict) -> T:
    """Build a dataclass config from a dict, ignoring unknown keys (forward compatibility)."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in d.items() if k in names})


def sinusoidal(positions: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding of (possibly fractional) positions ``(...,)`` -> ``(..., dim)``."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=positions.device) / half)
    args = positions.float()[..., None] * freqs
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[..., :1])], dim=-1)
    return emb


def sinusoidal_table(n: int, dim: int) -> torch.Tensor:
    return sinusoidal(torch.arange(n), dim)


def masked_mean(x: torch.Tensor, mask: torch.Tensor | None, dim: int = 1) -> torch.Tensor:
    """Mean of ``x`` (B, T, ...) over ``dim`` counting only ``mask`` (B, T) True entries."""
    if mask is None:
        return x.mean(dim)
    m = mask.to(x.dtype)
    while m.dim() < x.dim():
        m = m.unsqueeze(-1)
    return (x * m).sum(dim) / m.sum(dim).clamp_min(1.0)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def checkpoint_payload(kind: str, model: nn.Module, config: Any, trained: bool, **extra) -> dict:
    """What every generator checkpoint holds (loadable with ``torch.load(weights_only=True)``)."""
    return {"kind": kind, "config": config_to_dict(config), "state_dict": model.state_dict(),
            "trained": bool(trained), **extra}
