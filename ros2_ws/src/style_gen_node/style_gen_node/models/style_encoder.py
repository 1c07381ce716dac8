"""Style encoder: one embedding vector per exemplar (the MotionCLIP-shaped interface).

The paper uses a frozen MotionCLIP encoder; its weights cannot be had here, so this encoder is trained on
the style labels with a supervised contrastive loss over ~3 s (60-frame) windows
(training/generator/train_style_encoder.py) and frozen. Any encoder with the same interface
(``embed(features, mask) -> (B, embed_dim)``, L2-normalised) can be swapped in: the denoiser only sees
the vector.

Input: normalised 263-dim features ``(B, T, 263)`` and a mask. Residual dilated temporal convolutions,
masked mean + max pooling, a linear projection, L2 normalisation. Exemplars longer than ``window`` frames
are cut into windows (stride window/2) whose embeddings are averaged (:meth:`embed_exemplar`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as Fn

from human_motion.features import FEATURE_DIM
from .common import config_from_dict, masked_mean


@dataclass
class StyleEncoderConfig:
    feature_dim: int = FEATURE_DIM
    hidden: int = 128
    blocks: int = 3
    kernel: int = 5
    embed_dim: int = 128
    dropout: float = 0.1
    window: int = 60  # frames the encoder is trained on (3 s at 20 fps)
    num_styles: int = 15  # size of the auxiliary linear probe head (monitoring only)


class _Block(nn.Module):
    def __init__(self, ch: int, kernel: int, dilation: int, dropout: float) -> None:
        super().__init__()
        self.conv = nn.Conv1d(ch, ch, kernel, padding=dilation * (kernel // 2), dilation=dilation)
        self.norm = nn.LayerNorm(ch)  # per frame, so padding cannot leak into valid frames
        self.drop = nn.Dropout(dropout)

    def forward(self, h: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        c = self.norm(self.conv(h).transpose(1, 2)).transpose(1, 2)
        return (h + self.drop(Fn.gelu(c))) * m


class StyleEncoder(nn.Module):
    def __init__(self, cfg: StyleEncoderConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or StyleEncoderConfig()
        self.inp = nn.Conv1d(cfg.feature_dim, cfg.hidden, 1)
        self.blocks = nn.ModuleList(_Block(cfg.hidden, cfg.kernel, 2 ** i, cfg.dropout) for i in range(cfg.blocks))
        self.proj = nn.Linear(2 * cfg.hidden, cfg.embed_dim)
        self.probe = nn.Linear(cfg.embed_dim, cfg.num_styles)  # style logits for monitoring, not conditioning

    def embed(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, T, 263)`` normalised features -> ``(B, embed_dim)`` unit vectors."""
        B, T, _ = x.shape
        if mask is None:
            mask = torch.ones(B, T, dtype=torch.bool, device=x.device)
        m = mask[:, None, :].to(x.dtype)
        h = self.inp((x * mask[..., None]).transpose(1, 2)) * m
        for blk in self.blocks:
            h = blk(h, m)
        h = h.transpose(1, 2)
        mean = masked_mean(h, mask)
        mx = h.masked_fill(~mask[..., None], -1e4).max(dim=1).values
        return Fn.normalize(self.proj(torch.cat([mean, mx], dim=-1)), dim=-1)

    forward = embed

    @torch.no_grad()
    def embed_exemplar(self, x: torch.Tensor) -> torch.Tensor:
        """One exemplar ``(T, 263)`` (normalised) -> one embedding ``(embed_dim,)``, any T >= 1."""
        W = self.cfg.window
        T = x.shape[0]
        if T <= W:
            return self.embed(x[None])[0]
        starts = list(range(0, T - W + 1, max(1, W // 2)))
        if starts[-1] != T - W:
            starts.append(T - W)
        wins = torch.stack([x[s:s + W] for s in starts])
        return Fn.normalize(self.embed(wins).mean(0), dim=-1)

    @classmethod
    def from_config_dict(cls, d: dict) -> "StyleEncoder":
        return cls(config_from_dict(StyleEncoderConfig, d))


def supcon_loss(emb: torch.Tensor, labels: torch.Tensor, temperature: float = 0.1) -> torch.Tensor:
    """Supervised contrastive loss (Khosla et al. 2020) over unit embeddings ``(B, E)``.

    Anchors without any positive in the batch are ignored.
    """
    B = emb.shape[0]
    sim = emb @ emb.t() / temperature
    eye = torch.eye(B, dtype=torch.bool, device=emb.device)
    sim = sim.masked_fill(eye, -1e9)
    logprob = sim - torch.logsumexp(sim, dim=1, keepdim=True)
    pos = (labels[:, None] == labels[None, :]) & ~eye
    npos = pos.sum(1)
    valid = npos > 0
    if not valid.any():
        return emb.sum() * 0.0
    per_anchor = -(logprob * pos).sum(1)[valid] / npos[valid]
    return per_anchor.mean()
