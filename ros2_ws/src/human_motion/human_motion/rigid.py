"""A rigid skeleton: every bone of a generated motion held at one length, the pose kept as close as it allows.

The motion VAE decodes 22 joint positions per frame with nothing that holds a bone's length: a generated motion's
bones stretch and shrink by millimetres from frame to frame (every real clip's are constant; the data sets' rig:
``skeleton.DATA_RIG_BONE_LENGTHS``). ``rigid_features`` takes each bone to a constant length -- the motion's own
median (``"own"``, what the node serves) or the rig's -- by sharing each bone's length error between its two ends
over the whole tree (``project_lengths``), then one exact pass from the pelvis (``rigid_joints``: each joint at its
parent plus the bone's direction times its length; the pelvis, the features' root channel, stays), and writes the
result back into the 263-dim features (the joints' local positions and velocities, as the foot lock does:
``write_joints``), so the served features and joints agree and the judges see the change and nothing else.
"""
from __future__ import annotations

import numpy as np

from .skeleton import DATA_RIG_BONE_LENGTHS, NUM_JOINTS, SMPL22_PARENTS


def rigid_joints(joints: np.ndarray, lengths: np.ndarray = DATA_RIG_BONE_LENGTHS) -> np.ndarray:
    """``(T, 22, 3)`` -> the same pose with bone ``j`` exactly ``lengths[j]`` long (pelvis unchanged)."""
    j = np.asarray(joints, dtype=np.float64)
    out = j.copy()
    for k in range(1, NUM_JOINTS):  # parents precede children in SMPL-22 order
        p = SMPL22_PARENTS[k]
        d = j[:, k] - j[:, p]
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        out[:, k] = out[:, p] + np.where(n > 1e-9, d / np.maximum(n, 1e-9), 0.0) * lengths[k]
    return out


_CHILD = np.arange(1, NUM_JOINTS)
_PARENT = np.asarray(SMPL22_PARENTS[1:])
# incidence of the 21 bones on the 22 joints: +1 at a bone's parent, -1 at its child; and each joint's bone count
_INCIDENCE = np.zeros((NUM_JOINTS, NUM_JOINTS - 1))
_INCIDENCE[_PARENT, np.arange(NUM_JOINTS - 1)] += 1.0
_INCIDENCE[_CHILD, np.arange(NUM_JOINTS - 1)] -= 1.0
_DEGREE = np.abs(_INCIDENCE).sum(1)


def project_lengths(joints: np.ndarray, lengths: np.ndarray, iterations: int = 6, exact: bool = True) -> np.ndarray:
    """The constant-length pose nearest the given one: each bone's length error shared between its two ends, all
    bones at once (a Jacobi sweep: each joint moves by the mean of its bones' corrections), ``iterations`` sweeps,
    then (``exact``) ``rigid_joints`` for the exact lengths. The greedy ``rigid_joints`` alone puts every length error on the
    child, so errors pile up towards the hands and feet; shared, the extremities stay near where they were decoded."""
    x = np.asarray(joints, dtype=np.float64).copy()
    target = np.asarray(lengths, dtype=np.float64)[_CHILD]
    for _ in range(int(iterations)):
        d = x[:, _CHILD] - x[:, _PARENT]                                   # (T, 21, 3)
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        corr = 0.5 * (n - target[:, None]) * d / np.maximum(n, 1e-9)       # moves the child towards the parent
        x += np.matmul(_INCIDENCE, corr) / _DEGREE[:, None]
    return rigid_joints(x, lengths) if exact else x


def write_joints(features: np.ndarray, joints: np.ndarray, which: list[int], old: np.ndarray | None = None) -> np.ndarray:
    """Raw features ``(T, 263)`` with joints ``which`` (non-root SMPL-22 indices) moved to ``joints`` ``(T, 22, 3)``:
    their local positions (ric) and local velocities written in the features' own root frame, every other channel
    as it was, so ``joints_from_features`` of the result returns ``joints`` at those indices (``old``: the features'
    own joints, when the caller has them)."""
    import torch

    from .features import _tqrot, joints_from_features, recover_root_rot_pos

    f = np.asarray(features, dtype=np.float64)
    old = joints_from_features(f) if old is None else old
    quat, _ = recover_root_rot_pos(torch.as_tensor(f))
    q = quat.numpy()
    world = joints[:, which] - np.stack([old[:, 0, 0], np.zeros(len(f)), old[:, 0, 2]], -1)[:, None]
    qb = torch.as_tensor(np.broadcast_to(q[:, None], world.shape[:-1] + (4,)).copy())
    local = _tqrot(qb, torch.as_tensor(world)).numpy()
    step = joints[1:, which] - joints[:-1, which]
    vel = _tqrot(qb[:-1], torch.as_tensor(step)).numpy()
    out = f.copy()
    for k, i in enumerate(which):
        out[:, 4 + 3 * (i - 1):4 + 3 * i] = local[:, k]
        out[:-1, 193 + 3 * i:193 + 3 * (i + 1)] = vel[:, k]
    return out


def rigid_features(features: np.ndarray, lengths: str = "own", method: str = "project") -> tuple[np.ndarray, np.ndarray]:
    """Raw 263-dim features -> (features, joints) with constant bone lengths (see the module docstring): the data's
    rig (``lengths="rig"``) or the motion's own median length of each bone (``"own"``: only the frame-to-frame
    variation goes)."""
    from .features import joints_from_features
    from .skeleton import bone_lengths

    f = np.asarray(features, dtype=np.float64)
    j = joints_from_features(f)
    if lengths == "rig":
        target = DATA_RIG_BONE_LENGTHS
    elif lengths == "own":
        target = np.median(bone_lengths(j), axis=0)
    else:
        raise ValueError(f"lengths {lengths!r}: 'rig' or 'own'")
    if method == "project":
        r = project_lengths(j, target, exact=False)
        r[:, 0] = j[:, 0]  # (the pelvis is the features' root channel: kept)
        r = rigid_joints(r, target)
    elif method == "chain":
        r = rigid_joints(j, target)
    else:
        raise ValueError(f"method {method!r}: 'project' or 'chain'")
    out = write_joints(f, r, list(range(1, NUM_JOINTS)), old=j)
    return out.astype(np.asarray(features).dtype), joints_from_features(out)
