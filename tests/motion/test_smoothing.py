"""Temporal smoothing of generated features: jitter of the decoder's kind goes, the motion stays, contact labels are
kept, and the served sampler's features and joints still agree."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from human_motion import metrics as M
from human_motion.features import joints_from_features
from human_motion.smoothing import gaussian_kernel, smooth_features, smooth_series


@pytest.fixture(scope="module")
def real_clip_features(shared_data) -> np.ndarray:
    """A held-out dataset-2 walk's 263-dim features (first 5 s)."""
    from training.generator import common as C

    index = C.load_index(str(shared_data), 0, None)
    clip = next(c for c in index.clips("test") if c.dataset == "dataset-2" and c.content == "walk")
    return index.data(clip.key).features[:100]


def test_kernel_and_series():
    k = gaussian_kernel(0.6)
    assert len(k) == 5 and abs(k.sum() - 1) < 1e-12 and k[2] == k.max() and np.allclose(k, k[::-1])
    assert np.array_equal(gaussian_kernel(0), np.ones(1))
    ramp = np.linspace(0, 1, 30)[:, None]
    np.testing.assert_allclose(smooth_series(ramp, 1.0)[3:-3], ramp[3:-3], atol=1e-12)  # a line passes unchanged
    assert smooth_series(ramp, 1.0)[0, 0] >= 0.0  # edges held, not pulled towards zero
    with pytest.raises(ValueError):
        smooth_features(np.zeros((10, 200)), 0.6)
    with pytest.raises(ValueError):
        smooth_features(np.zeros((10, 263)), -1.0)


def test_jitter_goes_and_the_motion_stays(real_clip_features):
    f = real_clip_features.astype(np.float64)
    rng = np.random.default_rng(0)
    noisy = f.copy()
    noisy[:, 4:67] += rng.normal(0.0, 0.004, noisy[:, 4:67].shape)  # ~4 mm of per-frame jitter on the local joints
    j_real, j_noisy = joints_from_features(f), joints_from_features(noisy)
    jerk_real, jerk_noisy = M.j_pos(j_real, 20.0), M.j_pos(j_noisy, 20.0)
    assert jerk_noisy > 1.5 * jerk_real
    s = smooth_features(noisy, 0.6)
    j_s = joints_from_features(s)
    assert M.j_pos(j_s, 20.0) - jerk_real < 0.2 * (jerk_noisy - jerk_real)  # most of the added jerk is gone
    assert np.linalg.norm(j_s - j_real, axis=-1).mean() < 0.01  # within 1 cm of the real joints on average
    np.testing.assert_array_equal(s[:, 259:], noisy[:, 259:])  # the contact labels as they were
    np.testing.assert_array_equal(s[:, :4], noisy[:, :4])  # the root channels (the path) as they were
    np.testing.assert_allclose(j_s[:, 0], j_noisy[:, 0], atol=1e-9)
    # a real clip is changed little: its joints by under 6 mm on average, its jerk kept above half
    r = joints_from_features(smooth_features(f, 0.6))
    assert np.linalg.norm(r - j_real, axis=-1).mean() < 0.006 and M.j_pos(r, 20.0) > 0.5 * jerk_real


def test_the_served_sampler_smooths_and_its_outputs_agree(real_clip_features):
    from style_gen_node.pipeline import PRODUCT_SAMPLER

    assert PRODUCT_SAMPLER.smooth > 0  # the node serves the smoothed motion
    f = real_clip_features.astype(np.float32)
    rng = np.random.default_rng(1)
    noisy = f.copy()
    noisy[:, 4:67] += rng.normal(0.0, 0.004, noisy[:, 4:67].shape).astype(np.float32)
    feats, joints = PRODUCT_SAMPLER.finish(torch.as_tensor(noisy[None]), torch.zeros(1, len(f), 22, 3))
    feats, joints = feats[0].double().numpy(), joints[0].double().numpy()
    np.testing.assert_allclose(joints_from_features(feats), joints, atol=1e-5)
    jerk_real = M.j_pos(joints_from_features(f.astype(np.float64)), 20.0)
    assert M.j_pos(joints, 20.0) - jerk_real < 0.3 * (M.j_pos(joints_from_features(noisy), 20.0) - jerk_real)
