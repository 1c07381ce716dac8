"""Robot-oriented motion metrics from the paper: FSF (eq. 9-10), A_pos (eq. 11), J_pos (eq. 13),
plus the common foot-skating ratio.

All functions take numpy arrays with time on axis 0, an explicit ``fps`` and, where geometry
matters, an explicit ``up_axis`` so the same code scores generator output (y up, 20 fps) and
robot references (REP-103, z up, 30 fps) without silent frame assumptions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .skeleton import FEET

_AXES = {"x": 0, "y": 1, "z": 2}


def _split_axes(up_axis: str) -> tuple[int, list[int]]:
    if up_axis not in _AXES:
        raise ValueError(f"up_axis must be one of x, y, z; got {up_axis!r}")
    up = _AXES[up_axis]
    return up, [a for a in range(3) if a != up]


def _feet(positions: np.ndarray, foot_indices: Sequence[int] | None) -> np.ndarray:
    """(T, J, 3) joints -> (T, F, 3) feet; (T, F, 3) is passed through when indices are None."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[-1] != 3:
        raise ValueError(f"positions must be (T, J, 3), got {p.shape}")
    return p if foot_indices is None else p[:, list(foot_indices)]


def contact_frames(
    feet: np.ndarray, up_axis: str = "y", height: float = 0.05, displacement: float = 0.02
) -> np.ndarray:
    """Paper contact rule, ``(T, F)`` bool: height < ``height`` and |p(t) - p(t-1)| < ``displacement``.

    The displacement is the full 3-D inter-frame displacement, as written in the paper. Frame 0
    has no previous frame, so it is never a contact frame (the paper defines none for it).
    """
    up, _ = _split_axes(up_axis)
    d = np.linalg.norm(feet[1:] - feet[:-1], axis=-1)
    c = np.zeros(feet.shape[:2], dtype=bool)
    c[1:] = (feet[1:, :, up] < height) & (d < displacement)
    return c


@dataclass(frozen=True)
class FSFResult:
    """FSF and its parts: per-foot mean sliding S_f / N_f (m per frame pair) and pair counts."""

    fsf: float
    per_foot: tuple[float, ...]
    pairs: tuple[int, ...]
    fps: float

    @property
    def fsf_speed(self) -> float:
        """FSF times fps (m/s): comparable between clips at different frame rates."""
        return self.fsf * self.fps


def foot_sliding_factor(
    positions: np.ndarray,
    fps: float,
    up_axis: str = "y",
    foot_indices: Sequence[int] | None = FEET,
    height: float = 0.05,
    displacement: float = 0.02,
) -> FSFResult:
    """FSF (paper eq. 9-10): mean over feet of horizontal stance drift per contact pair.

    For each foot, sum the horizontal displacement over pairs (t-1, t) that are both contact
    frames and divide by the number of such pairs; FSF is the mean of the two feet. A foot
    with no contact pair contributes 0 (it cannot slide while in stance); ``pairs`` exposes
    the counts so callers can tell that case apart. The thresholds are per frame, as in the
    paper, so FSF depends on ``fps``: evaluate at the reference rate (30 Hz for the robot).
    """
    if fps <= 0:
        raise ValueError("fps must be positive")
    feet = _feet(positions, foot_indices)
    _, horiz = _split_axes(up_axis)
    c = contact_frames(feet, up_axis, height, displacement)
    both = c[1:] & c[:-1]  # pair (t-1, t) for t = 1..T-1
    dh = np.linalg.norm(feet[1:, :, horiz] - feet[:-1, :, horiz], axis=-1)
    n = both.sum(axis=0)
    s = (dh * both).sum(axis=0)
    per_foot = np.where(n > 0, s / np.maximum(n, 1), 0.0)
    return FSFResult(
        fsf=float(per_foot.mean()), per_foot=tuple(float(v) for v in per_foot),
        pairs=tuple(int(v) for v in n), fps=float(fps),
    )


def fsf(positions: np.ndarray, fps: float, up_axis: str = "y", foot_indices: Sequence[int] | None = FEET) -> float:
    """Scalar FSF (see :func:`foot_sliding_factor`)."""
    return foot_sliding_factor(positions, fps, up_axis, foot_indices).fsf


def _finite_difference_norm(q: np.ndarray, order: int, fps: float, si_units: bool) -> float:
    q = np.asarray(q, dtype=np.float64)
    T = q.shape[0]
    if T <= order:
        raise ValueError(f"need more than {order} frames, got {T}")
    if fps <= 0:
        raise ValueError("fps must be positive")
    d = np.diff(q, n=order, axis=0)  # d[k] = Delta^order q at frame k + order
    per_frame = np.abs(d.reshape(T - order, -1)).sum(axis=1)  # L1 norm over all coordinates
    val = float(per_frame.mean())  # 1/(T - order) * sum
    return val * fps ** order if si_units else val


def a_pos(q: np.ndarray, fps: float, si_units: bool = False) -> float:
    """A_pos (paper eq. 11): mean over t=3..T of the L1 norm of q(t) - 2q(t-1) + q(t-2).

    ``q`` is ``(T, ...)`` (joint positions ``(T, J, 3)`` or robot joint angles ``(T, n)``); the
    L1 norm runs over every coordinate of a frame. The paper's value is in units per frame^2;
    ``si_units`` multiplies by fps^2 (units/s^2) for comparisons across frame rates.
    """
    return _finite_difference_norm(q, 2, fps, si_units)


def j_pos(q: np.ndarray, fps: float, si_units: bool = False) -> float:
    """J_pos (paper eq. 13): mean over t=4..T of the L1 norm of the third difference of q."""
    return _finite_difference_norm(q, 3, fps, si_units)


def foot_skating_ratio(
    positions: np.ndarray,
    fps: float,
    up_axis: str = "y",
    foot_indices: Sequence[int] | None = FEET,
    height: float = 0.05,
    speed: float = 0.5,
    avg_window: int = 1,
) -> float:
    """Share of frame pairs in which some foot is below ``height`` in both frames yet moves
    horizontally faster than ``speed`` (m/s). Complements FSF, which ignores fast slides
    (they fail its displacement test).

    With the toe joints, clean mocap walking already scores about 0.2 (toes move fast while
    still below 5 cm at toe-off and landing), so compare it between methods, not to 0.
    ``avg_window`` > 1 averages the speed over a centred window of that many pairs (some
    published variants use 5), which discounts single-frame jitter spikes.
    """
    if fps <= 0:
        raise ValueError("fps must be positive")
    feet = _feet(positions, foot_indices)
    up, horiz = _split_axes(up_axis)
    if feet.shape[0] < 2:
        raise ValueError("need at least 2 frames")
    low = (feet[1:, :, up] < height) & (feet[:-1, :, up] < height)
    v = np.linalg.norm(feet[1:, :, horiz] - feet[:-1, :, horiz], axis=-1) * fps
    if avg_window > 1:
        k = np.ones(avg_window) / avg_window
        pad = np.pad(v, ((avg_window // 2, (avg_window - 1) // 2), (0, 0)), mode="edge")
        v = np.stack([np.convolve(pad[:, f], k, mode="valid") for f in range(v.shape[1])], axis=1)
    skating = (low & (v > speed)).any(axis=1)
    return float(skating.mean())
