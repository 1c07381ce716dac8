"""The rigid skeleton: exact bone lengths, the pose kept, features that decode to the served joints, and a real clip
(already rigid) left where it is."""
from __future__ import annotations

import numpy as np
import pytest

from human_motion.features import joints_from_features
from human_motion.rigid import project_lengths, rigid_features, rigid_joints
from human_motion.skeleton import DATA_RIG_BONE_LENGTHS, bone_lengths


@pytest.fixture(scope="module")
def real_clip_features(shared_data) -> np.ndarray:
    """A held-out dataset-2 walk's 263-dim features (first 4 s)."""
    from training.generator import common as C

    index = C.load_index(str(shared_data), 0, None)
    clip = next(c for c in index.clips("test") if c.dataset == "dataset-2" and c.content == "walk")
    return index.data(clip.key).features[:80]


def _stretched(joints: np.ndarray, seed: int = 0) -> np.ndarray:
    """A real pose with every joint jittered by ~5 mm (bones that stretch and shrink as the decoder's do)."""
    rng = np.random.default_rng(seed)
    out = joints + rng.normal(0.0, 0.005, joints.shape)
    out[:, 0] = joints[:, 0]
    return out


def test_lengths_are_exact_and_the_pose_is_kept(real_clip_features):
    f = real_clip_features
    j = joints_from_features(f)
    noisy = _stretched(j)
    assert bone_lengths(noisy)[:, 1:].std(0).mean() > 2e-3
    for r in (rigid_joints(noisy, DATA_RIG_BONE_LENGTHS), project_lengths(noisy, DATA_RIG_BONE_LENGTHS)):
        assert np.abs(bone_lengths(r)[:, 1:] - DATA_RIG_BONE_LENGTHS[1:]).max() < 1e-9
    # sharing each length error between both ends keeps the hands and feet nearer their decoded place than
    # putting it on the child does
    shared = np.linalg.norm(project_lengths(noisy, DATA_RIG_BONE_LENGTHS) - noisy, axis=-1)[:, [10, 11, 20, 21]].mean()
    chain = np.linalg.norm(rigid_joints(noisy, DATA_RIG_BONE_LENGTHS) - noisy, axis=-1)[:, [10, 11, 20, 21]].mean()
    assert shared < chain, (shared, chain)


def test_features_decode_to_the_rigid_joints_and_a_real_clip_stays(real_clip_features):
    f = real_clip_features.astype(np.float64)
    out, joints = rigid_features(f, "own")
    assert np.abs(joints_from_features(out) - joints).max() < 1e-6
    assert bone_lengths(joints)[:, 1:].std(0).max() < 1e-6
    assert np.linalg.norm(joints - joints_from_features(f), axis=-1).max() < 1e-3  # real bones are rigid already
    assert np.array_equal(out[:, 67:193], f[:, 67:193])  # rotations untouched
