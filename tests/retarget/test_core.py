"""Retargeting core on real clips: model mapping, scaling, IK under limits, planted feet, derived quantities."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from g1_robot import END_EFFECTOR_BODIES, JOINT_NAMES, robot_table
from retarget_node import config, core, human_input, ik, quality, targets
from retarget_node.filtering import clean_mask, savgol, segments
from retarget_node.robot_model import g1_kinematics
from human_motion import bvh, metrics
from human_motion.skeleton import JOINT_INDEX as H

WALK = "dataset-2_walk_normal_001"
RUN = "dataset-2_run_normal_001"
TURN = "dataset-2_walk-turn-left_normal_001"
WALK1 = "dataset-1_walk_normal_001"


def test_pinocchio_model_maps_the_table_joints_by_name():
    kin = g1_kinematics()
    t = robot_table()
    m = kin.model
    assert m.nq == 7 + len(JOINT_NAMES) and m.nv == 6 + len(JOINT_NAMES)
    for i, name in enumerate(JOINT_NAMES):
        jm = m.joints[m.getJointId(name)]
        assert kin.q_index[i] == jm.idx_q and kin.v_index[i] == jm.idx_v
        # Pinocchio read the same MJCF limits as the robot table
        assert m.lowerPositionLimit[jm.idx_q] == pytest.approx(t.lower[i], abs=1e-6)
        assert m.upperPositionLimit[jm.idx_q] == pytest.approx(t.upper[i], abs=1e-6)
    # derived geometry: flat foot sole on the floor, a standing pelvis around the table's default height
    assert 0.02 < kin.ankle_flat_height < 0.06
    assert kin.standing_pelvis_height > 0.7


def test_box_qp_matches_a_projected_gradient_solution():
    rng = np.random.default_rng(3)
    for _ in range(20):
        M = rng.normal(size=(12, 8))
        H_ = M.T @ M + 0.1 * np.eye(8)
        g = rng.normal(size=8) * 3
        lo, hi = -np.abs(rng.normal(size=8)) * 0.3, np.abs(rng.normal(size=8)) * 0.3
        lo[:2], hi[:2] = -np.inf, np.inf
        x = ik.box_qp(H_, g, lo, hi)
        assert np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9)
        y = np.clip(np.zeros(8), lo, hi)  # reference: projected gradient, many iterations
        step = 1.0 / np.linalg.eigvalsh(H_).max()
        for _ in range(20000):
            y = np.clip(y - step * (H_ @ y - g), lo, hi)
        f = lambda z: 0.5 * z @ H_ @ z - g @ z  # noqa: E731
        assert f(x) <= f(y) + 1e-7


def test_savgol_keeps_cubics_and_removes_noise():
    t = np.linspace(0, 2, 61)
    cubic = 0.3 * t**3 - t**2 + 0.5 * t + 2
    assert np.allclose(savgol(cubic, 9, 3), cubic, atol=1e-9)
    noisy = np.sin(3 * t) + np.random.default_rng(0).normal(0, 0.05, t.size)
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert rms(savgol(noisy, 9, 3) - np.sin(3 * t)) < 0.75 * rms(noisy - np.sin(3 * t))
    m = clean_mask(np.array([1, 1, 1, 0, 1, 1, 1, 0, 0, 0, 1, 0, 0, 0, 0], dtype=bool), max_gap=2, min_len=3)
    assert segments(m) == [(0, 6)]


def test_scaling_comes_from_bone_lengths(clip):
    kin = g1_kinematics()
    j, fps = clip(WALK)
    sc = targets.compute_scaling(j, kin)
    # GMR's rule of thumb (legs ~0.9, arms ~0.8 x height/1.8 m) for this ~1.5 m actor: 0.74..0.80
    for s in (sc.thigh, sc.shin, sc.upper_arm, sc.forearm, sc.leg):
        assert 0.65 < s < 0.95
    j30, smooth, _ = human_input.prepare_human(j, fps)
    st = human_input.human_contacts(j30)
    tg = targets.build_targets(smooth, st, sc, kin)
    thigh = np.linalg.norm(tg.knee_rel, axis=-1)
    assert np.median(thigh) == pytest.approx(kin.seg["thigh"], rel=0.03)
    upper = np.linalg.norm(tg.elbow_rel, axis=-1)
    assert np.median(upper) == pytest.approx(kin.seg["upper_arm"], rel=0.03)


@pytest.mark.parametrize("name", [WALK, RUN, TURN, WALK1])
def test_real_walking_clips_meet_the_figures(retargeted, name):
    ref = retargeted(name)
    m = quality.human_metrics(ref)
    t = robot_table()
    # joint limits are constraints of the IK: nothing had to be clamped
    assert m["joint_limit_violations"] == 0
    q = ref.joint_positions
    assert np.all(q >= t.lower - 1e-9) and np.all(q <= t.upper + 1e-9)
    # no more foot sliding than the source (paper's FSF rule on the retargeted feet), no penetration
    assert m["fsf_g1"] <= m["fsf_human"], m
    assert m["max_foot_penetration_m"] < 0.01
    assert m["mean_foot_error_m"] < 0.02
    assert m["mean_keypoint_error_m"] < 0.05
    # smooth joint references: A_pos/J_pos of the same order as the paper's (0.31 / 0.28 per frame^2/^3)
    assert m["a_pos"] < 1.0 and m["j_pos"] < 1.0
    assert ref.feasibility is not None
    assert ref.feasibility.self_collision_frames <= 2


def test_stance_feet_are_planted_on_the_floor(retargeted):
    ref = retargeted(WALK)
    kin = g1_kinematics()
    sites = ref.extras["foot_sites"]
    sole = ref.extras["sole_min_z"]
    for k in range(2):
        segs = segments(ref.foot_contacts[:, k].astype(bool))
        assert len(segs) >= 3
        for a, b in segs:
            drift = np.linalg.norm(sites[a:b + 1, k, :2] - sites[a, k, :2], axis=-1).max()
            assert drift < 0.005, (k, a, b, drift)
            assert np.abs(sole[a:b + 1, k]).max() < 0.002  # on the floor, not floating, not below
    assert sole.min() > -0.001
    # stance comes from the human: it matches the paper's contact rule on the source toes most of the time
    human = ref.extras["human_joints_raw"].astype(np.float64)
    toe = metrics.contact_frames(human[:, [H["left_foot"], H["right_foot"]]], "z")
    assert (toe <= ref.foot_contacts.astype(bool)).mean() > 0.95
    assert kin.ankle_flat_height > 0


def test_derived_quantities_are_consistent(retargeted):
    ref = retargeted(TURN)
    T = ref.num_frames
    assert ref.fps == 30.0
    assert ref.root_position.shape == (T, 3) and ref.root_orientation.shape == (T, 4)
    assert ref.joint_positions.shape == (T, 29) and ref.joint_velocities.shape == (T, 29)
    assert ref.end_effector_positions.shape == (T, len(END_EFFECTOR_BODIES), 3)
    assert tuple(ref.end_effector_names) == END_EFFECTOR_BODIES and tuple(ref.joint_names) == JOINT_NAMES
    assert np.allclose(np.linalg.norm(ref.root_orientation, axis=1), 1.0)
    assert np.allclose(ref.joint_velocities[1:-1], (ref.joint_positions[2:] - ref.joint_positions[:-2]) * 15.0)
    # root velocity in the root frame: rotate back to the world and compare with the position derivative
    R = np.array([pin.Quaternion(q).toRotationMatrix() for q in ref.root_orientation])
    v_w = np.einsum("tij,tj->ti", R, ref.root_linear_velocity_b)
    assert np.allclose(v_w[1:-1], (ref.root_position[2:] - ref.root_position[:-2]) * 15.0, atol=1e-6)
    # a left turn: positive yaw rate overall, and the body-frame z rate tracks it for an upright pelvis
    assert ref.yaw_rate.mean() > 0.1
    assert np.corrcoef(ref.yaw_rate, ref.root_angular_velocity_b[:, 2])[0, 1] > 0.9
    # pelvis forward speed positive in its own frame while walking
    assert np.median(ref.root_linear_velocity_b[:, 0]) > 0.3
    # feet end effectors: the first two are the foot bodies, low while in stance
    assert ref.end_effector_positions[:, :2, 2].min() > 0.0


def test_generator_rate_input_is_resampled_to_30hz(clip):
    j, fps = clip(WALK)
    j20 = bvh.resample(j, fps, 20.0)[:60]
    ref = core.retarget(j20, 20.0)
    assert ref.fps == 30.0
    assert ref.num_frames == int(np.floor((60 - 1) / 20.0 * 30.0 + 1e-9)) + 1
    assert ref.info["joint_limit_violations"] == 0


def test_demands_beyond_the_limits_stay_inside_them(clip):
    """Elbows bent backwards and knees hyperextended in the source: the IK saturates at the limits, it does not
    produce out-of-range angles that would need clamping."""
    j, fps = clip(WALK)
    j = j[:90].copy()
    for s in ("left", "right"):
        sh, el, wr = H[f"{s}_shoulder"], H[f"{s}_elbow"], H[f"{s}_wrist"]
        d = j[:, el] - j[:, sh]
        j[:, wr] = j[:, el] + 0.9 * np.linalg.norm(j[:, wr] - j[:, el], axis=-1, keepdims=True) * (
            -np.cross(d, [0, 1, 0]) / np.linalg.norm(np.cross(d, [0, 1, 0]), axis=-1, keepdims=True))
    ref = core.retarget(j, fps, check_feasibility=False)
    t = robot_table()
    assert ref.info["joint_limit_violations"] == 0
    q = ref.joint_positions
    assert np.all(q >= t.lower - 1e-9) and np.all(q <= t.upper + 1e-9)


def test_reference_npz_roundtrip(retargeted, tmp_path):
    ref = retargeted(WALK)
    ref.save(tmp_path / "r.npz")
    from g1_robot.reference import ARRAY_FIELDS, G1Reference

    back = G1Reference.load(tmp_path / "r.npz")
    for k in ARRAY_FIELDS:
        assert np.array_equal(getattr(back, k), getattr(ref, k)), k
    assert back.feasibility.as_dict() == ref.feasibility.as_dict()
    assert back.info["joint_limit_violations"] == 0


@pytest.mark.parametrize("bad, needle", [
    (lambda j: j[:, :21], "SMPL-22"),
    (lambda j: np.where(np.arange(j.shape[0])[:, None, None] == 5, np.nan, j), "NaN"),
    (lambda j: j[:3], "too few frames"),
    (lambda j: j * 100.0, "implausible"),
])
def test_bad_inputs_raise_clear_errors(clip, bad, needle):
    j, fps = clip(WALK)
    with pytest.raises(config.RetargetError, match=needle):
        core.retarget(bad(j[:60]), fps)


def test_render_draws_the_robot_beside_the_skeleton(retargeted):
    """MuJoCo offscreen rendering (Mesa EGL, no GPU): two frames of the G1 with the human skeleton beside it."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from retarget_node import render

    ref = retargeted(WALK)
    try:
        frames = render.render_frames(ref, ref.extras["human_joints_raw"].astype(np.float64), 160, 120, every=30)
    except Exception as e:  # noqa: BLE001
        if os.environ.get("CI", "").lower() == "true":
            raise
        pytest.skip(f"no offscreen GL here: {e}")
    assert len(frames) == len(range(0, ref.num_frames, 30))
    assert frames[0].shape == (120, 160, 3) and frames[0].std() > 5
    # what is drawn: the same frames with the robot 20 m under the floor (same camera, which follows the
    # root's x/y) must differ where the robot stands, the middle of the image, and hardly elsewhere
    import copy

    sunk = copy.deepcopy(ref)
    sunk.root_position = ref.root_position.copy()
    sunk.root_position[:, 2] -= 20.0
    without = render.render_frames(sunk, None, 160, 120, every=30)
    with_robot = render.render_frames(ref, None, 160, 120, every=30)
    for a, b in zip(with_robot, without):
        diff = np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=-1)
        middle = diff[15:110, 55:105]
        assert (middle > 30).mean() > 0.05, f"the robot covers {(middle > 30).mean():.1%} of its image region"
        assert (diff[:, :20] > 30).mean() < 0.02  # the image's edge is floor / sky either way
