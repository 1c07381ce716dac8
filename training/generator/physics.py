"""Physics-aware losses on decoded motion (paper eq. 6-8) and their timestep weighting (SPEC section 12).

Joint positions are in the generator frame (y up, metres, floor at y = 0), ``(B, T, 22, 3)``, recovered
with ``J(.)`` from de-normalised features. ``mask`` (B, T) marks valid frames; a frame difference counts
only when both of its frames are valid.
"""

from __future__ import annotations

import torch

from human_motion.skeleton import FOOT_LEFT, FOOT_RIGHT

FOOT_JOINTS: tuple[int, ...] = (FOOT_LEFT[0], FOOT_LEFT[1], FOOT_RIGHT[0], FOOT_RIGHT[1])  # ankles and feet
DELTA_V = 0.002  # m/frame: stance when the reference foot moves less than this
DELTA_H = 0.001  # m: penetration tolerance
UP = 1  # y


def _pair_mask(mask: torch.Tensor | None, like: torch.Tensor) -> torch.Tensor:
    if mask is None:
        return torch.ones(like.shape[0], like.shape[1] - 1, dtype=like.dtype, device=like.device)
    return (mask[:, 1:] & mask[:, :-1]).to(like.dtype)


def contact_loss(pred: torch.Tensor, ref: torch.Tensor, mask: torch.Tensor | None = None, feet=FOOT_JOINTS,
                 delta_v: float = DELTA_V, delta_h: float = DELTA_H) -> torch.Tensor:
    """Eq. 7 per sample ``(B,)``: in reference stance frames, hinge on predicted foot speed and penetration."""
    f = list(feet)
    v_ref = (ref[:, 1:, f] - ref[:, :-1, f]).norm(dim=-1)  # (B, T-1, F)
    stance = (v_ref < delta_v).to(pred.dtype)
    v_pred = (pred[:, 1:, f] - pred[:, :-1, f]).norm(dim=-1)
    h_pred = pred[:, 1:, f, UP]
    pen = stance * (torch.relu(v_pred - delta_v) + torch.relu(-h_pred - delta_h))
    m = _pair_mask(mask, pred)[..., None]
    return (pen * m).sum((1, 2)) / (m.sum((1, 2)) * len(f)).clamp_min(1.0)


def smoothness_loss(pred: torch.Tensor, ref: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Eq. 8 per sample ``(B,)``: L1 between predicted and reference velocities plus accelerations."""
    vp, vr = pred[:, 1:] - pred[:, :-1], ref[:, 1:] - ref[:, :-1]
    ap, ar = vp[:, 1:] - vp[:, :-1], vr[:, 1:] - vr[:, :-1]
    mv = _pair_mask(mask, pred)
    ma = mv[:, 1:] * mv[:, :-1]
    lv = ((vp - vr).abs().mean((-1, -2)) * mv).sum(1) / mv.sum(1).clamp_min(1.0)
    la = ((ap - ar).abs().mean((-1, -2)) * ma).sum(1) / ma.sum(1).clamp_min(1.0)
    return lv + la


def timestep_weight(alpha_bar: torch.Tensor, t: torch.Tensor, mode: str = "alpha_bar", t_max: int = 300) -> torch.Tensor:
    """Per-sample weight of the physics losses: alpha_bar_t, 1[t < t_max], or 1 ('none')."""
    if mode == "alpha_bar":
        return alpha_bar
    if mode == "threshold":
        return (t < t_max).to(alpha_bar.dtype)
    if mode == "none":
        return torch.ones_like(alpha_bar)
    raise ValueError(f"physics weighting must be alpha_bar, threshold or none, got {mode!r}")
