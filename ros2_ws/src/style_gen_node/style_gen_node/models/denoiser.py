"""Multi-condition latent denoiser (paper section 3.2, SPEC section 5) and the modulation-only baseline.

Streams (each shifted by the diffusion-step embedding e_t = MLP(sinusoid(t))):
  * content: root-removed content -> VAE posterior mean (S tokens) -> instance norm -> linear to D
    -> + e_t -> positional encoding -> 1-layer transformer encoder -> token-mixing linear -> 6 tokens;
  * trajectory: root trajectory (normalised dims 0:3, T frames, grouped in 4-frame patches) -> transformer
    encoder with a summary token -> 1 token (+ e_t) = c_traj;
  * style: one exemplar embedding -> ReLU-linear -> + e_t -> 1 token = c_sty. For classifier-free
    guidance the embedding is replaced by zeros *before* this projection.
Context C = [C_cnt; C_sty; C_traj] (8 tokens). Each block: style-conditioned adaLN-Zero self-attention
(affine-free LayerNorm, shift/scale/gate from c_sty), cross-attention with the latent tokens as queries
and C as keys/values (zero-initialised output projection), trajectory-conditioned adaLN-Zero FFN. A
DiT-style final adaLN layer with a zero-initialised head predicts epsilon.

``fusion='modulation'`` is the MCM-LDM-style baseline: no cross-attention; the 6 content tokens are
prepended to the latent tokens in self-attention; style and trajectory act only through adaLN.

Fast sampling: :meth:`Denoiser.plan` computes, for all DDIM steps at once, e_t, the content tokens, the
context, the cross-attention keys/values and every adaLN modulation (cond and uncond rows), so a DDIM
step runs only the blocks' attention and FFN matmuls (:meth:`Denoiser.step`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as Fn

from .common import config_from_dict, sinusoidal, sinusoidal_table

FUSIONS = ("cross_attention", "modulation")


@dataclass
class DenoiserConfig:
    latent_tokens: int = 8
    latent_dim: int = 32
    d_model: int = 192
    blocks: int = 4
    heads: int = 4
    ff: int = 384
    style_dim: int = 128
    traj_dim: int = 3
    content_tokens: int = 6
    traj_layers: int = 1
    traj_patch: int = 4  # trajectory frames per token (temporal patches, for speed)
    max_frames: int = 200
    dropout: float = 0.1
    fusion: str = "cross_attention"

    def __post_init__(self) -> None:
        if self.fusion not in FUSIONS:
            raise ValueError(f"fusion must be one of {FUSIONS}, got {self.fusion!r}")


def _zero(layer: nn.Linear) -> nn.Linear:
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)
    return layer


def _modulate(h: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return h * (1.0 + scale.unsqueeze(1)) + shift.unsqueeze(1)


class _Attention(nn.Module):
    """Multi-head attention with separate q and kv projections (so keys/values can be precomputed)."""

    def __init__(self, d: int, heads: int, dropout: float, zero_out: bool = False) -> None:
        super().__init__()
        self.h = heads
        self.q = nn.Linear(d, d)
        self.kv = nn.Linear(d, 2 * d)
        self.out = _zero(nn.Linear(d, d)) if zero_out else nn.Linear(d, d)
        self.dropout = dropout

    def split(self, x: torch.Tensor) -> torch.Tensor:
        B, N, D = x.shape
        return x.reshape(B, N, self.h, D // self.h).transpose(1, 2)

    def keys_values(self, ctx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        k, v = self.kv(ctx).chunk(2, dim=-1)
        return self.split(k), self.split(v)

    def attend(self, x: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        B, N, D = x.shape
        q = self.split(self.q(x))
        o = Fn.scaled_dot_product_attention(q, k, v, dropout_p=self.dropout if self.training else 0.0)
        return self.out(o.transpose(1, 2).reshape(B, N, D))

    def forward(self, x: torch.Tensor, ctx: torch.Tensor | None = None) -> torch.Tensor:
        k, v = self.keys_values(x if ctx is None else ctx)
        return self.attend(x, k, v)


class Block(nn.Module):
    def __init__(self, cfg: DenoiserConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.cross = cfg.fusion == "cross_attention"
        self.norm1 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.ada_sa = _zero(nn.Linear(d, 3 * d))  # on SiLU(c_sty): shift, scale, gate
        self.sa = _Attention(d, cfg.heads, cfg.dropout)
        if self.cross:
            self.norm2 = nn.LayerNorm(d, eps=1e-6)
            self.ca = _Attention(d, cfg.heads, cfg.dropout, zero_out=True)
        self.norm3 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.ada_ff = _zero(nn.Linear(d, 3 * d))  # on SiLU(c_traj)
        self.ff = nn.Sequential(nn.Linear(d, cfg.ff), nn.GELU(approximate="tanh"), nn.Dropout(cfg.dropout),
                                nn.Linear(cfg.ff, d))

    def sa_mod(self, c_sty: torch.Tensor) -> torch.Tensor:
        return self.ada_sa(Fn.silu(c_sty))

    def ff_mod(self, c_traj: torch.Tensor) -> torch.Tensor:
        return self.ada_ff(Fn.silu(c_traj))

    def forward(self, x: torch.Tensor, sa_mod: torch.Tensor, ff_mod: torch.Tensor,
                kv: tuple[torch.Tensor, torch.Tensor] | None) -> torch.Tensor:
        shift, scale, gate = sa_mod.chunk(3, dim=-1)
        x = x + gate.unsqueeze(1) * self.sa(_modulate(self.norm1(x), shift, scale))
        if self.cross:
            x = x + self.ca.attend(self.norm2(x), *kv)
        shift, scale, gate = ff_mod.chunk(3, dim=-1)
        return x + gate.unsqueeze(1) * self.ff(_modulate(self.norm3(x), shift, scale))


@dataclass
class Conditions:
    """Condition encodings that do not depend on the timestep (computed once per sample)."""

    content: torch.Tensor  # (B, S, D): instance-normed, projected content latent
    traj: torch.Tensor  # (B, D): trajectory summary token (before + e_t)
    style: torch.Tensor  # (B, D): projected style embedding (before + e_t)
    style_uncond: torch.Tensor  # (B, D): projection of the zero embedding

    def rows(self, idx: torch.Tensor) -> "Conditions":
        return Conditions(self.content[idx], self.traj[idx], self.style[idx], self.style_uncond[idx])


@dataclass
class SamplingPlan:
    """Everything a DDIM step needs, precomputed for all steps (index n) and all rows (R = branches*B)."""

    timesteps: torch.Tensor  # (N,)
    prefix: torch.Tensor | None  # modulation fusion: content tokens (N, R, 6, D)
    sa: list[torch.Tensor]  # per block (N, R, 3D)
    ff: list[torch.Tensor]  # per block (N, R, 3D)
    kv: list[tuple[torch.Tensor, torch.Tensor] | None]  # per block, each (N, R, H, 8, D/H)
    final: torch.Tensor  # (N, R, 2D)
    branches: int


class Denoiser(nn.Module):
    def __init__(self, cfg: DenoiserConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or DenoiserConfig()
        d, S = cfg.d_model, cfg.latent_tokens
        self.t_mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        # content stream
        self.cnt_norm = nn.InstanceNorm1d(cfg.latent_dim, affine=False)
        self.cnt_in = nn.Linear(cfg.latent_dim, d)
        self.cnt_pos = nn.Parameter(torch.randn(S, d) * 0.02)
        self.cnt_enc = nn.TransformerEncoderLayer(d, cfg.heads, cfg.ff, cfg.dropout, activation="gelu",
                                                  batch_first=True, norm_first=True)
        self.cnt_mix = nn.Linear(S, cfg.content_tokens)  # token mixing: S tokens -> 6
        # trajectory stream
        self.traj_in = nn.Linear(cfg.traj_dim * cfg.traj_patch, d)
        self.traj_cls = nn.Parameter(torch.randn(d) * 0.02)
        layer = nn.TransformerEncoderLayer(d, cfg.heads, cfg.ff, cfg.dropout, activation="gelu",
                                           batch_first=True, norm_first=True)
        self.traj_enc = nn.TransformerEncoder(layer, cfg.traj_layers, enable_nested_tensor=False)
        self.traj_norm = nn.LayerNorm(d)
        self.register_buffer("traj_pos", sinusoidal_table(-(-cfg.max_frames // cfg.traj_patch) + 1, d), persistent=False)
        # style stream: ReLU-linear projection of the exemplar embedding
        self.sty_proj = nn.Sequential(nn.Linear(cfg.style_dim, d), nn.ReLU())
        # latent tokens
        self.x_in = nn.Linear(cfg.latent_dim, d)
        self.x_pos = nn.Parameter(torch.randn(S, d) * 0.02)
        if cfg.fusion == "modulation":
            self.prefix_pos = nn.Parameter(torch.randn(cfg.content_tokens, d) * 0.02)
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.blocks))
        self.final_norm = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.final_ada = _zero(nn.Linear(d, 2 * d))
        self.head = _zero(nn.Linear(d, cfg.latent_dim))

    # ------------------------------------------------------------------ timestep-free encodings
    def t_embed(self, t: torch.Tensor) -> torch.Tensor:
        return self.t_mlp(sinusoidal(t, self.cfg.d_model))

    def encode_conditions(self, content_latent: torch.Tensor, traj: torch.Tensor, traj_mask: torch.Tensor | None,
                          style: torch.Tensor) -> Conditions:
        """content_latent (B, S, latent_dim), traj (B, T, 3), traj_mask (B, T), style (B, style_dim)."""
        B, T, _ = traj.shape
        if T > self.cfg.max_frames:
            raise ValueError(f"trajectory of {T} frames exceeds max_frames {self.cfg.max_frames}")
        c = self.cnt_in(self.cnt_norm(content_latent.transpose(1, 2)).transpose(1, 2))
        if traj_mask is None:
            traj_mask = torch.ones(B, T, dtype=torch.bool, device=traj.device)
        p = self.cfg.traj_patch
        P = -(-T // p)
        tr_in, tmask = traj * traj_mask[..., None], traj_mask
        if P * p != T:
            tr_in = torch.cat([tr_in, tr_in.new_zeros(B, P * p - T, tr_in.shape[-1])], dim=1)
            tmask = torch.cat([tmask, tmask.new_zeros(B, P * p - T)], dim=1)
        h = self.traj_in(tr_in.reshape(B, P, -1)) + self.traj_pos[1:P + 1]
        h = torch.cat([(self.traj_cls + self.traj_pos[0]).expand(B, 1, -1), h], dim=1)
        kpm = torch.cat([tmask.new_ones(B, 1), tmask.reshape(B, P, p).any(-1)], dim=1)
        tr = self.traj_norm(self.traj_enc(h, src_key_padding_mask=~kpm)[:, 0])
        sty = self.sty_proj(style)
        unc = self.sty_proj(torch.zeros_like(style))
        return Conditions(c, tr, sty, unc)

    def content_tokens(self, content: torch.Tensor, e_t: torch.Tensor) -> torch.Tensor:
        """(B, S, D) projected content + (B, D) e_t -> (B, 6, D)."""
        h = self.cnt_enc(content + e_t[:, None] + self.cnt_pos)
        return self.cnt_mix(h.transpose(1, 2)).transpose(1, 2)

    # ------------------------------------------------------------------ one forward (training)
    def _mods(self, e_t: torch.Tensor, cnt: torch.Tensor, traj: torch.Tensor, sty: torch.Tensor):
        """Per-row modulations from e_t (R, D), content base (R, S, D), traj (R, D), style (R, D)."""
        c_sty = sty + e_t
        c_traj = traj + e_t
        C_cnt = self.content_tokens(cnt, e_t)
        sa = [b.sa_mod(c_sty) for b in self.blocks]
        ff = [b.ff_mod(c_traj) for b in self.blocks]
        if self.cfg.fusion == "cross_attention":
            ctx = torch.cat([C_cnt, c_sty[:, None], c_traj[:, None]], dim=1)
            kv = [b.ca.keys_values(ctx) for b in self.blocks]
            prefix = None
        else:
            kv = [None] * len(self.blocks)
            prefix = C_cnt + self.prefix_pos
        final = self.final_ada(Fn.silu(sty + traj + e_t))  # DiT final adaLN on e_t + style + trajectory
        return prefix, sa, ff, kv, final

    def _run(self, x_t: torch.Tensor, prefix, sa, ff, kv, final) -> torch.Tensor:
        S = self.cfg.latent_tokens
        x = self.x_in(x_t) + self.x_pos
        if prefix is not None:
            x = torch.cat([prefix, x], dim=1)
        for b, m1, m2, kvb in zip(self.blocks, sa, ff, kv):
            x = b(x, m1, m2, kvb)
        x = x[:, -S:]
        shift, scale = final.chunk(2, dim=-1)
        return self.head(_modulate(self.final_norm(x), shift, scale))

    def forward_with(self, x_t: torch.Tensor, t: torch.Tensor, cond: Conditions, drop_style: torch.Tensor | None = None,
                     uncond: bool = False) -> torch.Tensor:
        """epsilon prediction for ``x_t`` (B, S, latent_dim) at integer timesteps ``t`` (B,).

        ``drop_style`` (B,) bool marks rows whose style is replaced by the zero embedding (CFG training);
        ``uncond`` does it for every row.
        """
        e_t = self.t_embed(t)
        sty = cond.style
        if uncond:
            sty = cond.style_uncond
        elif drop_style is not None:
            sty = torch.where(drop_style[:, None], cond.style_uncond, cond.style)
        return self._run(x_t, *self._mods(e_t, cond.content, cond.traj, sty))

    def forward(self, x_t, t, content_latent, traj, traj_mask, style, drop_style=None, uncond=False):
        return self.forward_with(x_t, t, self.encode_conditions(content_latent, traj, traj_mask, style),
                                 drop_style, uncond)

    # ------------------------------------------------------------------ fast sampling
    @torch.no_grad()
    def plan(self, cond: Conditions, timesteps: torch.Tensor, branches: str = "both") -> SamplingPlan:
        """Precompute every timestep-dependent condition tensor for all ``timesteps`` at once.

        ``branches``: 'both' (rows = [uncond; cond]), 'cond' or 'uncond'.
        """
        B = cond.content.shape[0]
        N = timesteps.shape[0]
        D = self.cfg.d_model
        styles = {"both": [cond.style_uncond, cond.style], "cond": [cond.style], "uncond": [cond.style_uncond]}[branches]
        nb = len(styles)
        e = self.t_embed(timesteps)  # (N, D)
        # content tokens depend only on (content, t): compute for B rows, share across branches
        e_nb = e[:, None].expand(N, B, D).reshape(N * B, D)
        C_cnt = self.content_tokens(cond.content.repeat(N, 1, 1), e_nb).reshape(N, B, -1, D)
        R = nb * B
        e_r = e[:, None].expand(N, R, D).reshape(N * R, D)
        sty = torch.cat(styles)[None].expand(N, R, D).reshape(N * R, D)
        traj = cond.traj.repeat(nb, 1)[None].expand(N, R, D).reshape(N * R, D)
        c_sty, c_traj = sty + e_r, traj + e_r
        C_cnt_r = C_cnt[:, None].expand(N, nb, B, -1, D).reshape(N * R, -1, D)
        sa = [b.sa_mod(c_sty).reshape(N, R, -1) for b in self.blocks]
        ff = [b.ff_mod(c_traj).reshape(N, R, -1) for b in self.blocks]
        if self.cfg.fusion == "cross_attention":
            ctx = torch.cat([C_cnt_r, c_sty[:, None], c_traj[:, None]], dim=1)
            kv = []
            for b in self.blocks:
                k, v = b.ca.keys_values(ctx)
                kv.append((k.reshape((N, R) + k.shape[1:]), v.reshape((N, R) + v.shape[1:])))
            prefix = None
        else:
            kv = [None] * len(self.blocks)
            prefix = (C_cnt_r + self.prefix_pos).reshape(N, R, -1, D)
        final = self.final_ada(Fn.silu(sty + traj + e_r)).reshape(N, R, -1)
        return SamplingPlan(timesteps, prefix, sa, ff, kv, final, nb)

    @torch.no_grad()
    def step(self, plan: SamplingPlan, n: int, x_rows: torch.Tensor) -> torch.Tensor:
        """epsilon for step ``n`` of a plan; ``x_rows`` is (R, S, latent_dim)."""
        kv = [None if k is None else (k[0][n], k[1][n]) for k in plan.kv]
        prefix = None if plan.prefix is None else plan.prefix[n]
        return self._run(x_rows, prefix, [s[n] for s in plan.sa], [f[n] for f in plan.ff], kv, plan.final[n])

    @classmethod
    def from_config_dict(cls, d: dict) -> "Denoiser":
        return cls(config_from_dict(DenoiserConfig, d))
