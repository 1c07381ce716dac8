"""The main job's wall time and the export latency (generate + retarget + save, no ROS, no video).

export_latency_s: the shipped generator (library content "walk", style "proud", lambda 0.5, 50 DDIM steps,
the content's length up to 10 s) through the node's request handler, retargeted to the G1 with the
retarget core (Pinocchio IK + feasibility check) and saved as a reference file; median of 3 runs after
one warm-up. The paper's full export takes 0.98 s.
demo_wall_s: `python -m styleg1_bringup.demo` as a subprocess (five node processes, lockstep tracking,
bag, plot, MP4), set-up already done.
"""
from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def export_latency(runs: int = 3) -> tuple[float, str]:
    import torch

    from retarget_node.core import retarget
    from style_gen_node.service import GeneratorService, Request

    torch.set_num_threads(1)  # as the node runs (--threads 1)
    svc = GeneratorService.from_model_dir()
    if svc.not_trained:
        raise RuntimeError(svc.not_trained)
    times, frames = [], 0
    with tempfile.TemporaryDirectory() as d:
        for k in range(runs + 1):
            t0 = time.perf_counter()
            r = svc.handle(Request("walk", "proud", 0.5, seed=k, steps=50))
            if not r.success:
                raise RuntimeError(r.message)
            ref = retarget(r.positions.astype("float64"), r.fps, reference_id="bench")
            ref.save(Path(d) / f"ref{k}.npz")
            if k:
                times.append(time.perf_counter() - t0)
            frames = r.num_frames
    return statistics.median(times), f"s (median of {runs}; {frames} frames = {frames / 20:.1f} s of motion, 1 thread)"


def demo_wall() -> tuple[float, str]:
    repo = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as d:
        t0 = time.monotonic()
        p = subprocess.run([sys.executable, "-m", "styleg1_bringup.demo", "--out", str(Path(d) / "run")], cwd=repo,
                           env=dict(os.environ), capture_output=True, text=True, timeout=900)
        wall = time.monotonic() - t0
        if p.returncode != 0:
            raise RuntimeError(f"demo failed ({p.returncode}): {p.stdout[-2000:]}{p.stderr[-2000:]}")
        ok = '"success": true' in p.stdout
    return wall, f"s (whole main job incl. graph start-up, bag, plot, MP4; trial {'succeeded' if ok else 'FAILED'})"


def run() -> list[tuple[str, float, str]]:
    rows = []
    v, u = export_latency()
    rows.append(("export_latency_s", v, u))
    v, u = demo_wall()
    rows.append(("demo_wall_s", v, u))
    return rows


if __name__ == "__main__":
    for k, v, u in run():
        print(f"{k}: {v:.4g} {u}")
