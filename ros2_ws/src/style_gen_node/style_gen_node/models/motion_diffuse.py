"""MotionDiffuse-style baseline (Zhang et al. 2022, simplified): label-to-motion diffusion on the raw features.

DDPM training / DDIM sampling directly on the normalised 263-dim features (no latent space), one token per frame,
up to ``max_frames`` (200) with a padding mask; the length of the motion is the request's. The text prompt of
MotionDiffuse is replaced by the data's labels: a content-label token and a style-label token (vocabularies of
the training split, stored in the config; index 0 of each is the 'no label' token). Denoiser: a transformer over
the frames whose sub-layers (self-attention with the padding mask, cross-attention to the two label tokens,
feed-forward) each end in MotionDiffuse's stylisation block (the sub-layer's output is layer-normed, scaled and
shifted by the timestep + label embedding, projected by a zero-initialised linear layer and added to the
residual stream). The network predicts the clean motion x0 (``prediction='x0'``, as MDM; the DDIM step uses
the epsilon it implies), not MotionDiffuse's epsilon: a residual stream narrower than the 263 feature channels (128
here, for CPU training) cannot carry the 263-dim noise an epsilon target asks it to reproduce -- measured with
``prediction='eps'``: the epsilon MSE stalls at 0.54 at t = 900 (the share of the noise outside a 128-dim
subspace) and DDIM samples diverge to a feature std of 22. ``'eps'`` is kept for a model wider than 263. Noise schedule: :class:`style_gen_node.diffusion.NoiseSchedule` (its
parameters are in the config; betas 1e-4 .. 0.02 as MotionDiffuse's, not the latent model's 0.00085 .. 0.012,
whose last alpha_bar of 0.005 leaves too much signal for raw features).

Classifier-free guidance: in training each label is replaced by the 'no label' token with probability
``p_drop`` (0.1), independently. At sampling ``eps = eps_uncond + w (eps_cond - eps_uncond)`` where the
unconditional branch keeps the content label and drops the style label, so ``w`` is a style intensity; the
bundle (``style_gen_node/baselines.py``) serves lambda as ``w = guidance x lambda``. No content motion, root
trajectory or exemplar enters: MotionDiffuse is a text-to-motion model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as Fn

from human_motion.features import FEATURE_DIM
from .common import config_from_dict, sinusoidal, sinusoidal_table
from ..diffusion import NoiseSchedule, branches_for, ddim_step, guide

NULL = 0  # the 'no label' token of both vocabularies


@dataclass
class MotionDiffuseConfig:
    feature_dim: int = FEATURE_DIM
    max_frames: int = 200
    d_model: int = 128
    layers: int = 4
    heads: int = 4
    ff: int = 256
    dropout: float = 0.1
    contents: list = field(default_factory=list)  # content-label vocabulary (token i + 1)
    styles: list = field(default_factory=list)  # style-label vocabulary (token i + 1)
    prediction: str = "x0"  # what the network outputs: "x0" (clean motion) or "eps" (noise)
    p_drop: float = 0.1
    guidance: float = 2.5  # CFG weight at lambda = 1
    sample_steps: int = 50  # default DDIM steps
    num_train_timesteps: int = 1000
    beta_start: float = 1e-4  # MotionDiffuse's DDPM range (through NoiseSchedule's sqrt-linear spacing: the
    beta_end: float = 0.02    # last alpha_bar is 7e-4, so pure noise is a fair start for raw features)

    def __post_init__(self) -> None:
        if self.prediction not in ("x0", "eps"):
            raise ValueError(f"prediction must be 'x0' or 'eps', got {self.prediction!r}")

    def schedule(self) -> NoiseSchedule:
        return NoiseSchedule(self.num_train_timesteps, self.beta_start, self.beta_end)


SIZES = {
    "default": MotionDiffuseConfig(),  # 1.5 M parameters, 3 MB in float16
    "tiny": MotionDiffuseConfig(d_model=32, layers=1, heads=2, ff=64, dropout=0.0),  # tests
}


class _Stylization(nn.Module):
    """MotionDiffuse's StylizationBlock: LN(h) * (1 + scale) + shift from the condition, SiLU, zero linear."""

    def __init__(self, d: int, dropout: float) -> None:
        super().__init__()
        self.emb = nn.Sequential(nn.SiLU(), nn.Linear(d, 2 * d))
        self.norm = nn.LayerNorm(d)
        self.out = nn.Sequential(nn.SiLU(), nn.Dropout(dropout), nn.Linear(d, d))
        nn.init.zeros_(self.out[-1].weight)
        nn.init.zeros_(self.out[-1].bias)

    def forward(self, h: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        scale, shift = self.emb(emb)[:, None].chunk(2, dim=-1)
        return self.out(self.norm(h) * (1.0 + scale) + shift)


class _Attention(nn.Module):
    def __init__(self, d: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.h, self.dropout = heads, dropout
        self.q, self.kv, self.o = nn.Linear(d, d), nn.Linear(d, 2 * d), nn.Linear(d, d)

    def forward(self, x: torch.Tensor, ctx: torch.Tensor, key_mask: torch.Tensor | None = None) -> torch.Tensor:
        B, N, D = x.shape
        q = self.q(x).reshape(B, N, self.h, -1).transpose(1, 2)
        k, v = (t.reshape(B, ctx.shape[1], self.h, -1).transpose(1, 2) for t in self.kv(ctx).chunk(2, dim=-1))
        am = None if key_mask is None else key_mask[:, None, None, :]
        o = Fn.scaled_dot_product_attention(q, k, v, attn_mask=am, dropout_p=self.dropout if self.training else 0.0)
        return self.o(o.transpose(1, 2).reshape(B, N, D))


class _Layer(nn.Module):
    def __init__(self, cfg: MotionDiffuseConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.n_sa, self.sa, self.st_sa = nn.LayerNorm(d), _Attention(d, cfg.heads, cfg.dropout), _Stylization(d, cfg.dropout)
        self.n_ca, self.ca, self.st_ca = nn.LayerNorm(d), _Attention(d, cfg.heads, cfg.dropout), _Stylization(d, cfg.dropout)
        self.n_ff = nn.LayerNorm(d)
        self.ff = nn.Sequential(nn.Linear(d, cfg.ff), nn.GELU(), nn.Dropout(cfg.dropout), nn.Linear(cfg.ff, d))
        self.st_ff = _Stylization(d, cfg.dropout)

    def forward(self, x, emb, labels, mask):
        h = self.n_sa(x)
        x = x + self.st_sa(self.sa(h, h, mask), emb)
        x = x + self.st_ca(self.ca(self.n_ca(x), labels), emb)
        return x + self.st_ff(self.ff(self.n_ff(x)), emb)


class MotionDiffuse(nn.Module):
    def __init__(self, cfg: MotionDiffuseConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or MotionDiffuseConfig()
        d = cfg.d_model
        self.x_in = nn.Linear(cfg.feature_dim, d)
        self.register_buffer("pos", sinusoidal_table(cfg.max_frames, d), persistent=False)
        self.t_mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.content_emb = nn.Embedding(len(cfg.contents) + 1, d)
        self.style_emb = nn.Embedding(len(cfg.styles) + 1, d)
        self.label_type = nn.Parameter(torch.randn(2, d) * 0.02)  # which token is the content / the style
        self.layers = nn.ModuleList(_Layer(cfg) for _ in range(cfg.layers))
        self.out_norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, cfg.feature_dim)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    # ------------------------------------------------------------------ labels
    def tokens(self, content: str, style: str) -> tuple[int, int]:
        """Label names -> (content token, style token); raises ValueError naming the vocabulary."""
        if content not in self.cfg.contents:
            raise ValueError(f"content label {content!r} is not in the model's vocabulary {list(self.cfg.contents)}")
        if style not in self.cfg.styles:
            raise ValueError(f"style label {style!r} is not in the model's vocabulary {list(self.cfg.styles)}")
        return self.cfg.contents.index(content) + 1, self.cfg.styles.index(style) + 1

    def drop_labels(self, cond: torch.Tensor, gen: torch.Generator | None = None, p: float | None = None) -> torch.Tensor:
        """Replace each label of ``cond`` (B, 2) by the 'no label' token with probability ``p`` (CFG training)."""
        p = self.cfg.p_drop if p is None else p
        drop = (torch.rand(cond.shape, generator=gen) < p).to(cond.device)
        return torch.where(drop, torch.full_like(cond, NULL), cond)

    # ------------------------------------------------------------------ network
    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """epsilon for ``x_t`` (B, T, 263) at integer timesteps ``t`` (B,), labels ``cond`` (B, 2) long
        (content token, style token; 0 = none), ``mask`` (B, T) bool valid frames."""
        B, T, _ = x_t.shape
        if T > self.cfg.max_frames:
            raise ValueError(f"motion of {T} frames exceeds max_frames {self.cfg.max_frames}")
        lab = torch.stack([self.content_emb(cond[:, 0]), self.style_emb(cond[:, 1])], dim=1) + self.label_type
        emb = self.t_mlp(sinusoidal(t, self.cfg.d_model)) + lab.sum(1)
        h = self.x_in(x_t) + self.pos[:T]
        for layer in self.layers:
            h = layer(h, emb, lab, mask)
        out = self.head(self.out_norm(h))
        return out if mask is None else out * mask[..., None].to(out.dtype)

    def eps_and_x0(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor, sched: NoiseSchedule,
                   mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(epsilon, x0) predicted for ``x_t`` at ``t``, whichever of the two the network outputs."""
        out = self(x_t, t, cond, mask)
        ab = sched.alpha_bar(t).view(-1, 1, 1)
        if self.cfg.prediction == "eps":
            return out, (x_t - (1.0 - ab).sqrt() * out) / ab.sqrt()
        return (x_t - ab.sqrt() * out) / (1.0 - ab).sqrt(), out

    # ------------------------------------------------------------------ sampling
    @torch.no_grad()
    def sample(self, cond: torch.Tensor, num_frames: int, guidance: float = 1.0, steps: int | None = None,
               noise: torch.Tensor | None = None, seed: int = 0, schedule: NoiseSchedule | None = None) -> torch.Tensor:
        """DDIM (eta 0) with classifier-free guidance on the style label -> normalised features (B, T, 263).

        ``guidance`` w: eps = eps(content, no style) + w (eps(content, style) - eps(content, no style));
        w = 1 (0) runs only the conditional (style-free) pass.
        """
        sched = schedule or self.cfg.schedule()
        steps = steps or self.cfg.sample_steps
        B = cond.shape[0]
        dev = next(self.parameters()).device
        cond = cond.to(dev)
        if noise is None:
            noise = torch.randn(B, num_frames, self.cfg.feature_dim, generator=torch.Generator().manual_seed(int(seed)))
        x = noise.to(dev, torch.float32)
        uncond = cond.clone()
        uncond[:, 1] = NULL
        br = branches_for(guidance)
        rows = {"cond": cond, "uncond": uncond, "both": torch.cat([uncond, cond])}[br]
        ts = sched.ddim_timesteps(steps).tolist()
        ac = sched.alphas_cumprod
        for n, t in enumerate(ts):
            xin = torch.cat([x, x]) if br == "both" else x
            eps, _ = self.eps_and_x0(xin, torch.full((xin.shape[0],), t, dtype=torch.int64, device=dev), rows, sched)
            if br == "both":
                eps = guide(eps[:B], eps[B:], guidance)
            ab_prev = float(ac[ts[n + 1]]) if n + 1 < len(ts) else 1.0
            x = ddim_step(x, eps, float(ac[t]), ab_prev)
        return x

    @classmethod
    def from_config_dict(cls, d: dict) -> "MotionDiffuse":
        return cls(config_from_dict(MotionDiffuseConfig, d))


def diffusion_loss(model: MotionDiffuse, sched: NoiseSchedule, x0: torch.Tensor, mask: torch.Tensor,
                   cond: torch.Tensor, gen: torch.Generator | None = None, t: torch.Tensor | None = None,
                   drop: bool = True) -> torch.Tensor:
    """Masked MSE of one DDPM training step on what the network predicts (x0 or epsilon; labels dropped for CFG
    when ``drop``)."""
    B = x0.shape[0]
    if t is None:
        t = torch.randint(0, sched.num_train_timesteps, (B,), generator=gen)
    t = t.to(x0.device)
    noise = torch.randn(x0.shape, generator=gen).to(x0.device)
    if drop:
        cond = model.drop_labels(cond, gen)
    out = model(sched.q_sample(x0, t, noise), t, cond, mask)
    target = noise if model.cfg.prediction == "eps" else x0
    m = mask[..., None].to(x0.dtype)
    return (((out - target) ** 2) * m).sum() / (m.sum() * x0.shape[-1]).clamp_min(1.0)
