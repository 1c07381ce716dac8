"""The human side of retargeting: input checks, floor and resampling, the paper's contact rule, BVH input."""

from __future__ import annotations

import math

import numpy as np

from human_motion import bvh as _bvh
from human_motion import metrics as _metrics
from human_motion.skeleton import JOINT_INDEX as H, NUM_JOINTS as H_JOINTS, bone_lengths

from .filtering import clean_mask, savgol
from .config import REFERENCE_FPS, RetargetConfig, RetargetError


# --------------------------------------------------------------------------------------------------- input
def check_human_joints(joints: np.ndarray, fps: float, cfg: RetargetConfig = RetargetConfig()) -> np.ndarray:
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 3 or j.shape[1:] != (H_JOINTS, 3):
        raise RetargetError(f"expected SMPL-22 joint positions of shape (T, {H_JOINTS}, 3), got {j.shape}")
    if not (math.isfinite(fps) and fps > 0):
        raise RetargetError(f"fps must be positive and finite, got {fps}")
    if not np.isfinite(j).all():
        t = int(np.argwhere(~np.isfinite(j))[0, 0])
        raise RetargetError(f"joint positions contain NaN or infinite values (first at frame {t})")
    duration = (j.shape[0] - 1) / fps
    n_out = int(math.floor(duration * cfg.fps + 1e-9)) + 1
    if j.shape[0] < 2 or n_out < cfg.min_frames:
        raise RetargetError(f"too few frames: {j.shape[0]} at {fps:g} fps gives {n_out} frames at {cfg.fps:g} Hz, "
                            f"need at least {cfg.min_frames}")
    legs = np.median(bone_lengths(j)[:, [H["left_knee"], H["left_ankle"]]].sum(-1))
    height = np.median(j[:, H["head"], 2] - j[:, [H["left_foot"], H["right_foot"]], 2].min(-1))
    if not (0.3 < legs < 1.6) or not (0.5 < height < 2.6):
        raise RetargetError(f"implausible human proportions (leg {legs:.3f} m, head height {height:.3f} m): positions must "
                            "be metres in REP-103 (z up) on the SMPL-22 skeleton")
    return j


def human_contacts(joints: np.ndarray, cfg: RetargetConfig = RetargetConfig()) -> np.ndarray:
    """(T, 2) stance masks [left, right] at the reference rate: the paper's contact rule (metrics.contact_frames)
    on the toe joints, or on the heel (ankle joint measured from its flat-foot height), then cleaned."""
    toes = joints[:, [H["left_foot"], H["right_foot"]]]
    ankles = joints[:, [H["left_ankle"], H["right_ankle"]]].copy()
    ankles[..., 2] -= np.percentile(ankles[..., 2], 5, axis=0)
    c = (_metrics.contact_frames(toes, "z", cfg.contact_height, cfg.contact_displacement)
         | _metrics.contact_frames(ankles, "z", cfg.contact_height, cfg.contact_displacement))
    if c.shape[0] > 1:
        c[0] = c[1]  # the rule defines no contact for frame 0
    return np.stack([clean_mask(c[:, k]) for k in range(2)], axis=1)



def prepare_human(joints: np.ndarray, fps: float, cfg: RetargetConfig = RetargetConfig()) -> tuple[np.ndarray, np.ndarray, dict]:
    """Checked, floored, 30 Hz (raw) and smoothed copies of the human joints, plus notes."""
    j = check_human_joints(joints, fps, cfg).copy()
    floor = float(j[:, [H["left_foot"], H["right_foot"]], 2].min())
    j[..., 2] -= floor
    j30 = _bvh.resample(j, fps, cfg.fps) if abs(fps - cfg.fps) > 1e-6 else j
    smooth = savgol(j30, cfg.smooth_window, cfg.smooth_order)
    return j30, smooth, {"floor_shift_m": -floor, "source_fps": float(fps)}



def load_bvh_rep103(path, mapping: str = "bandai_namco") -> tuple[np.ndarray, float]:
    """A BVH clip as SMPL-22 REP-103 joints at the reference rate."""
    j = _bvh.load_bvh_smpl22(path, mapping=mapping, target_fps=REFERENCE_FPS)
    return _bvh.generator_to_rep103(j), REFERENCE_FPS
