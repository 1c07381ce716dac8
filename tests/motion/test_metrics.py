"""FSF, A_pos, J_pos and foot-skating ratio against closed-form trajectories and a real clip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from human_motion import bvh as B
from human_motion import metrics as M


def _feet(T: int, step_l: float, step_r: float, h: float = 0.01) -> np.ndarray:
    """(T, 2, 3) y-up feet sliding along +X at constant per-frame steps."""
    t = np.arange(T, dtype=np.float64)
    p = np.zeros((T, 2, 3))
    p[:, 0, 0], p[:, 1, 0] = step_l * t, step_r * t
    p[:, :, 1] = h
    p[:, 1, 2] = 0.2
    return p


def test_fsf_constant_slide() -> None:
    r = M.foot_sliding_factor(_feet(50, 0.01, 0.0), fps=30, foot_indices=None)
    # frame 0 has no predecessor -> contact frames 1..49 -> 48 pairs per foot
    assert r.pairs == (48, 48)
    assert r.per_foot == pytest.approx((0.01, 0.0))
    assert r.fsf == pytest.approx(0.005)
    assert r.fsf_speed == pytest.approx(0.15)


def test_fsf_thresholds() -> None:
    fast = M.foot_sliding_factor(_feet(20, 0.03, 0.03), fps=30, foot_indices=None)  # >= 2 cm/frame: no contact
    assert fast.pairs == (0, 0) and fast.fsf == 0.0
    high = M.foot_sliding_factor(_feet(20, 0.01, 0.01, h=0.06), fps=30, foot_indices=None)  # above 5 cm
    assert high.pairs == (0, 0) and high.fsf == 0.0
    # vertical motion counts for the contact test (3-D displacement) but not for the sliding sum
    p = _feet(20, 0.0, 0.0)
    p[:, :, 1] = 0.01 + 0.001 * (np.arange(20) % 2)[:, None]
    r = M.foot_sliding_factor(p, fps=30, foot_indices=None)
    assert r.pairs == (18, 18) and r.fsf == pytest.approx(0.0)


def test_fsf_alternating_stance() -> None:
    """Stance 10 frames sliding 5 mm/frame, swing 10 frames high: S = 0.005 on stance pairs only."""
    T = 40
    p = np.zeros((T, 2, 3))
    stance = (np.arange(T) // 10) % 2 == 0
    p[:, 0, 1] = np.where(stance, 0.0, 0.2)
    p[:, 0, 0] = np.cumsum(np.where(stance, 0.005, 0.0))
    p[:, 1, 1] = 0.0  # right foot planted
    r = M.foot_sliding_factor(p, fps=20, foot_indices=None)
    # left contacts: frames 1..9 and 21..29 (frame 20 follows a 20 cm drop -> not contact)
    assert r.pairs[0] == 8 + 8 and r.per_foot[0] == pytest.approx(0.005)
    assert r.pairs[1] == T - 2 and r.per_foot[1] == 0.0
    assert r.fsf == pytest.approx(0.0025)


def test_fsf_up_axis_and_joint_indices() -> None:
    p = _feet(30, 0.01, 0.01)
    zup = B.generator_to_rep103(p)  # same motion, z up
    assert M.fsf(zup, fps=30, up_axis="z", foot_indices=None) == pytest.approx(M.fsf(p, 30, "y", None))
    joints = np.zeros((30, 22, 3))
    joints[:, 10], joints[:, 11] = p[:, 0], p[:, 1]
    joints[:, :10, 1] = 1.0  # other joints high up
    assert M.fsf(joints, fps=30) == pytest.approx(0.01)


def test_apos_jpos_closed_form() -> None:
    fps = 30.0
    t = np.arange(60) / fps
    # quadratic: second difference is 2 a dt^2 everywhere, third difference 0
    q = np.stack([0.5 * t ** 2, -1.5 * t ** 2], axis=-1)  # (T, 2)
    dt = 1 / fps
    assert M.a_pos(q, fps) == pytest.approx((0.5 + 1.5) * 2 * dt ** 2)
    assert M.a_pos(q, fps, si_units=True) == pytest.approx(4.0)
    assert M.j_pos(q, fps) == pytest.approx(0.0, abs=1e-12)
    # cubic: third difference is 6 c dt^3
    c = t[:, None, None] ** 3 * np.ones((1, 3, 3))  # (T, 3 joints, 3) -> 9 coordinates
    assert M.j_pos(c, fps) == pytest.approx(9 * 6 * dt ** 3)
    # sinusoid q = A sin(w t), k = 2 sin(w dt / 2): Delta^2 q(t) = -k^2 q(t - dt) and
    # Delta^3 q(t) = -k^3 A cos(w (t - 1.5 dt)); averaged with the paper's 1/(T-2), 1/(T-3)
    A, w = 0.3, 2 * np.pi * 1.5
    s = A * np.sin(w * t)
    k = 2 * np.sin(w * dt / 2)
    exp_a = np.mean(np.abs(k ** 2 * A * np.sin(w * t[1:-1])))
    exp_j = np.mean(np.abs(k ** 3 * A * np.cos(w * (t[3:] - 1.5 * dt))))
    assert M.a_pos(s, fps) == pytest.approx(exp_a, rel=1e-9)
    assert M.j_pos(s, fps) == pytest.approx(exp_j, rel=1e-9)
    # per-frame values shrink at a higher rate; the SI variant is (nearly) rate independent
    t2 = np.arange(120) / 60.0
    assert M.a_pos(A * np.sin(w * t2), 60) < M.a_pos(s, fps)
    assert M.a_pos(A * np.sin(w * t2), 60, si_units=True) == pytest.approx(M.a_pos(s, fps, si_units=True), rel=0.02)
    with pytest.raises(ValueError):
        M.j_pos(q[:3], fps)


def test_foot_skating_ratio() -> None:
    p = _feet(31, 0.02, 0.0)  # left foot low, 0.02 m/frame * 30 = 0.6 m/s > 0.5
    assert M.foot_skating_ratio(p, fps=30, foot_indices=None) == pytest.approx(1.0)
    assert M.foot_skating_ratio(p, fps=20, foot_indices=None) == 0.0  # 0.4 m/s
    p[15:, 0, 1] = 0.2  # lifted for the second half
    assert M.foot_skating_ratio(p, fps=30, foot_indices=None) == pytest.approx(14 / 30)
    assert M.foot_skating_ratio(p, fps=30, foot_indices=None, avg_window=5) == pytest.approx(14 / 30)
    spike = _feet(31, 0.0, 0.0)
    spike[10:, 0, 0] += 0.03  # one 0.9 m/s jump: counted raw, averaged away over 5 pairs
    assert M.foot_skating_ratio(spike, fps=30, foot_indices=None) == pytest.approx(1 / 30)
    assert M.foot_skating_ratio(spike, fps=30, foot_indices=None, avg_window=5) == 0.0


def test_metrics_on_real_clip(shared_data: Path) -> None:
    path = (shared_data / "bandai_namco_motion/dataset/Bandai-Namco-Research-Motiondataset-1/data"
            / "dataset-1_walk_normal_001.bvh")
    j20 = B.load_bvh_smpl22(path, target_fps=20.0)
    j30 = B.load_bvh_smpl22(path, target_fps=30.0)
    r20 = M.foot_sliding_factor(j20, fps=20)
    r30 = M.foot_sliding_factor(j30, fps=30)
    rep = B.generator_to_rep103(j30)
    r30z = M.foot_sliding_factor(rep, fps=30, up_axis="z")
    print(f"\n{path.name}: FSF@20fps {r20.fsf * 100:.3f} cm/pair (pairs {r20.pairs}), "
          f"FSF@30fps {r30.fsf * 100:.3f} cm/pair (pairs {r30.pairs}), "
          f"A_pos@20 {M.a_pos(j20, 20):.4f} m, J_pos@20 {M.j_pos(j20, 20):.4f} m, "
          f"A_pos@30 {M.a_pos(j30, 30):.4f} m, J_pos@30 {M.j_pos(j30, 30):.4f} m, "
          f"skating@20 {M.foot_skating_ratio(j20, 20):.3f}, skating@30 {M.foot_skating_ratio(j30, 30):.3f}, "
          f"skating@20 (5-frame avg) {M.foot_skating_ratio(j20, 20, avg_window=5):.3f}")
    assert r30z.fsf == pytest.approx(r30.fsf)
    assert 0.0 <= r20.fsf < 0.01 and min(r20.pairs) > 10  # clean mocap: sub-cm stance drift
    assert M.a_pos(j20, 20) > 0 and M.j_pos(j20, 20) > 0
