"""Motion Puzzle-style baseline (Jang et al. 2022, simplified): body-part style codes applied by AdaIN.

A 1-D temporal convolutional autoencoder on the normalised 263-dim features:
  * content encoder: all channels -> conv + instance normalisation (which removes each channel's temporal
    mean / variance, the style statistics) -> two stride-2 downsamplings -> content code ``(B, hidden, T/4)``;
  * style encoder: one small conv branch per body part, run on that part's feature channels only, each
    pooled over time into one code -> ``(B, 3, style_dim)`` (torso, arms, legs; :data:`PART_NAMES`);
  * decoder: residual conv blocks and upsampling over the content code (plus the content's root trajectory,
    normalised dims 0:3, kept as the content's as in the paper's setting); every normalisation is an AdaIN
    whose channels are split into three part groups, group p modulated (scale, shift) by part p's code; the
    output head of part p reads only group p and writes only part p's feature channels.

Body parts over the HumanML3D layout (root 0:4, ric 4:67, rot 67:193, local velocity 193:259, contacts
259:263), grouped by the SMPL-22 joint each channel belongs to (:func:`part_columns`):
  torso  root channels (0:4 and the root velocity), spine1-3, neck, head
  arms   collars, shoulders, elbows, wrists
  legs   hips, knees, ankles, feet, the four foot contacts

Style intensity lambda: the part codes are ``s(content) + lambda (s(exemplar) - s(content))`` (lambda = 0 gives
the content's own style, 1 the exemplar's, > 1 extrapolates). Rows of one batch share their length T (instance
statistics are per sequence; there is no padding mask). Losses: ``training/baselines/train_motion_puzzle.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as Fn

from human_motion.features import FEATURE_DIM, RIC_SLICE
from human_motion.parts import LEG_JOINTS, UPPER_JOINTS, _joint_columns
from human_motion.skeleton import SMPL22_JOINT_NAMES
from .common import config_from_dict

PART_NAMES = ("torso", "arms", "legs")
ARM_JOINTS = tuple(i for i, n in enumerate(SMPL22_JOINT_NAMES) if any(k in n for k in ("collar", "shoulder", "elbow", "wrist")))
TORSO_JOINTS = tuple(j for j in UPPER_JOINTS if j not in ARM_JOINTS)  # spine1-3, neck, head
ROOT_COLUMNS = tuple(range(0, RIC_SLICE.start)) + (193, 194, 195)  # yaw vel, xz vel, height; root velocity
CONTACT_COLUMNS = (259, 260, 261, 262)


def part_columns() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Feature columns of (torso, arms, legs): a partition of the 263 channels."""
    torso = np.concatenate([np.array(ROOT_COLUMNS), _joint_columns(TORSO_JOINTS)])
    arms = _joint_columns(ARM_JOINTS)
    legs = np.concatenate([_joint_columns(LEG_JOINTS), np.array(CONTACT_COLUMNS)])
    return tuple(np.sort(c) for c in (torso, arms, legs))


@dataclass
class MotionPuzzleConfig:
    feature_dim: int = FEATURE_DIM
    hidden: int = 144  # content / decoder channels; split into 3 part groups (must be divisible by 3)
    enc_blocks: int = 2  # residual blocks at the content code's resolution (encoder; the decoder has as many)
    down: int = 2  # stride-2 temporal downsamplings of the content encoder (the decoder upsamples as often)
    kernel: int = 5
    style_hidden: int = 64  # per part
    style_dim: int = 64  # per part
    style_layers: int = 3  # stride-2 conv layers per part branch
    traj_dim: int = 3  # the content's root trajectory (normalised dims 0:3) given to the decoder
    max_frames: int = 200

    def __post_init__(self) -> None:
        if self.hidden % len(PART_NAMES):
            raise ValueError(f"hidden must be divisible by {len(PART_NAMES)}, got {self.hidden}")

    @property
    def code_size(self) -> int:
        """Length of the flattened part codes (the exemplar's 'style embedding')."""
        return len(PART_NAMES) * self.style_dim


def _conv(cin: int, cout: int, k: int, stride: int = 1) -> nn.Conv1d:
    return nn.Conv1d(cin, cout, k, stride=stride, padding=(k - stride + 1) // 2 if stride > 1 else k // 2)


class _INBlock(nn.Module):
    """Residual conv block with instance normalisation (content encoder)."""

    def __init__(self, ch: int, k: int) -> None:
        super().__init__()
        self.c1, self.c2 = _conv(ch, ch, k), _conv(ch, ch, k)
        self.n1, self.n2 = nn.InstanceNorm1d(ch), nn.InstanceNorm1d(ch)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        y = Fn.leaky_relu(self.n1(self.c1(h)), 0.2)
        return h + self.n2(self.c2(y))


class PartAdaIN(nn.Module):
    """Instance normalisation whose scale / shift come from the part codes: channel group p <- code p."""

    def __init__(self, ch: int, style_dim: int, parts: int = len(PART_NAMES)) -> None:
        super().__init__()
        self.parts, self.group = parts, ch // parts
        self.norm = nn.InstanceNorm1d(ch, affine=False)
        self.affine = nn.ModuleList(nn.Linear(style_dim, 2 * self.group) for _ in range(parts))
        for lin in self.affine:  # start as plain instance norm
            nn.init.zeros_(lin.weight)
            nn.init.zeros_(lin.bias)

    def forward(self, h: torch.Tensor, codes: torch.Tensor) -> torch.Tensor:
        """h (B, ch, T), codes (B, parts, style_dim)."""
        gb = [lin(codes[:, p]) for p, lin in enumerate(self.affine)]
        gamma = torch.cat([g[:, :self.group] for g in gb], dim=1)[..., None]
        beta = torch.cat([g[:, self.group:] for g in gb], dim=1)[..., None]
        return self.norm(h) * (1.0 + gamma) + beta


class _AdaINBlock(nn.Module):
    def __init__(self, ch: int, k: int, style_dim: int) -> None:
        super().__init__()
        self.c1, self.c2 = _conv(ch, ch, k), _conv(ch, ch, k)
        self.n1, self.n2 = PartAdaIN(ch, style_dim), PartAdaIN(ch, style_dim)

    def forward(self, h: torch.Tensor, codes: torch.Tensor) -> torch.Tensor:
        y = Fn.leaky_relu(self.n1(self.c1(h), codes), 0.2)
        return h + self.n2(self.c2(y), codes)


class _Up(nn.Module):
    def __init__(self, ch: int, k: int, style_dim: int) -> None:
        super().__init__()
        self.conv = _conv(ch, ch, k)
        self.norm = PartAdaIN(ch, style_dim)

    def forward(self, h: torch.Tensor, codes: torch.Tensor) -> torch.Tensor:
        h = Fn.interpolate(h, scale_factor=2, mode="nearest")
        return Fn.leaky_relu(self.norm(self.conv(h), codes), 0.2)


SIZES = {
    "default": MotionPuzzleConfig(),  # 1.8 M parameters, 3.6 MB in float16
    "tiny": MotionPuzzleConfig(hidden=24, enc_blocks=1, kernel=3, style_hidden=16, style_dim=8, style_layers=1),  # tests
}


class _PartStyleBranch(nn.Module):
    """One body part's channels (B, C_p, T) -> its style code (B, style_dim): strided convs, temporal mean."""

    def __init__(self, cin: int, cfg: MotionPuzzleConfig) -> None:
        super().__init__()
        h = cfg.style_hidden
        layers = [_conv(cin, h, cfg.kernel), nn.LeakyReLU(0.2)]
        for _ in range(cfg.style_layers):
            layers += [_conv(h, h, 4, stride=2), nn.LeakyReLU(0.2)]
        self.net = nn.Sequential(*layers)
        self.out = nn.Linear(h, cfg.style_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.net(x).mean(-1))


class MotionPuzzle(nn.Module):
    def __init__(self, cfg: MotionPuzzleConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or MotionPuzzleConfig()
        H, k, S = cfg.hidden, cfg.kernel, cfg.style_dim
        cols = part_columns()
        for name, c in zip(PART_NAMES, cols):
            self.register_buffer(f"cols_{name}", torch.as_tensor(c, dtype=torch.int64), persistent=False)
        # content encoder
        self.c_in = _conv(cfg.feature_dim, H, k)
        self.c_in_norm = nn.InstanceNorm1d(H)
        self.c_down = nn.ModuleList(_conv(H, H, 4, stride=2) for _ in range(cfg.down))
        self.c_down_norm = nn.ModuleList(nn.InstanceNorm1d(H) for _ in range(cfg.down))
        self.c_blocks = nn.ModuleList(_INBlock(H, k) for _ in range(cfg.enc_blocks))
        # style encoder: one branch per part
        self.s_branches = nn.ModuleList(_PartStyleBranch(len(c), cfg) for c in cols)
        # decoder
        self.traj_in = nn.Conv1d(cfg.traj_dim, H, 1)
        self.d_blocks = nn.ModuleList(_AdaINBlock(H, k, S) for _ in range(cfg.enc_blocks))
        self.d_up = nn.ModuleList(_Up(H, k, S) for _ in range(cfg.down))
        G = H // len(PART_NAMES)
        self.d_out = nn.ModuleList(_conv(G, len(c), k) for c in cols)

    # ------------------------------------------------------------------ helpers
    @property
    def stride(self) -> int:
        return 2 ** self.cfg.down

    def columns(self) -> list[torch.Tensor]:
        return [getattr(self, f"cols_{n}") for n in PART_NAMES]

    def _pad(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, C) -> (B, C, T') with T' the next multiple of the stride (edge frames repeated)."""
        T = x.shape[1]
        Tp = -(-T // self.stride) * self.stride
        h = x.transpose(1, 2)
        if Tp != T:
            h = Fn.pad(h, (0, Tp - T), mode="replicate")
        return h

    # ------------------------------------------------------------------ API
    def content_code(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised features (B, T, 263) -> instance-normalised content code (B, hidden, ceil(T/4))."""
        if x.shape[1] < 2 * self.stride:
            raise ValueError(f"motion of {x.shape[1]} frames is too short (at least {2 * self.stride})")
        h = Fn.leaky_relu(self.c_in_norm(self.c_in(self._pad(x))), 0.2)
        for conv, norm in zip(self.c_down, self.c_down_norm):
            h = Fn.leaky_relu(norm(conv(h)), 0.2)
        for blk in self.c_blocks:
            h = blk(h)
        return h

    def style_codes(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised features (B, T, 263), any T >= 1 -> part codes (B, 3, style_dim)."""
        h = x.transpose(1, 2)
        if h.shape[-1] < self.stride * 2:  # very short exemplars: repeat the edge so the strided convs have frames
            h = Fn.pad(h, (0, self.stride * 2 - h.shape[-1]), mode="replicate")
        return torch.stack([br(h[:, c]) for br, c in zip(self.s_branches, self.columns())], dim=1)

    def decode(self, content: torch.Tensor, traj: torch.Tensor, codes: torch.Tensor, num_frames: int) -> torch.Tensor:
        """content code (B, hidden, T'), trajectory (B, T, 3), part codes (B, 3, style_dim) -> (B, T, 263)."""
        tr = self._pad(traj)
        h = content + Fn.avg_pool1d(self.traj_in(tr), self.stride)
        for blk in self.d_blocks:
            h = blk(h, codes)
        for up in self.d_up:
            h = up(h, codes)
        G = self.cfg.hidden // len(PART_NAMES)
        out = h.new_zeros(h.shape[0], self.cfg.feature_dim, h.shape[-1])
        for p, (head, c) in enumerate(zip(self.d_out, self.columns())):
            out = out.index_copy(1, c, head(h[:, p * G:(p + 1) * G]))
        return out[..., :num_frames].transpose(1, 2)

    def forward(self, content: torch.Tensor, style: torch.Tensor | None = None,
                codes: torch.Tensor | None = None) -> torch.Tensor:
        """Content (B, T, 263) with the style of ``style`` (B, T_s, 263) or of given part ``codes``."""
        if codes is None:
            codes = self.style_codes(content if style is None else style)
        return self.decode(self.content_code(content), content[..., 0:self.cfg.traj_dim], codes, content.shape[1])

    def transfer(self, content: torch.Tensor, exemplar_codes: torch.Tensor, lam: float = 1.0) -> torch.Tensor:
        """Stylise ``content`` at intensity ``lam``: codes = own + lam (exemplar - own); exemplar_codes
        (B, 3, style_dim) or flattened (B, 3 * style_dim)."""
        ex = exemplar_codes.reshape(exemplar_codes.shape[0], len(PART_NAMES), self.cfg.style_dim)
        own = self.style_codes(content)
        return self.forward(content, codes=own + float(lam) * (ex.to(own.dtype) - own))

    @classmethod
    def from_config_dict(cls, d: dict) -> "MotionPuzzle":
        return cls(config_from_dict(MotionPuzzleConfig, d))
