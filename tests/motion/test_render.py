"""Stick-figure GIF/MP4 and contact plot, from Python and from the command line; bad inputs."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from human_motion import render as R
from human_motion.bvh import load_bvh_smpl22
from human_motion.features import extract_features

D1 = "bandai_namco_motion/dataset/Bandai-Namco-Research-Motiondataset-1/data/"
D2 = "bandai_namco_motion/dataset/Bandai-Namco-Research-Motiondataset-2/data/"


@pytest.fixture(scope="module")
def two_clips(shared_data: Path) -> tuple[Path, Path]:
    return shared_data / D1 / "dataset-1_walk_proud_001.bvh", shared_data / D2 / "dataset-2_walk_elderly_001.bvh"


def test_gif_side_by_side(two_clips, tmp_path):
    import imageio.v3 as iio
    a, b = (load_bvh_smpl22(p) for p in two_clips)
    out = R.render_animation([a, b[:10]], tmp_path / "cmp.gif", titles=["content", "exemplar"], max_frames=6, stride=2)
    assert out.stat().st_size > 1000
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 6 and frames.shape[2] > frames.shape[1]  # two panels side by side
    assert frames.std() > 1.0  # not a blank image


@pytest.mark.skipif(shutil.which("ffmpeg") is None and os.environ.get("CI", "").lower() != "true",
                    reason="no ffmpeg binary (make setup installs it; under CI its absence fails)")
def test_mp4(two_clips, tmp_path):
    from tests.media import decode_mp4

    out = R.render_animation(load_bvh_smpl22(two_clips[0]), tmp_path / "a.mp4", max_frames=4)
    assert out.stat().st_size > 500
    frames = decode_mp4(out)  # decoded, not just a file of some size
    assert frames.shape[0] == 4, frames.shape
    assert all(f.std() > 1.0 for f in frames)  # none blank
    assert np.abs(frames[-1].astype(float) - frames[0].astype(float)).mean() > 0.1  # the figure moves


def test_features_npy_and_plot_via_cli(two_clips, tmp_path):
    j = load_bvh_smpl22(two_clips[0])
    np.save(tmp_path / "feat.npy", extract_features(j).astype(np.float32))
    np.save(tmp_path / "joints.npy", j)
    rc = R.main([str(two_clips[1]), str(tmp_path / "feat.npy"), str(tmp_path / "joints.npy"), "--out",
                 str(tmp_path / "x.gif"), "--max-frames", "3", "--plot", str(tmp_path / "x.png")])
    assert rc == 0
    assert (tmp_path / "x.gif").stat().st_size > 1000 and (tmp_path / "x.png").stat().st_size > 1000
    jf = R.load_motion(tmp_path / "feat.npy")
    assert jf.shape == (len(j) - 1, 22, 3)


def test_bad_inputs(tmp_path, capsys):
    with pytest.raises(FileNotFoundError):
        R.load_motion(tmp_path / "missing.bvh")
    (tmp_path / "a.txt").write_text("hello")
    with pytest.raises(R.RenderError, match="unsupported file type"):
        R.load_motion(tmp_path / "a.txt")
    np.save(tmp_path / "bad.npy", np.zeros((10, 5)))
    with pytest.raises(R.RenderError, match="expected joints"):
        R.load_motion(tmp_path / "bad.npy")
    nan = np.zeros((4, 22, 3))
    nan[1, 2, 0] = np.nan
    with pytest.raises(R.RenderError, match="NaN"):
        R.as_joints(nan)
    with pytest.raises(R.RenderError, match=".gif or .mp4"):
        R.render_animation(np.zeros((3, 22, 3)), tmp_path / "x.avi")
    assert R.main([str(tmp_path / "missing.bvh"), "--out", str(tmp_path / "y.gif")]) == 2
    assert "file not found" in capsys.readouterr().out
