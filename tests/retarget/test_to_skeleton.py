"""Back to the judge's skeleton (retarget_node.to_skeleton): its parts exact, its whole close to the mocap it came from.

- the forward kinematics of the mapped points is MuJoCo's (the model every simulation here runs);
- the features decode (``J(.)``) to the mapped joints re-posed on the data rig, whose bone lengths are the data's;
- a real clip retargeted and mapped back lands near its own mocap joints, and a broken mapping (a mirrored arm, a
  dropped knee) does not: the figures a judge reads change.
"""
from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

CLIPS = ("dataset-2_walk_active_001", "dataset-2_walk_elderly_001", "dataset-2_run_normal_001")


def test_the_points_are_mujocos_forward_kinematics():
    from g1_robot.model import ModelConfig, ModelIndex, build_model
    from g1_robot import NUM_JOINTS
    from retarget_node.robot_model import g1_kinematics
    from retarget_node.to_skeleton import SKELETON_POINTS, skeleton_joints

    m = build_model(ModelConfig(visual_meshes=False))
    d = mujoco.MjData(m)
    idx = ModelIndex.of(m)
    kin = g1_kinematics()
    rng = np.random.default_rng(0)
    T = 6
    q = rng.uniform(kin.lower, kin.upper, (T, NUM_JOINTS))
    pos = rng.normal(0, 1, (T, 3))
    quat = rng.normal(size=(T, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)  # x y z w
    got = skeleton_joints(pos, quat, q)
    for t in range(T):
        d.qpos[0:3], d.qpos[3:7] = pos[t], quat[t][[3, 0, 1, 2]]
        d.qpos[idx.qpos_adr] = q[t]
        mujoco.mj_kinematics(m, d)
        for k, p in enumerate(SKELETON_POINTS.values()):
            b = m.body(p.frame).id
            want = d.xpos[b] + d.xmat[b].reshape(3, 3) @ np.asarray(p.offset)
            np.testing.assert_allclose(got[t, k], want, atol=1e-9, err_msg=f"{p.frame} at frame {t}")


def test_bad_input_is_refused():
    from retarget_node.to_skeleton import skeleton_features, skeleton_joints

    with pytest.raises(ValueError, match="differ in length"):
        skeleton_joints(np.zeros((3, 3)), np.tile([0, 0, 0, 1.0], (2, 1)), np.zeros((3, 29)))
    with pytest.raises(ValueError, match="non-finite"):
        skeleton_joints(np.full((2, 3), np.nan), np.tile([0, 0, 0, 1.0], (2, 1)), np.zeros((2, 29)))
    with pytest.raises(ValueError, match="no features"):
        skeleton_features(np.zeros((1, 3)), np.array([[0, 0, 0, 1.0]]), np.zeros((1, 29)), fps=30.0)


def test_the_data_rig_is_every_clips_skeleton(clip):
    from human_motion.skeleton import DATA_RIG_BONE_LENGTHS, bone_lengths

    for name in CLIPS:
        j, _ = clip(name)
        np.testing.assert_allclose(bone_lengths(j[0]), DATA_RIG_BONE_LENGTHS, atol=1e-4, err_msg=name)


def test_the_features_decode_to_the_mapped_joints_on_the_rig(retargeted):
    from human_motion import bvh as B
    from human_motion import features as F
    from human_motion.dataset import FPS
    from human_motion.skeleton import DATA_RIG_BONE_LENGTHS, bone_lengths
    from retarget_node.to_skeleton import RIG_OFFSETS, reference_features, skeleton_joints

    ref = retargeted(CLIPS[0])
    feats = reference_features(ref)
    j = B.resample(skeleton_joints(ref.root_position, ref.root_orientation, ref.joint_positions), ref.fps, FPS)
    want = F.canonicalize(B.rep103_to_generator(j), RIG_OFFSETS)[:-1]
    got = F.joints_from_features(feats)
    assert got.shape == want.shape == (len(feats), 22, 3)
    np.testing.assert_allclose(got, want, atol=2e-4)
    # a rigid skeleton: every frame has the rig's bone lengths
    np.testing.assert_allclose(bone_lengths(got), np.broadcast_to(DATA_RIG_BONE_LENGTHS, (len(got), 22)), atol=2e-4)


def _canonical_error(ref, real_joints_rep103, fps, points) -> float:
    """Mean per-joint distance (m) between the mapped-back reference and the mocap, both on the data rig, root-relative
    in the features' facing frame (the "ric" block the judges read)."""
    from human_motion import bvh as B
    from human_motion import features as F
    from human_motion.dataset import FPS
    from retarget_node.to_skeleton import RIG_OFFSETS, skeleton_features

    g = skeleton_features(ref.root_position, ref.root_orientation, ref.joint_positions, ref.fps, points)
    r = F.extract_features(B.rep103_to_generator(B.resample(real_joints_rep103, fps, FPS)), RIG_OFFSETS)
    T = min(len(g), len(r))
    a, b = g[:T, F.RIC_SLICE].reshape(T, -1, 3), r[:T, F.RIC_SLICE].reshape(T, -1, 3)
    return float(np.linalg.norm(a - b, axis=-1).mean())


def test_a_clip_comes_back_near_its_mocap_and_a_broken_mapping_does_not(clip, retargeted):
    from retarget_node.to_skeleton import SKELETON_POINTS

    P = dict(SKELETON_POINTS)
    mirrored = {**P, "left_elbow": P["right_elbow"], "right_elbow": P["left_elbow"],
                "left_wrist": P["right_wrist"], "right_wrist": P["left_wrist"]}
    dropped = {**P, "left_knee": replace(P["left_hip"])}  # the knee joint lost: the thigh points nowhere
    for name in CLIPS:
        j, fps = clip(name)
        ref = retargeted(name)
        ok = _canonical_error(ref, j, fps, P)
        bad = {k: _canonical_error(ref, j, fps, pts) for k, pts in (("mirrored arm", mirrored),
                                                                       ("dropped knee", dropped))}
        print(f"{name}: mapped back {100 * ok:.1f} cm from the mocap; "
              + ", ".join(f"{k} {100 * v:.1f} cm" for k, v in bad.items()))
        assert ok < 0.06, (name, ok)  # measured: walks 3.1-3.4 cm, the run 5.2 cm
        for k, v in bad.items():
            assert v > 1.5 * ok, (name, k, v, ok)  # measured 1.7-2.8x
