"""Motion VAE with a fixed-length latent token sequence (MLD style), over temporal patches.

Input: normalised 263-dim features ``(B, T, 263)`` with a validity mask ``(B, T)`` (T <= max_frames).
Frames are grouped into patches of ``patch`` frames (one transformer token each: 4-15x faster than one
token per frame on these CPUs, SPEC section 13). The encoder prepends ``latent_tokens`` learned query
tokens to the patch tokens; their outputs give the Gaussian posterior ``(mu, logvar)`` of a
``(latent_tokens, latent_dim)`` latent. The decoder concatenates the projected latent tokens with one
query per output patch (sinusoidal position) and maps the query outputs back to frames, so one latent
decodes to any length up to ``max_frames``.

With ``aligned=True`` the latent tokens ARE the patch tokens (no learned queries): token k holds frames
``[k * patch, (k + 1) * patch)``, so the sequence length is still fixed (``max_patches``; tokens past a
shorter motion's end are exactly zero) but every token keeps its own slice of time. Measured reason: the
query-token latent (8 x 32 for 200 frames) reconstructs a walk as a near-mean pose gliding along the path
(1.5 % foot-contact frames vs 52 % real), because no token owns a step; the time-aligned latent keeps the
step structure the contact rule and the style network look at. Loss (training/generator/train_vae.py): SmoothL1 on features
+ SmoothL1 on joints via ``J(.)`` + KL. The posterior mean is the content latent the denoiser uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn

from human_motion.features import FEATURE_DIM
from .common import config_from_dict, sinusoidal_table


@dataclass
class VAEConfig:
    feature_dim: int = FEATURE_DIM
    max_frames: int = 200  # 10 s at 20 fps
    patch: int = 4
    d_model: int = 128
    layers: int = 2  # encoder layers; the decoder has as many
    heads: int = 4
    ff: int = 256
    latent_tokens: int = 8
    latent_dim: int = 32
    dropout: float = 0.1
    aligned: bool = False  # latent tokens = patch tokens (time-aligned); needs latent_tokens == max_patches
    overlap: bool = False  # aligned only: patches read and written by a conv of width 2 * patch (no seams)

    @property
    def max_patches(self) -> int:
        return -(-self.max_frames // self.patch)


def _encoder(cfg: VAEConfig, layers: int) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(cfg.d_model, cfg.heads, cfg.ff, cfg.dropout, activation="gelu",
                                       batch_first=True, norm_first=True)
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)


class MotionVAE(nn.Module):
    def __init__(self, cfg: VAEConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or VAEConfig()
        if cfg.aligned and cfg.latent_tokens != cfg.max_patches:
            raise ValueError(f"an aligned VAE needs latent_tokens == ceil(max_frames / patch) = {cfg.max_patches}, "
                             f"got {cfg.latent_tokens}")
        if cfg.overlap and not cfg.aligned:
            raise ValueError("overlap needs aligned=True")
        pdim = cfg.patch * cfg.feature_dim
        p, k = cfg.patch, 2 * cfg.patch
        # overlapping patches: a per-patch linear map decodes each token's frames independently, and the
        # measured result is a step at every patch boundary (A_pos ~2x real); width-2p kernels blend neighbours
        self.patch_in = (nn.Conv1d(cfg.feature_dim, cfg.d_model, k, stride=p, padding=p // 2) if cfg.overlap
                         else nn.Linear(pdim, cfg.d_model))
        if not cfg.aligned:  # learned query tokens that gather the latent (aligned: the patch tokens are it)
            self.query = nn.Parameter(torch.randn(cfg.latent_tokens, cfg.d_model) * 0.02)
            self.latent_pos = nn.Parameter(torch.randn(cfg.latent_tokens, cfg.d_model) * 0.02)
            self.out_query = nn.Parameter(torch.zeros(cfg.d_model))
        self.enc = _encoder(cfg, cfg.layers)
        self.enc_norm = nn.LayerNorm(cfg.d_model)
        self.to_stats = nn.Linear(cfg.d_model, 2 * cfg.latent_dim)
        self.latent_in = nn.Linear(cfg.latent_dim, cfg.d_model)
        self.dec = _encoder(cfg, cfg.layers)
        self.dec_norm = nn.LayerNorm(cfg.d_model)
        self.patch_out = (nn.ConvTranspose1d(cfg.d_model, cfg.feature_dim, k, stride=p, padding=p // 2) if cfg.overlap
                          else nn.Linear(cfg.d_model, pdim))
        self.register_buffer("pos", sinusoidal_table(cfg.max_patches, cfg.d_model), persistent=False)

    # ------------------------------------------------------------------ helpers
    def _patchify(self, x: torch.Tensor, mask: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        B, T, Fd = x.shape
        p = self.cfg.patch
        if T > self.cfg.max_frames:
            raise ValueError(f"motion of {T} frames is longer than the VAE's max_frames {self.cfg.max_frames}")
        if mask is None:
            mask = torch.ones(B, T, dtype=torch.bool, device=x.device)
        x = x * mask[..., None].to(x.dtype)
        P = -(-T // p)
        pad = P * p - T
        if pad:
            x = torch.cat([x, x.new_zeros(B, pad, Fd)], dim=1)
            mask = torch.cat([mask, mask.new_zeros(B, pad)], dim=1)
        return x.reshape(B, P, p * Fd), mask.reshape(B, P, p).any(-1)

    def _patch_mask(self, mask: torch.Tensor) -> torch.Tensor:
        B, T = mask.shape
        p = self.cfg.patch
        P = -(-T // p)
        if P * p != T:
            mask = torch.cat([mask, mask.new_zeros(B, P * p - T)], dim=1)
        return mask.reshape(B, P, p).any(-1)

    # ------------------------------------------------------------------ API
    def encode(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior ``(mu, logvar)``, each ``(B, latent_tokens, latent_dim)``."""
        tok, pmask = self._patchify(x, mask)
        P = tok.shape[1]
        if self.cfg.overlap:  # (B, P, p*F) -> frames (B, F, P*p) -> conv -> (B, P, d)
            frames = tok.reshape(tok.shape[0], P * self.cfg.patch, self.cfg.feature_dim).transpose(1, 2)
            h = self.patch_in(frames).transpose(1, 2) + self.pos[:P]
        else:
            h = self.patch_in(tok) + self.pos[:P]
        if self.cfg.aligned:
            return self._encode_aligned(h, pmask)
        B, S = h.shape[0], self.cfg.latent_tokens
        h = torch.cat([self.query.expand(B, -1, -1), h], dim=1)
        kpm = torch.cat([pmask.new_ones(B, S), pmask], dim=1)
        h = self.enc_norm(self.enc(h, src_key_padding_mask=~kpm))
        mu, logvar = self.to_stats(h[:, :S]).chunk(2, dim=-1)
        return mu, logvar.clamp(-20.0, 10.0)

    def _encode_aligned(self, h: torch.Tensor, pmask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        B, P, _ = h.shape
        h = self.enc_norm(self.enc(h, src_key_padding_mask=~pmask))
        mu, logvar = self.to_stats(h).chunk(2, dim=-1)
        keep = pmask[..., None].to(mu.dtype)
        mu, logvar = mu * keep, logvar * keep  # padding tokens: exactly N(0, I), decoded as nothing
        S = self.cfg.latent_tokens
        if P < S:
            mu = torch.cat([mu, mu.new_zeros(B, S - P, mu.shape[-1])], dim=1)
            logvar = torch.cat([logvar, logvar.new_zeros(B, S - P, logvar.shape[-1])], dim=1)
        return mu, logvar.clamp(-20.0, 10.0)

    def encode_mean(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        return self.encode(x, mask)[0]

    def decode(self, z: torch.Tensor, num_frames: int, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Latent ``(B, S, latent_dim)`` -> normalised features ``(B, num_frames, 263)``.

        ``mask`` (B, num_frames) marks the valid frames of each item (padding is ignored as keys and
        decoded as zeros); without it every item is ``num_frames`` long.
        """
        B, S = z.shape[0], z.shape[1]
        if num_frames > self.cfg.max_frames or num_frames < 1:
            raise ValueError(f"num_frames must be 1..{self.cfg.max_frames}, got {num_frames}")
        p = self.cfg.patch
        P = -(-num_frames // p)
        if mask is None:
            pmask = torch.ones(B, P, dtype=torch.bool, device=z.device)
        else:
            pmask = self._patch_mask(mask)
        if self.cfg.aligned:
            h = self.latent_in(z[:, :P]) + self.pos[:P]
            h = self.dec_norm(self.dec(h, src_key_padding_mask=~pmask))
            if self.cfg.overlap:
                out = self.patch_out(h.transpose(1, 2)).transpose(1, 2)[:, :num_frames]
            else:
                out = self.patch_out(h).reshape(B, P * p, self.cfg.feature_dim)[:, :num_frames]
            return out * mask[..., None].to(out.dtype) if mask is not None else out
        lat = self.latent_in(z) + self.latent_pos
        q = (self.out_query + self.pos[:P]).expand(B, -1, -1)
        h = torch.cat([lat, q], dim=1)
        kpm = torch.cat([pmask.new_ones(B, S), pmask], dim=1)
        h = self.dec_norm(self.dec(h, src_key_padding_mask=~kpm))
        out = self.patch_out(h[:, S:]).reshape(B, P * p, self.cfg.feature_dim)[:, :num_frames]
        if mask is not None:
            out = out * mask[..., None].to(out.dtype)
        return out

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None, sample: bool = True):
        """Reconstruction, mu, logvar (the reparameterised sample when ``sample``)."""
        mu, logvar = self.encode(x, mask)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar) if sample else mu
        return self.decode(z, x.shape[1], mask), mu, logvar

    @classmethod
    def from_config_dict(cls, d: dict) -> "MotionVAE":
        return cls(config_from_dict(VAEConfig, d))


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(q || N(0, I)) averaged over all latent entries."""
    return 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).mean()
