"""Decode an MP4 into frames with the ffmpeg binary that make setup installs (imageio here has no video
backend): tests check what a video shows, not only that a file of some size exists."""
from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np


def decode_mp4(path: str | Path) -> np.ndarray:
    """(N, H, W, 3) uint8 frames of a video file."""
    ffprobe, ffmpeg = shutil.which("ffprobe"), shutil.which("ffmpeg")
    if not (ffprobe and ffmpeg):
        raise RuntimeError("ffmpeg / ffprobe not installed (requirements/apt.txt)")
    info = json.loads(subprocess.run([ffprobe, "-v", "error", "-select_streams", "v:0", "-show_entries",
                                      "stream=width,height", "-of", "json", str(path)],
                                     check=True, capture_output=True, text=True).stdout)
    w, h = info["streams"][0]["width"], info["streams"][0]["height"]
    raw = subprocess.run([ffmpeg, "-v", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
                         check=True, capture_output=True).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, h, w, 3)
