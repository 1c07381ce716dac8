"""Figures of one retargeted reference against its human source (FSF, penetration, smoothness, IK residuals)."""

from __future__ import annotations


import numpy as np

from g1_robot.reference import G1Reference
from human_motion import metrics as _metrics



def human_metrics(ref: G1Reference) -> dict:
    """Figures of SPEC/issue 5 for one reference: foot FSF (G1 vs human), penetration, smoothness, residuals."""
    fps = ref.fps
    human = ref.extras["human_joints_raw"].astype(np.float64)
    sites = ref.extras["foot_sites"]
    res = ref.extras["ik_residual"]
    return {
        "frames": ref.num_frames,
        "joint_limit_violations": int(ref.info["joint_limit_violations"]),
        "fsf_g1": _metrics.fsf(sites, fps, "z", foot_indices=None),
        "fsf_human": _metrics.fsf(human, fps, "z"),
        "max_foot_penetration_m": float(max(0.0, -ref.extras["sole_min_z"].min())),
        "a_pos": _metrics.a_pos(ref.joint_positions, fps),
        "j_pos": _metrics.j_pos(ref.joint_positions, fps),
        "mean_keypoint_error_m": float(res.mean()),
        "mean_foot_error_m": float(res[:, 1:3].mean()),
        "max_ik_residual_m": float(res.max()),
    }
