"""Named configurations: model sizes (default / tiny) and the diffusion variants of the evaluation.

Variants (paper tables 2 and 4):
  full         cross-attention fusion, contact + smoothness losses
  no_contact   w/o contact loss
  no_smooth    w/o smoothness loss
  no_both      w/o both physics losses
  mcm_ldm      modulation-only fusion (MCM-LDM style: content tokens prepended, style/trajectory by adaLN only),
               no physics losses; its paper uses guidance 2.5 at test time
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from style_gen_node.models.denoiser import DenoiserConfig
from style_gen_node.models.style_encoder import StyleEncoderConfig
from style_gen_node.models.vae import VAEConfig

SIZES = {
    "default": {
        "vae": VAEConfig(),
        "style_encoder": StyleEncoderConfig(),
        "denoiser": DenoiserConfig(),
    },
    # v2: 25 latent tokens (one per 8 frames) x 16: the default's 8 x 32 latent for up to 200 frames decodes a
    # walk into a near-mean pose gliding along the path (reconstruction keeps ~1 % of the foot-contact frames)
    "v2": {
        "vae": VAEConfig(latent_tokens=25, latent_dim=16),
        "style_encoder": StyleEncoderConfig(),
        "denoiser": DenoiserConfig(latent_tokens=25, latent_dim=16),
    },
    # time-aligned latent: 25 tokens x 16, token k = frames 8k..8k+7 (models/vae.py says why)
    "aligned": {
        "vae": VAEConfig(patch=8, latent_tokens=25, latent_dim=16, aligned=True, overlap=True),
        "style_encoder": StyleEncoderConfig(),
        "denoiser": DenoiserConfig(latent_tokens=25, latent_dim=16),
    },
    "tiny": {  # tests and smoke runs only
        "vae": VAEConfig(d_model=32, layers=1, heads=2, ff=64, patch=8, latent_tokens=25, latent_dim=8, dropout=0.0,
                         aligned=True, overlap=True),
        "style_encoder": StyleEncoderConfig(hidden=32, blocks=1, embed_dim=16, dropout=0.0),
        "denoiser": DenoiserConfig(latent_tokens=25, latent_dim=8, d_model=32, blocks=1, heads=2, ff=64, style_dim=16,
                                   content_tokens=6, dropout=0.0),
    },
}


@dataclass(frozen=True)
class Variant:
    name: str
    fusion: str = "cross_attention"
    w_contact: float = 10.0
    w_smooth: float = 10.0
    physics_weighting: str = "alpha_bar"  # or "threshold" (t < physics_t_max) or "none"
    physics_t_max: int = 300
    p_drop: float = 0.25
    eval_guidance: float = 1.0
    # style loss on the decoded x0_hat through the frozen style encoder (not a judge): 1 - cos(embedding of the
    # decoded motion, embedding of the target), weighted like the physics terms (towards small t)
    w_style: float = 0.0

    @property
    def physics(self) -> bool:
        return self.w_contact > 0 or self.w_smooth > 0

    @property
    def decodes(self) -> bool:
        """Whether the loss needs the decoded x0_hat at all (physics terms or the style loss)."""
        return self.physics or self.w_style > 0

    @property
    def out_file(self) -> str:
        return "denoiser.pt" if self.name == "full" else f"denoiser_{self.name}.pt"


_FULL = Variant("full")
VARIANTS = {
    "full": _FULL,
    "no_contact": replace(_FULL, name="no_contact", w_contact=0.0),
    "no_smooth": replace(_FULL, name="no_smooth", w_smooth=0.0),
    "no_both": replace(_FULL, name="no_both", w_contact=0.0, w_smooth=0.0),
    "mcm_ldm": replace(_FULL, name="mcm_ldm", fusion="modulation", w_contact=0.0, w_smooth=0.0, eval_guidance=2.5),
}


def denoiser_config(size: str, vae_cfg: VAEConfig, style_dim: int, variant: Variant) -> DenoiserConfig:
    """The denoiser config of a size, matched to the VAE latent and style embedding it is trained with."""
    base = SIZES[size]["denoiser"]
    return replace(base, latent_tokens=vae_cfg.latent_tokens, latent_dim=vae_cfg.latent_dim, style_dim=style_dim,
                   max_frames=vae_cfg.max_frames, fusion=variant.fusion)
