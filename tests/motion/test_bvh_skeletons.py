"""User exemplars from the common skeletons (Mixamo, CMU, LAFAN1, 100STYLE) or a user joint map, in any unit, up
axis and frame rate, mapped to SMPL-22 or refused naming the missing joints. The BVH files are written here."""
from __future__ import annotations

import json

import numpy as np
import pytest

from human_motion import bvh as B
from bvh_writer import SMPL_ROLE, write_bvh
from human_motion.skeleton import MAPPINGS, SMPL22_JOINT_NAMES

@pytest.mark.parametrize("skeleton,unit,up,expect_unit", [
    ("mixamo", 0.01, "y", 0.01),   # Mixamo exports: centimetres, y up
    ("lafan1", 0.01, "y", 0.01),
    ("cmu", 0.056444, "y", 0.056444),  # the CMU BVH conversion's own unit
    ("100style", 0.01, "z", 0.01),  # z up
    ("mixamo", 1.0, "z", 1.0),     # metres, z up (e.g. a Blender export)
])
def test_common_skeletons_map_to_smpl22(tmp_path, skeleton, unit, up, expect_unit):
    f = tmp_path / f"{skeleton}.bvh"
    write_bvh(f, skeleton, unit=unit, up=up, fps=60.0)
    bvh = B.read_bvh(f)
    m = B.pick_mapping(bvh)
    assert m.dataset == skeleton
    scale, axis = B.detect_units_and_up(bvh, m)
    assert scale == pytest.approx(expect_unit) and axis == up
    j = B.load_bvh_smpl22(f, mapping=m, target_fps=20.0, unit_scale=None, up_axis=None)
    assert j.shape == (15, 22, 3)  # 45 frames at 60 fps -> 0.73 s at 20 fps
    idx = {n: i for i, n in enumerate(SMPL22_JOINT_NAMES)}
    # generator frame: y up, metres, floor at 0; the head 1.57 m above the ankles' rest height; walking +z
    assert j[0, idx["head"], 1] - j[0, idx["left_ankle"], 1] == pytest.approx(1.48, abs=0.01)
    assert j[..., 1].min() == pytest.approx(0.0, abs=1e-6)
    assert j[0, idx["left_shoulder"], 0] > j[0, idx["right_shoulder"], 0]  # left is +x
    assert j[-1, idx["pelvis"], 2] - j[0, idx["pelvis"], 2] == pytest.approx(1.2 * 0.7, abs=0.05)


def test_units_and_up_axis_do_not_change_the_motion(tmp_path):
    a, b = tmp_path / "a.bvh", tmp_path / "b.bvh"
    write_bvh(a, "lafan1", unit=0.01, up="y", fps=30.0)
    write_bvh(b, "lafan1", unit=1.0, up="z", fps=30.0)
    ja = B.load_bvh_smpl22(a, mapping="lafan1", unit_scale=None, up_axis=None)
    jb = B.load_bvh_smpl22(b, mapping="lafan1", unit_scale=None, up_axis=None)
    np.testing.assert_allclose(ja, jb, atol=1e-5)


def test_an_unknown_skeleton_is_refused_naming_the_missing_joints(tmp_path):
    f = tmp_path / "odd.bvh"
    write_bvh(f, "mixamo")
    f.write_text(f.read_text().replace("mixamorig:LeftToeBase", "mixamorig:LeftToe_End"))
    with pytest.raises(ValueError) as e:
        B.pick_mapping(B.read_bvh(f))
    assert "closest: mixamo" in str(e.value) and "mixamorig:LeftToeBase" in str(e.value)


def test_a_user_joint_map(tmp_path):
    f = tmp_path / "custom.bvh"
    write_bvh(f, "custom", unit=0.01)
    role = SMPL_ROLE
    jmap = tmp_path / "custom.joints.json"
    jmap.write_text(json.dumps({k: f"j_{v}" for k, v in role.items()}))
    bvh = B.read_bvh(f)
    with pytest.raises(ValueError, match="skeleton not recognised"):
        B.pick_mapping(bvh)
    m = B.pick_mapping(bvh, jmap)
    assert B.detect_units_and_up(bvh, m) == (0.01, "y")
    # the same motion as a known skeleton's
    g = tmp_path / "lafan.bvh"
    write_bvh(g, "lafan1", unit=0.01)
    np.testing.assert_allclose(B.load_bvh_smpl22(f, mapping=m), B.load_bvh_smpl22(g, mapping="lafan1"), atol=1e-6)
    jmap.write_text(json.dumps({**{k: f"j_{v}" for k, v in role.items()}, "head": "j_skull"}))
    with pytest.raises(ValueError, match="j_skull"):
        B.pick_mapping(bvh, jmap)


def test_the_data_sets_own_skeleton_is_detected_as_centimetres_y_up(shared_data):
    bvh = B.read_bvh(next((shared_data / "bandai_namco_motion" / "dataset").rglob("dataset-2_walk_normal_001.bvh")))
    m = B.pick_mapping(bvh)
    assert m is MAPPINGS["bandai_namco"] and B.detect_units_and_up(bvh, m) == (0.01, "y")
