"""Foot locking: pin each stance foot where it landed, bending the leg by two-bone IK.

Why: a generated motion slides its stance feet (FSF ~2.6x real clips, issue 14) although its poses and
trajectory are good; a robot cannot skate, so the retargeter and the tracker would have to absorb the slide.
The classic animation fix keeps the root and the upper body as generated and moves only the legs: during
each stance phase the toe keeps one horizontal position (the mean of the phase), the ankle follows by
the same offset and the knee is re-solved in the leg's own bend plane with the bone lengths kept. The
offset fades in and out over a few frames at each phase's ends so the swing is not jerked.

Stance is detected on the joints themselves (no model output needed, so real clips, BVH exemplars and
every generator variant get the same rule): toe within ``height`` of the clip's floor and its horizontal
speed below ``speed``. Works on SMPL-22 positions ``(T, 22, 3)``, y up, metres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .skeleton import JOINT_INDEX

#: (hip, knee, ankle, toe) per side, SMPL-22 indices.
LEGS: tuple[tuple[int, int, int, int], ...] = tuple(
    tuple(JOINT_INDEX[f"{side}_{j}"] for j in ("hip", "knee", "ankle", "foot")) for side in ("left", "right"))


@dataclass(frozen=True)
class FootLockConfig:
    """Thresholds of the stance rule and the fade. Defaults: 20 fps generator output."""

    fps: float = 20.0
    height: float = 0.05      # m above the clip's lowest toe height
    speed: float = 0.5        # m/s horizontal toe speed; the paper's FSF counts < 0.02 m/frame (0.4 m/s at 20 fps)
    min_frames: int = 3       # shorter stance phases are left as they are
    fade: int = 8             # frames over which the offset fades in / out outside a phase


def stance_phases(toe: np.ndarray, floor: float, cfg: FootLockConfig) -> list[tuple[int, int]]:
    """[start, end) frame ranges where the toe ``(T, 3)`` is low and slow."""
    v = np.zeros(len(toe))
    v[1:] = np.linalg.norm(np.diff(toe[:, [0, 2]], axis=0), axis=-1) * cfg.fps
    v[0] = v[1] if len(toe) > 1 else 0.0
    c = (toe[:, 1] - floor < cfg.height) & (v < cfg.speed)
    phases, t = [], 0
    while t < len(c):
        if c[t]:
            s = t
            while t < len(c) and c[t]:
                t += 1
            if t - s >= cfg.min_frames:
                phases.append((s, t))
        else:
            t += 1
    return phases


def _offsets(toe: np.ndarray, phases: list[tuple[int, int]], fade: int) -> np.ndarray:
    """Horizontal offset (T, 3) that holds the toe at each phase's mean position, faded outside phases."""
    T = len(toe)
    off = np.zeros((T, 3))
    weight = np.zeros(T)
    for s, e in phases:
        target = toe[s:e, [0, 2]].mean(axis=0)
        d = np.zeros((T, 3))
        d[s:e, [0, 2]] = target - toe[s:e, [0, 2]]
        w = np.zeros(T)
        w[s:e] = 1.0
        for k in range(1, fade + 1):  # hold the phase's end offsets, fading to 0 over ``fade`` frames
            a = 1.0 - k / (fade + 1)
            if s - k >= 0:
                d[s - k, [0, 2]] = d[s, [0, 2]]
                w[s - k] = max(w[s - k], a)
            if e - 1 + k < T:
                d[e - 1 + k, [0, 2]] = d[e - 1, [0, 2]]
                w[e - 1 + k] = max(w[e - 1 + k], a)
        # where two phases' fades meet, the nearer (heavier) one wins
        take = w > weight
        off[take] = d[take] * w[take, None]
        weight = np.maximum(weight, w)
    return off


def _two_bone(hip: np.ndarray, knee: np.ndarray, ankle_target: np.ndarray, l1: np.ndarray, l2: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """Knee and reachable ankle for a target ankle, bend plane from the original knee (per frame)."""
    v = ankle_target - hip
    d = np.linalg.norm(v, axis=-1, keepdims=True)
    u = v / np.maximum(d, 1e-9)
    lo, hi = np.abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6
    dc = np.clip(d, lo, hi)
    ankle = hip + u * dc
    a = (l1 ** 2 - l2 ** 2 + dc ** 2) / (2 * dc)
    h = np.sqrt(np.maximum(l1 ** 2 - a ** 2, 0.0))
    p = knee - hip
    n = p - (p * u).sum(-1, keepdims=True) * u
    nn = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(nn > 1e-9, n / np.maximum(nn, 1e-9), 0.0)
    return hip + u * a + n * h, ankle


def foot_lock(joints: np.ndarray, cfg: FootLockConfig = FootLockConfig()) -> np.ndarray:
    """Joints ``(T, 22, 3)`` with each stance foot held in place; root, spine and arms untouched."""
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 3 or j.shape[1:] != (22, 3):
        raise ValueError(f"joints must be (T, 22, 3), got {j.shape}")
    out = j.copy()
    floor = j[:, [LEGS[0][3], LEGS[1][3]], 1].min()
    for hip, knee, ankle, toe in LEGS:
        phases = stance_phases(j[:, toe], floor, cfg)
        if not phases:
            continue
        off = _offsets(j[:, toe], phases, cfg.fade)
        l1 = np.linalg.norm(j[:, knee] - j[:, hip], axis=-1, keepdims=True)
        l2 = np.linalg.norm(j[:, ankle] - j[:, knee], axis=-1, keepdims=True)
        new_knee, new_ankle = _two_bone(j[:, hip], j[:, knee], j[:, ankle] + off, l1, l2)
        out[:, knee] = new_knee
        out[:, toe] = j[:, toe] + (new_ankle - j[:, ankle])  # the foot moves rigidly with its ankle
        out[:, ankle] = new_ankle
    return out


def lock_features(features: np.ndarray, cfg: FootLockConfig = FootLockConfig(),
                  joints: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Raw 263-dim features ``(T, 263)`` -> (features, joints) with the stance feet locked.

    Only the leg joints' local positions (ric) and local velocities change, written in the features' own root
    frame, so ``J(features)`` is exactly the locked joints and every other channel (root, rotations, contacts,
    the other joints) stays as generated: the judge sees the lock's effect and nothing else. (Re-extracting
    features from the locked joints would also re-canonicalise the skeleton, which changes the judge's view of
    a generated motion by itself; the evaluation report measures that separately.)
    """
    from .features import joints_from_features
    from .rigid import write_joints

    f = np.asarray(features, dtype=np.float64)
    own = joints_from_features(f) if joints is None else np.asarray(joints, dtype=np.float64)  # (the caller's decode)
    locked = foot_lock(own, cfg)
    out = write_joints(f, locked, sorted({i for leg in LEGS for i in leg[1:]}), old=own)
    return out.astype(np.asarray(features).dtype), joints_from_features(out)
