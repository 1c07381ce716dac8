"""BVH reader: real clips parse and every malformed-input path raises a named BVHError."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from human_motion import bvh as B
from human_motion.skeleton import BANDAI_NAMCO_MAPPING, NUM_JOINTS

GOOD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Leg
  {
    OFFSET 0 -10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -5 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.05
0 100 0 0 0 0 0 0 0
1 100 0 90 0 0 0 0 0
2 100 0 0 0 0 90 0 0
"""


def _write(tmp_path: Path, text: str | bytes, name: str = "clip.bvh") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


def test_good_file_fk(tmp_path: Path) -> None:
    m = B.read_bvh(_write(tmp_path, GOOD))
    assert m.joint_names == ["Hips", "Leg"] and m.parents == [-1, 0]
    assert m.fps == pytest.approx(20.0)
    pos = B.forward_kinematics(m, include_end_sites=True)
    assert pos.shape == (3, 3, 3)
    np.testing.assert_allclose(pos[0], [[0, 100, 0], [0, 90, 0], [0, 85, 0]], atol=1e-9)
    # Zrotation 90 deg on the root turns the -Y leg towards +X.
    np.testing.assert_allclose(pos[1, 1], [1 + 10, 100, 0], atol=1e-9)
    # Leg Zrotation 90 deg (its first channel) turns only its End Site: Rz(90) @ (0,-5,0) = (5,0,0).
    np.testing.assert_allclose(pos[2, 1:], [[2, 90, 0], [7, 90, 0]], atol=1e-9)


def test_channel_order_matters(tmp_path: Path) -> None:
    """Z then X differs from X then Z: the reader must honour the file's order."""
    a = GOOD
    b = GOOD.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Xrotation Zrotation Yrotation")
    line = "0 100 0 0 0 0 90 90 0\n"
    a = a.replace("2 100 0 0 0 0 90 0 0\n", line)
    b = b.replace("2 100 0 0 0 0 90 0 0\n", line)
    pa = B.forward_kinematics(B.read_bvh(_write(tmp_path, a, "a.bvh")), include_end_sites=True)
    pb = B.forward_kinematics(B.read_bvh(_write(tmp_path, b, "b.bvh")), include_end_sites=True)
    assert np.abs(pa[2, 2] - pb[2, 2]).max() > 1.0


BAD_CASES = {
    "empty": ("", "empty file"),
    "blank": ("  \n\n", "empty file"),
    "not_bvh": ("hello world\n1 2 3\n", "not a BVH"),
    "truncated_hierarchy": (GOOD.split("End Site")[0], "truncated hierarchy"),
    "no_motion": (GOOD.split("MOTION")[0], "no MOTION"),
    "truncated_motion": (GOOD.rsplit("2 100", 1)[0], "truncated motion"),
    "extra_frames": (GOOD + "3 100 0 0 0 0 0 0 0\n", "frame count mismatch"),
    "non_numeric": (GOOD.replace("1 100 0 90", "1 abc 0 90"), "non-numeric"),
    "nan": (GOOD.replace("1 100 0 90", "1 nan 0 90"), "NaN"),
    "wrong_channels": (GOOD.replace("1 100 0 90 0 0 0 0 0", "1 100 0 90 0 0 0 0"), "expected 9 channels"),
    "bad_offset": (GOOD.replace("OFFSET 0 -10 0", "OFFSET 0 x 0"), "non-numeric"),
    "bad_channel_name": (GOOD.replace("Xposition", "Wposition"), "unknown channel"),
    "bad_frame_time": (GOOD.replace("Frame Time: 0.05", "Frame Time: fast"), "Frame Time"),
    "zero_frame_time": (GOOD.replace("Frame Time: 0.05", "Frame Time: 0"), "Frame Time"),
    "missing_header": (GOOD.replace("Frames: 3\n", ""), "Frames"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input(tmp_path: Path, case: str) -> None:
    text, needle = BAD_CASES[case]
    p = _write(tmp_path, text, f"{case}.bvh")
    with pytest.raises(B.BVHError) as ei:
        B.read_bvh(p)
    assert needle in str(ei.value) and str(p) in str(ei.value), str(ei.value)
    assert isinstance(ei.value, ValueError)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(B.BVHError, match="file not found"):
        B.read_bvh(tmp_path / "nope.bvh")


def test_binary_file(tmp_path: Path) -> None:
    with pytest.raises(B.BVHError, match="not a BVH"):
        B.read_bvh(_write(tmp_path, b"\xff\xfe\x00\x81binary"))


def test_size_limit(tmp_path: Path) -> None:
    p = _write(tmp_path, GOOD)
    with pytest.raises(B.BVHError, match="over the limit"):
        B.read_bvh(p, max_bytes=100)


def test_too_few_frames(tmp_path: Path) -> None:
    p = _write(tmp_path, GOOD)
    with pytest.raises(B.BVHError, match="too few frames"):
        B.read_bvh(p, min_frames=5)


def test_resample_linear() -> None:
    t30 = np.arange(31) / 30.0
    x = np.stack([t30, 2 * t30], axis=-1)[:, None, :]  # (31, 1, 2), linear in time
    y = B.resample(x, 30, 20)
    assert y.shape == (21, 1, 2)
    np.testing.assert_allclose(y[:, 0, 0], np.arange(21) / 20.0, atol=1e-12)
    z = B.resample(y, 20, 30)
    np.testing.assert_allclose(z, x, atol=1e-12)


def test_frame_conversions() -> None:
    p = np.random.default_rng(0).normal(size=(5, 4, 3))
    r = B.generator_to_rep103(p)
    np.testing.assert_array_equal(B.rep103_to_generator(r), p)
    # facing +Z (generator) is +X forward in REP-103; up y -> z; left +X -> +Y.
    np.testing.assert_array_equal(B.generator_to_rep103(np.eye(3)), [[0, 1, 0], [0, 0, 1], [1, 0, 0]])
    # the permutation is a proper rotation (determinant +1) so handedness is kept
    assert np.linalg.det(B.generator_to_rep103(np.eye(3))) == pytest.approx(1.0)
    zup = B.to_generator_frame(np.array([[[0.0, 0.0, 150.0]]]), unit_scale=0.01, up_axis="z", put_on_floor=False)
    np.testing.assert_allclose(zup, [[[0.0, 1.5, 0.0]]])


def test_real_clip(shared_data: Path) -> None:
    path = (shared_data / "bandai_namco_motion/dataset/Bandai-Namco-Research-Motiondataset-1/data"
            / "dataset-1_walk_normal_001.bvh")
    m = B.read_bvh(path)
    assert len(m.joint_names) == 22 and m.fps == pytest.approx(30.0, rel=1e-5)
    assert BANDAI_NAMCO_MAPPING.source_joints() <= set(m.joint_names)
    j = B.load_bvh_smpl22(path)
    assert j.shape[1:] == (NUM_JOINTS, 3)
    assert j.shape[0] == int((m.num_frames - 1) / m.fps * 20 + 1e-6) + 1
    head_h = j[:, 15, 1].mean()
    assert 1.2 < head_h < 1.6, head_h  # metres, floor at 0, y up
    assert j[..., 1].min() == pytest.approx(0.0)
    # at frame 0 the actor faces +Z: left hip on the +X side
    assert j[0, 1, 0] > j[0, 2, 0]
