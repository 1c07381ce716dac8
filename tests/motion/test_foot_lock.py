"""Foot locking (human_motion.foot_lock): a sliding stance foot is pinned, the legs keep their bone lengths, the
rest of the body is untouched, and the feature-space version describes exactly the locked joints."""
from __future__ import annotations

import numpy as np
import pytest

from human_motion import features as F
from human_motion import metrics as M
from human_motion.foot_lock import LEGS, FootLockConfig, foot_lock, lock_features, stance_phases


def _real_walk(shared_data) -> np.ndarray:
    from training.generator import common as C

    index = C.load_index(str(shared_data), 0, None)
    clip = next(c for c in index.clips("test") if c.dataset == "dataset-2" and c.content == "walk"
                and index.data(c).features.shape[0] >= 100)
    return index.data(clip).features[:120].astype(np.float64)


def _slide(joints: np.ndarray, amplitude: float = 0.03) -> np.ndarray:
    """A real clip with its shins and feet swaying forward and back (a generated motion's skate): the hips,
    spine and arms as they were."""
    j = joints.copy()
    t = np.arange(len(j))
    off = amplitude * np.sin(2 * np.pi * t / 12.0)
    for _, knee, ankle, toe in LEGS:
        for i, w in ((knee, 0.5), (ankle, 1.0), (toe, 1.0)):
            j[:, i, 0] += w * off
    return j


def _fsf(j: np.ndarray) -> float:
    from training.generator.scores import floor_aligned

    return M.foot_sliding_factor(floor_aligned(j), 20.0, "y").fsf


def test_a_sliding_stance_foot_is_pinned_and_the_rest_is_untouched(shared_data) -> None:
    real = F.joints_from_features(_real_walk(shared_data))
    skate = _slide(real)
    assert _fsf(skate) > 1.5 * _fsf(real)  # the sway is a skate the metric sees
    locked = foot_lock(skate)
    assert _fsf(locked) < 0.5 * _fsf(real), (_fsf(locked), _fsf(real), _fsf(skate))
    legs = {i for leg in LEGS for i in leg[1:]}
    others = [i for i in range(22) if i not in legs]
    assert np.array_equal(locked[:, others], skate[:, others])  # root, hips, spine, arms as generated
    for hip, knee, ankle, toe in LEGS:
        for a, b in ((hip, knee), (knee, ankle), (ankle, toe)):
            before = np.linalg.norm(skate[:, b] - skate[:, a], axis=-1)
            after = np.linalg.norm(locked[:, b] - locked[:, a], axis=-1)
            assert np.abs(after - before).max() < 1e-6, (a, b)


def test_feet_in_the_air_are_left_alone() -> None:
    j = np.zeros((40, 22, 3))
    j[:, :, 1] = np.linspace(0.0, 1.6, 22)[None]  # a standing stick figure...
    j[:, :, 0] = 0.05 * np.arange(40)[:, None]    # ...gliding at 1 m/s: no foot is slow, none is locked
    assert stance_phases(j[:, LEGS[0][3]], 0.0, FootLockConfig()) == []
    assert np.array_equal(foot_lock(j), j)
    with pytest.raises(ValueError, match="22, 3"):
        foot_lock(np.zeros((10, 21, 3)))


def test_locked_features_describe_the_locked_joints(shared_data) -> None:
    feats = F.extract_features(_slide(F.joints_from_features(_real_walk(shared_data))))
    out, joints = lock_features(feats)
    assert np.abs(F.joints_from_features(out) - joints).max() < 1e-9
    assert np.abs(joints - foot_lock(F.joints_from_features(feats))).max() < 1e-6
    legs = sorted({i for leg in LEGS for i in leg[1:]})
    changed = set()
    for i in legs:
        changed |= set(range(4 + 3 * (i - 1), 4 + 3 * i)) | set(range(193 + 3 * i, 193 + 3 * (i + 1)))
    keep = [c for c in range(263) if c not in changed]
    assert np.array_equal(out[:, keep], feats[:, keep])  # root, rotations, contacts, other joints as given
    # the locked legs' velocity channels are the locked positions' frame steps, turned into the root frame
    # (a yaw: the length is kept)
    for i in legs:
        step = np.linalg.norm(joints[1:, i] - joints[:-1, i], axis=-1)
        vel = np.linalg.norm(out[:-1, 193 + 3 * i:193 + 3 * (i + 1)], axis=-1)
        assert np.abs(vel - step).max() < 1e-9, i
