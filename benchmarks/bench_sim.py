"""Simulator core speed: one robot at 1 kHz PD, and batches of robots at 20 ms control steps."""
from __future__ import annotations

import time

import mujoco
import numpy as np

from g1_sim_bridge.batch import BatchConfig, G1Batch
from g1_robot.model import ModelConfig
from g1_sim_bridge.sim import G1Sim, SimConfig


def sim_realtime_factor(sim_seconds: float = 10.0) -> float:
    """Simulated seconds per wall second: 1 kHz PD, one robot, one thread, a command every 20 ms."""
    sim = G1Sim()
    pose = sim.table.default_pose
    t = time.perf_counter()
    for _ in range(round(sim_seconds / 0.02)):
        sim.set_targets(pose)
        sim.advance(0.02)
    return sim_seconds / (time.perf_counter() - t)


def batch_env_steps_per_s(nsim: int, nthread: int, foot: str, control_steps: int = 100) -> float:
    cfg = BatchConfig(nsim=nsim, nthread=nthread,
                      model=ModelConfig(timestep=0.005, foot=foot, visual_meshes=False))  # type: ignore[arg-type]
    b = G1Batch(cfg)
    b.reset()
    targets = np.repeat(b.table.default_pose[None], nsim, 0)
    b.step(targets)
    t = time.perf_counter()
    for _ in range(control_steps):
        b.step(targets)
    return nsim * control_steps / (time.perf_counter() - t)


def loop_env_steps_per_s(nsim: int, foot: str, control_steps: int = 20) -> float:
    """Baseline: a plain Python loop over one MjData per robot, same model and substeps."""
    sims = [G1Sim(SimConfig(model=ModelConfig(timestep=0.005, foot=foot, visual_meshes=False))) for _ in range(nsim)]
    pose = sims[0].table.default_pose
    t = time.perf_counter()
    for _ in range(control_steps):
        for s in sims:
            s.data.ctrl[s.idx.actuator_ids] = pose
            mujoco.mj_step(s.model, s.data, nstep=4)
    return nsim * control_steps / (time.perf_counter() - t)


def run() -> list[tuple[str, float, str]]:
    rows = [("sim_realtime_factor", sim_realtime_factor(), "x (1 kHz PD, 1 robot, 1 thread, capsule feet)")]
    box2 = batch_env_steps_per_s(128, 2, "box")
    cap2 = batch_env_steps_per_s(128, 2, "capsules")
    box1 = batch_env_steps_per_s(128, 1, "box")
    loop = loop_env_steps_per_s(16, "box")
    rows += [
        ("sim_env_steps_per_s", box2, "env-steps/s (20 ms = 4x5 ms, 128 robots, 2 threads, box feet)"),
        ("sim_env_steps_per_s_capsule_feet", cap2, "env-steps/s (same, 7 capsules per foot)"),
        ("sim_batch_thread_scaling", box2 / box1, "x (2 threads vs 1, same process)"),
        ("sim_batch_speedup_vs_python_loop", box1 / loop, "x (1-thread batch vs Python loop over MjData)"),
    ]
    return rows
