"""Retargeting speed: one 10 s clip on one core (real-time factor) and batch mode on both cores (frames/s)."""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

CLIP = "bandai_namco_motion/dataset/Bandai-Namco-Research-Motiondataset-2/data/dataset-2_walk_normal_001.bvh"


def _data_root() -> Path:
    root = Path(os.environ.get("STYLEG1_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))
    if not (root / CLIP).is_file():
        raise FileNotFoundError(f"benchmark clip {root / CLIP} not found (set STYLEG1_DATA)")
    return root


def ten_second_clip() -> np.ndarray:
    """300 frames (10 s at 30 Hz) of real walking; the clip is played forward then backward if shorter."""
    from retarget_node.human_input import load_bvh_rep103

    j, _ = load_bvh_rep103(_data_root() / CLIP)
    while j.shape[0] < 300:
        j = np.concatenate([j, j[::-1][1:]], axis=0)
    return j[:300]


def retarget_realtime_factor(repeats: int = 3) -> tuple[float, float]:
    """(full, ik_only) seconds of motion per wall second on one core; full = IK + derivation + feasibility filter."""
    from retarget_node.core import retarget
    from retarget_node.feasibility import FeasibilityChecker
    from retarget_node.robot_model import collision_capsules, g1_kinematics

    kin, checker = g1_kinematics(), FeasibilityChecker()
    collision_capsules()
    j = ten_second_clip()
    retarget(j[:60], 30.0, kin=kin, feasibility_checker=checker)  # warm-up
    best_full, best_ik = np.inf, np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        ref = retarget(j, 30.0, kin=kin, feasibility_checker=checker)
        best_full = min(best_full, time.perf_counter() - t)
        best_ik = min(best_ik, ref.info["ik_time_s"])
    return 10.0 / best_full, 10.0 / best_ik


def batch_frames_per_s(clips: int = 24, workers: int = 2) -> float:
    from retarget_node.batch import run_batch

    root = _data_root()
    src = tempfile.mkdtemp(prefix="bench_retarget_src_")
    out = tempfile.mkdtemp(prefix="bench_retarget_out_")
    try:
        files = sorted((root / "bandai_namco_motion" / "dataset").rglob("*.bvh"))
        step = max(1, len(files) // clips)
        for f in files[::step][:clips]:
            os.symlink(f, Path(src) / f.name)
        t = time.perf_counter()
        rows = run_batch(Path(src), Path(out), workers=workers, quiet=True)
        wall = time.perf_counter() - t
        return sum(int(r.get("frames", 0)) for r in rows if r["status"] != "error") / wall
    finally:
        shutil.rmtree(src, ignore_errors=True)
        shutil.rmtree(out, ignore_errors=True)


def run() -> list[tuple[str, float, str]]:
    full, ik = retarget_realtime_factor()
    return [
        ("retarget_realtime_factor", full, "x (10 s clip at 30 Hz, 1 core: IK + derivatives + feasibility filter)"),
        ("retarget_ik_realtime_factor", ik, "x (same clip, IK and targets only)"),
        ("retarget_batch_frames_per_s", batch_frames_per_s(), "frames/s (batch mode, 24 real clips, 2 worker processes)"),
    ]


if __name__ == "__main__":
    for name, value, unit in run():
        print(f"{name}: {value:.4g} {unit}")
