"""HumanML3D 263-dim motion features and the differentiable ``J(.)`` (features -> joints).

Layout (T joint frames give T-1 feature frames):
  [0]        root yaw velocity (half the per-frame yaw increment, radians)
  [1:3]      root xz velocity in the facing frame (m/frame)
  [3]        root height (m)
  [4:67]     21 joints root-relative in xz, rotated to face +Z ("ric")
  [67:193]   21 x 6-D rotations from HumanML3D's naive IK (not SMPL rotations)
  [193:259]  22 joint velocities in the facing frame
  [259:263]  foot contacts (L ankle, L foot, R ankle, R foot)

The extraction reproduces the reference pipeline's behaviour (checked against its golden
vector), including two quirks that matter for matching it:
  * the per-frame facing used for the root rotation unpacks the face joints as
    (l_hip, r_hip, ...) although they are stored as (r_hip, l_hip, ...), so the hip vector
    enters with the opposite sign and the facing is shoulders-minus-hips; the frame-0 facing
    used to turn the clip towards +Z uses the proper hips-plus-shoulders sum;
  * that facing is smoothed with a Gaussian (sigma 20 frames, edge-replicated);
  * the frame-0 root rotation is identity (so dim 0 of frame 0 carries the jump to frame 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from styleg1_common.geometry import quat_between, quat_conj, quat_mul, quat_rotate, quat_to_cont6d_wxyz

from .skeleton import (
    FACE_JOINTS,
    FOOT_LEFT,
    FOOT_RIGHT,
    KINEMATIC_CHAINS,
    LEG_SCALE_JOINTS,
    NUM_JOINTS,
    RAW_OFFSETS,
    SMPL22_PARENTS,
    bone_lengths,
)

FEATURE_DIM: int = 263
RIC_SLICE = slice(4, 4 + (NUM_JOINTS - 1) * 3)  # 4:67
ROT_SLICE = slice(67, 67 + (NUM_JOINTS - 1) * 6)  # 67:193
VEL_SLICE = slice(193, 193 + NUM_JOINTS * 3)  # 193:259
CONTACT_SLICE = slice(259, 263)
#: Named blocks, used by tests (tolerances) and by the normalisation statistics.
BLOCKS: dict[str, slice] = {
    "root_rot_vel": slice(0, 1),
    "root_lin_vel": slice(1, 3),
    "root_y": slice(3, 4),
    "ric": RIC_SLICE,
    "rot": ROT_SLICE,
    "vel": VEL_SLICE,
    "contact": CONTACT_SLICE,
}


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def gaussian_smooth(x: np.ndarray, sigma: float, truncate: float = 4.0) -> np.ndarray:
    """1-D Gaussian filter along axis 0 with edge replication (scipy's mode='nearest')."""
    if sigma <= 0:
        return x.copy()
    radius = int(truncate * sigma + 0.5)
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    pad = np.concatenate([np.repeat(x[:1], radius, 0), x, np.repeat(x[-1:], radius, 0)], axis=0)
    out = np.zeros_like(x, dtype=np.float64)
    for i, w in enumerate(k):
        out += w * pad[i:i + len(x)]
    return out


# ----------------------------------------------------------------------------- pipeline steps

def _facing_forward(joints: np.ndarray, reference_quirk: bool) -> np.ndarray:
    """Horizontal forward direction per frame from hips and shoulders (unnormalised after cross)."""
    r_hip, l_hip, r_sdr, l_sdr = FACE_JOINTS
    hips = joints[..., r_hip, :] - joints[..., l_hip, :]
    if reference_quirk:
        hips = -hips  # see module docstring
    across = _normalize(hips + (joints[..., r_sdr, :] - joints[..., l_sdr, :]))
    return np.cross(np.array([0.0, 1.0, 0.0]), across)


def naive_ik(joints: np.ndarray, smooth_sigma: float = 20.0, identity_first_frame: bool = True) -> np.ndarray:
    """HumanML3D's naive IK: per-joint local quaternions ``(T, 22, 4)`` from positions.

    Joint 0 holds the root (facing) rotation that turns the body to face +Z. Each bone's
    global rotation is the shortest arc from its rest direction to its observed direction;
    locals are taken relative to the accumulated chain rotation (arm chains from the root).
    ``identity_first_frame`` forces the frame-0 root rotation to identity before the chains
    are walked: the golden vector shows the reference did this (the clip was already turned
    to face +Z with the unquirked facing), and without it frame 0 differs by ~0.1 rad.
    """
    fwd = _facing_forward(joints, reference_quirk=True)
    if smooth_sigma > 0:
        fwd = gaussian_smooth(fwd, smooth_sigma)
    fwd = _normalize(fwd)
    root = quat_between(fwd, np.broadcast_to([0.0, 0.0, 1.0], fwd.shape)).copy()
    if identity_first_frame:
        root[0] = [1.0, 0.0, 0.0, 0.0]
    quats = np.zeros(joints.shape[:-1] + (4,))
    quats[:, 0] = root
    for chain in KINEMATIC_CHAINS:
        acc = root
        for parent, child in zip(chain[:-1], chain[1:]):
            u = np.broadcast_to(RAW_OFFSETS[child], fwd.shape)
            v = _normalize(joints[:, child] - joints[:, parent])
            loc = quat_mul(quat_conj(acc), quat_between(u, v))
            quats[:, child] = loc
            acc = quat_mul(acc, loc)
    return quats


def uniform_skeleton(joints: np.ndarray, target_offsets: np.ndarray | None = None) -> np.ndarray:
    """Re-pose the clip on a target skeleton (HumanML3D's IK -> FK with new offsets).

    Every bone keeps its per-frame direction and gets the target length; the root
    trajectory is scaled by the ratio of the (right shin + right foot-height) leg lengths.
    ``target_offsets`` (22, 3) defaults to the clip's own first frame, which is what the
    golden vector's SOURCE.md prescribes; pass a reference skeleton's offsets to unify clips.
    IK followed by FK reduces exactly to "direction times target length", computed directly.
    """
    joints = np.asarray(joints, dtype=np.float64)
    src_len = bone_lengths(joints[0])
    tgt_len = src_len if target_offsets is None else np.linalg.norm(np.asarray(target_offsets, float), axis=-1)
    a, b = LEG_SCALE_JOINTS
    scale = (tgt_len[a] + tgt_len[b]) / (src_len[a] + src_len[b])
    out = np.zeros_like(joints)
    out[:, 0] = joints[:, 0] * scale
    for j in range(1, NUM_JOINTS):  # parents precede children in SMPL-22 order
        p = SMPL22_PARENTS[j]
        out[:, j] = out[:, p] + _normalize(joints[:, j] - joints[:, p]) * tgt_len[j]
    return out


def canonicalize(joints: np.ndarray, target_offsets: np.ndarray | None = None) -> np.ndarray:
    """Uniform skeleton, put on floor, root xz at origin at frame 0, face +Z at frame 0.

    These are the global positions the features describe (and that ``J(features)`` returns,
    frame for frame, minus the last one).
    """
    pos = uniform_skeleton(joints, target_offsets)
    pos[..., 1] -= pos[..., 1].min()
    pos = pos - pos[0, 0] * np.array([1.0, 0.0, 1.0])
    fwd0 = _normalize(_facing_forward(pos[0], reference_quirk=False))
    q0 = quat_between(fwd0, np.array([0.0, 0.0, 1.0]))
    return quat_rotate(np.broadcast_to(q0, pos.shape[:-1] + (4,)), pos)


def foot_contacts(positions: np.ndarray, threshold: float = 0.002) -> np.ndarray:
    """Contact labels ``(T-1, 4)``: squared per-frame displacement below ``threshold`` (m^2).

    Columns: L ankle, L foot, R ankle, R foot. No height test (the reference has none).
    """
    idx = list(FOOT_LEFT) + list(FOOT_RIGHT)
    d2 = ((positions[1:, idx] - positions[:-1, idx]) ** 2).sum(-1)
    return (d2 < threshold).astype(np.float64)


def extract_features(
    joints: np.ndarray,
    target_offsets: np.ndarray | None = None,
    contact_threshold: float = 0.002,
    smooth_sigma: float = 20.0,
) -> np.ndarray:
    """263-dim features ``(T-1, 263)`` from SMPL-22 positions ``(T, 22, 3)`` (20 fps, y up, metres)."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (NUM_JOINTS, 3):
        raise ValueError(f"joints must be (T, {NUM_JOINTS}, 3), got {joints.shape}")
    if joints.shape[0] < 2:
        raise ValueError("need at least 2 frames")
    pos = canonicalize(joints, target_offsets)
    contacts = foot_contacts(pos, contact_threshold)

    quats = naive_ik(pos, smooth_sigma)
    rot6d = quat_to_cont6d_wxyz(quats)
    r_rot = quats[:, 0]
    root_vel = quat_rotate(r_rot[1:], pos[1:, 0] - pos[:-1, 0])
    r_vel = quat_mul(r_rot[1:], quat_conj(r_rot[:-1]))
    yaw_vel = np.arcsin(np.clip(r_vel[:, 2:3], -1.0, 1.0))

    local = pos.copy()
    local[..., 0] -= local[:, :1, 0]
    local[..., 2] -= local[:, :1, 2]
    local = quat_rotate(np.broadcast_to(r_rot[:, None], local.shape[:-1] + (4,)), local)

    vel = quat_rotate(np.broadcast_to(r_rot[:-1, None], pos[1:].shape[:-1] + (4,)), pos[1:] - pos[:-1])
    T1 = len(pos) - 1
    return np.concatenate(
        [
            yaw_vel,
            root_vel[:, [0, 2]],
            local[:-1, 0, 1:2],
            local[:-1, 1:].reshape(T1, -1),
            rot6d[:-1, 1:].reshape(T1, -1),
            vel.reshape(T1, -1),
            contacts,
        ],
        axis=-1,
    )


# ----------------------------------------------------------------------------- J(.) in torch

def _tqrot(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    qv = q[..., 1:]
    uv = torch.cross(qv, v, dim=-1)
    uuv = torch.cross(qv, uv, dim=-1)
    return v + 2.0 * (q[..., :1] * uv + uuv)


def _tqinv(q: torch.Tensor) -> torch.Tensor:
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def recover_root_rot_pos(data: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Root yaw quaternions ``(..., T, 4)`` and root positions ``(..., T, 3)`` from dims 0:4.

    Written without in-place writes so autograd can flow through it (physics losses).
    """
    rot_vel = data[..., 0]
    ang = torch.cumsum(torch.cat([torch.zeros_like(rot_vel[..., :1]), rot_vel[..., :-1]], dim=-1), dim=-1)
    zeros = torch.zeros_like(ang)
    quat = torch.stack([torch.cos(ang), zeros, torch.sin(ang), zeros], dim=-1)
    lin = data[..., :-1, 1:3]
    step = torch.stack([lin[..., 0], torch.zeros_like(lin[..., 0]), lin[..., 1]], dim=-1)
    step = torch.cat([torch.zeros_like(step[..., :1, :]), step], dim=-2)
    world = torch.cumsum(_tqrot(_tqinv(quat), step), dim=-2)
    r_pos = torch.stack([world[..., 0], data[..., 3], world[..., 2]], dim=-1)
    return quat, r_pos


def recover_from_ric(data: torch.Tensor, joints_num: int = NUM_JOINTS) -> torch.Tensor:
    """``J(.)``: features ``(..., T, >=67)`` -> joint positions ``(..., T, 22, 3)``.

    Uses only dims 0:67 (root channels + ric), is batched over any leading dims and
    differentiable.
    """
    quat, r_pos = recover_root_rot_pos(data)
    ric = data[..., 4:4 + (joints_num - 1) * 3]
    ric = ric.reshape(ric.shape[:-1] + (joints_num - 1, 3))
    q = _tqinv(quat)[..., None, :].expand(ric.shape[:-1] + (4,))
    rel = _tqrot(q, ric)
    offset = torch.stack([r_pos[..., 0], torch.zeros_like(r_pos[..., 0]), r_pos[..., 2]], dim=-1)
    rel = rel + offset[..., None, :]
    return torch.cat([r_pos[..., None, :], rel], dim=-2)



def joints_from_features(features: np.ndarray) -> np.ndarray:
    """``J(.)`` for NumPy callers (evaluation, renders): raw features ``(..., T, 263)`` -> joints
    ``(..., T, 22, 3)`` in float64, through the one torch implementation above."""
    return recover_from_ric(torch.as_tensor(np.asarray(features, dtype=np.float64))).numpy()

# ----------------------------------------------------------------------------- normalisation

@dataclass
class FeatureStats:
    """Per-dimension mean/std of the features over a training split (for normalisation)."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def compute(cls, features: Sequence[np.ndarray], block_average: bool = True, eps: float = 1e-6) -> "FeatureStats":
        """Statistics over all frames of all clips.

        With ``block_average`` (the HumanML3D convention) each block's std is replaced by the
        block's mean std, so a block is scaled as one unit and its internal geometry (relative
        joint positions, rotation matrix columns) is not distorted by normalisation.
        """
        if not features:
            raise ValueError("no feature arrays given")
        allf = np.concatenate([np.asarray(f, dtype=np.float64).reshape(-1, FEATURE_DIM) for f in features], axis=0)
        mean = allf.mean(axis=0)
        std = allf.std(axis=0)
        if block_average:
            for sl in BLOCKS.values():
                std[sl] = std[sl].mean()
        return cls(mean=mean, std=np.maximum(std, eps))

    def normalize(self, x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        if isinstance(x, torch.Tensor):
            return (x - torch.as_tensor(self.mean, dtype=x.dtype, device=x.device)) / torch.as_tensor(
                self.std, dtype=x.dtype, device=x.device)
        return (x - self.mean) / self.std

    def denormalize(self, x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        if isinstance(x, torch.Tensor):
            return x * torch.as_tensor(self.std, dtype=x.dtype, device=x.device) + torch.as_tensor(
                self.mean, dtype=x.dtype, device=x.device)
        return x * self.std + self.mean

    def save(self, path: str | Path) -> None:
        np.savez(path, mean=self.mean, std=self.std)

    @classmethod
    def load(cls, path: str | Path) -> "FeatureStats":
        with np.load(path) as z:
            mean, std = z["mean"], z["std"]
        if mean.shape != (FEATURE_DIM,) or std.shape != (FEATURE_DIM,):
            raise ValueError(f"{path}: stats must be ({FEATURE_DIM},), got {mean.shape} and {std.shape}")
        return cls(mean=mean, std=std)
