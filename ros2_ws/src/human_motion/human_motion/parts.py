"""Body-part composition of two motions in the 263-dim feature space: the upper body of one, the legs of another.

Part-wise style ("style the upper body only, keep the content's legs") without a part-aware generator: the
features of the HumanML3D layout are per joint and root-relative (ric positions, 6-D rotations and velocities of
each joint), so a motion with the root channels, the leg joints and the foot contacts of the content and every
other joint of the stylized result is a motion whose legs and path ARE the content's, while the trunk, arms and head
carry the style. The spine joints go with the upper body (the trunk's posture carries much of a style).
"""
from __future__ import annotations

import numpy as np

from .features import CONTACT_SLICE, RIC_SLICE, ROT_SLICE, VEL_SLICE
from .skeleton import NUM_JOINTS, SMPL22_JOINT_NAMES

LEG_JOINTS = tuple(i for i, n in enumerate(SMPL22_JOINT_NAMES) if any(k in n for k in ("hip", "knee", "ankle", "foot")))
UPPER_JOINTS = tuple(i for i in range(1, NUM_JOINTS) if i not in LEG_JOINTS)
PARTS = ("upper", "lower")


def _joint_columns(joints) -> np.ndarray:
    """Feature columns of the given joints (>= 1): their ric (3), rotation (6) and velocity (3) channels."""
    cols = []
    for j in joints:
        cols += list(range(RIC_SLICE.start + 3 * (j - 1), RIC_SLICE.start + 3 * j))
        cols += list(range(ROT_SLICE.start + 6 * (j - 1), ROT_SLICE.start + 6 * j))
        cols += list(range(VEL_SLICE.start + 3 * j, VEL_SLICE.start + 3 * j + 3))
    return np.array(cols)


def compose(base: np.ndarray, styled: np.ndarray, part: str) -> np.ndarray:
    """``(T, 263)`` raw features: ``base`` (the content) everywhere except the ``part`` ("upper": spine, neck,
    head and arms; "lower": the legs, the root and the foot contacts) taken from ``styled``."""
    if part not in PARTS:
        raise ValueError(f"body part {part!r}: expected one of {PARTS}")
    if base.shape != styled.shape:
        raise ValueError(f"motions of different shapes {base.shape} / {styled.shape}")
    out = np.array(base, dtype=np.float64, copy=True)
    if part == "upper":
        cols = _joint_columns(UPPER_JOINTS)
    else:
        cols = np.concatenate([np.arange(0, RIC_SLICE.start), _joint_columns(LEG_JOINTS),
                               np.arange(VEL_SLICE.start, VEL_SLICE.start + 3), np.arange(CONTACT_SLICE.start, CONTACT_SLICE.stop)])
    out[:, cols] = styled[:, cols]
    return out
