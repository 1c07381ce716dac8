"""training.style_on_robot's part swap: replacing a part of an executed motion by the reference's own is exact, so
the figures of the `parts` table differ only by what the robot did."""
from __future__ import annotations

import numpy as np


def test_a_motion_swapped_with_itself_is_unchanged_and_a_real_difference_shows(retargeted):
    from training.style_on_robot import _at_instants, swapped_parts

    ref = retargeted("dataset-2_walk_active_001")
    fps = 50.0
    n = int(ref.duration * fps)
    pos, quat, q = _at_instants(ref, n, fps)
    ex = {"fps": fps, "root_pos": pos, "root_quat_xyzw": quat, "joint_pos": q}
    v = swapped_parts(ref, ex)
    want = v["the reference (at the executed instants)"]
    for k, f in v.items():
        np.testing.assert_allclose(f, want, atol=1e-4, err_msg=k)
    # the robot turned 30 deg away and walked its legs 0.2 rad off: the path swap undoes the first, the leg swap the
    # second, and only where they apply
    c, s = np.cos(np.pi / 12), np.sin(np.pi / 12)
    turned = dict(ex, root_quat_xyzw=np.concatenate([np.zeros((n, 2)), np.full((n, 1), s), np.full((n, 1), c)], 1))
    from styleg1_common.geometry import quat_mul
    turned["root_quat_xyzw"] = quat_mul(turned["root_quat_xyzw"][:, [3, 0, 1, 2]], quat[:, [3, 0, 1, 2]])[:, [1, 2, 3, 0]]
    v = swapped_parts(ref, turned)
    assert np.abs(v["executed"] - want).max() > 0.05
    np.testing.assert_allclose(v["executed, the reference's path (x, y, heading)"], want, atol=1e-3)
    off = dict(ex, joint_pos=q + np.r_[np.full(12, 0.2), np.zeros(17)])
    v = swapped_parts(ref, off)
    assert np.abs(v["executed"] - want).max() > 0.05
    np.testing.assert_allclose(v["executed, the reference's legs"], want, atol=1e-4)
    assert np.abs(v["executed, the reference's waist and arms"] - want).max() > 0.05
