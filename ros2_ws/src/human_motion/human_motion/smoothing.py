"""Temporal smoothing of a generated motion's features: a Gaussian low-pass over frames.

A decoded motion carries frame-to-frame noise that real clips do not: its jerk (J_pos, ``metrics``) is 1.15x a real
clip's after the VAE alone and ~1.5x after the denoiser at lambda = 1, most of it at the highest frequencies a 20 fps
motion holds. ``smooth_features`` low-passes the pose channels of the 263-dim features (the joints' local positions,
rotations and velocities) with a Gaussian of ``sigma`` frames, edges held at their end values; the root channels
(yaw rate, planar velocity, height: the path, which the generator takes from the content's trajectory, and whose
smoothing turns the whole motion by the yaw it shifts at the edges) and the foot-contact labels stay as decoded. The served sampler runs it
before the rigid skeleton and the foot lock, which then restore exact bone lengths and pinned stance feet, so the
served features and joints still agree.
"""
from __future__ import annotations

import numpy as np

POSE = slice(4, 259)  # local joint positions, rotations and velocities: not the root (0:4) nor the contacts (259:)


def gaussian_kernel(sigma: float) -> np.ndarray:
    """Normalised Gaussian taps over +-3 sigma frames (a single 1 for sigma <= 0)."""
    if sigma <= 0:
        return np.ones(1)
    r = max(1, int(np.ceil(3.0 * sigma)))
    x = np.arange(-r, r + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def smooth_series(x: np.ndarray, sigma: float) -> np.ndarray:
    """``(T, ...)`` -> the same, each series convolved over time with ``gaussian_kernel(sigma)``, edges held."""
    a = np.asarray(x, dtype=np.float64)
    k = gaussian_kernel(sigma)
    if len(k) == 1 or a.shape[0] < 2:
        return a.copy()
    r = len(k) // 2
    pad = np.concatenate([np.repeat(a[:1], r, 0), a, np.repeat(a[-1:], r, 0)], 0)
    out = np.zeros_like(a)
    for i, w in enumerate(k):
        out += w * pad[i:i + a.shape[0]]
    return out


def smooth_features(features: np.ndarray, sigma: float) -> np.ndarray:
    """Raw ``(T, 263)`` features with the pose channels low-passed over ``sigma`` frames (root and contacts kept)."""
    f = np.asarray(features)
    if f.ndim != 2 or f.shape[1] != 263:
        raise ValueError(f"features must be (T, 263), got {f.shape}")
    if sigma < 0:
        raise ValueError(f"sigma must be >= 0 frames, got {sigma}")
    out = f.astype(np.float64).copy()
    out[:, POSE] = smooth_series(out[:, POSE], sigma)
    return out.astype(f.dtype)
