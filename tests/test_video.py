"""The trial video from two worker processes joins into one MP4, also when the output path is relative (the demo's
run folder is `runs/demo-<time>`: a relative segment list made ffmpeg's concat fail and the demo ship no video)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from g1_robot import robot_table
from styleg1_bringup.video import VideoJob, render_trial_video
from tests.media import decode_mp4


def test_two_workers_and_a_relative_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    T = 50  # states at 50 Hz -> 25 frames at 25 fps, split over the two workers
    pose = robot_table().default_pose
    job = VideoJob(t=np.arange(T) * 0.02, root_pos=np.tile([0.0, 0.0, 0.79], (T, 1)) + np.outer(np.arange(T) * 0.01, [1, 0, 0]),
                   root_quat_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (T, 1)), joints=np.tile(pose, (T, 1)),
                   ghost_root_pos=np.tile([0.3, 0.0, 0.79], (T, 1)), ghost_root_quat_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (T, 1)),
                   ghost_joints=np.tile(pose, (T, 1)), error=np.full(T, 0.02), title="test", width=320, height=180)
    out = render_trial_video(job, Path("run") / "g1.mp4", fps_state=50.0, workers=2)
    assert not out.is_absolute() and out.is_file()
    frames = decode_mp4(out)
    assert frames.shape[0] == 25 and frames.shape[1:3] == (180, 320)
    assert min(f.std() for f in frames) > 5  # drawn, not blank
