"""Many independent G1 simulations stepped on a thread pool (MuJoCo's `mujoco.batch.Batch`).

The same model builder, actuator PD law and gains as the single-robot bridge, so a policy trained here
meets the same robot in the bridge. Training runs a coarser timestep (default 5 ms, 4 substeps per 20 ms
control step) and may use box feet; evaluation re-checks on the bridge's 1 kHz capsule model.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from g1_robot import NUM_JOINTS, robot_table
from g1_sim_bridge.model import ModelConfig, ModelIndex, build_model


@dataclass(frozen=True)
class BatchConfig:
    nsim: int = 64
    nthread: int = 2
    control_period: float = 0.02
    model: ModelConfig = ModelConfig(timestep=0.005, foot="box", visual_meshes=False)


class G1Batch:
    def __init__(self, cfg: BatchConfig = BatchConfig()):
        self.cfg = cfg
        self.table = robot_table()
        self.model = build_model(cfg.model)
        self.idx = ModelIndex.of(self.model)
        self.batch = mujoco.batch.Batch(self.model, nsim=cfg.nsim, nthread=cfg.nthread)
        self.substeps = max(1, round(cfg.control_period / self.model.opt.timestep))
        self.qpos = self.batch.bind("qpos")
        self.qvel = self.batch.bind("qvel")
        self.ctrl = self.batch.bind("ctrl")
        self._standing_qpos = self._standing_pose()

    def _standing_pose(self) -> np.ndarray:
        from g1_sim_bridge.sim import G1Sim, SimConfig

        sim = G1Sim(SimConfig(model=self.cfg.model))
        return sim.data.qpos.copy()

    def reset(self, ids: np.ndarray | None = None) -> None:
        ids = np.arange(self.cfg.nsim) if ids is None else np.asarray(ids)
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self.qpos[ids] = self._standing_qpos
        self.qvel[ids] = 0.0
        self.ctrl[ids] = self.table.default_pose[None, :] if len(self.idx.actuator_ids) == NUM_JOINTS else 0.0
        self.batch.forward(ids)

    def step(self, joint_targets: np.ndarray, latency_steps: np.ndarray | None = None) -> None:
        """One control period for every simulation: targets (nsim, 29) in table order.

        `latency_steps` (nsim,) delays each simulation's new targets by that many physics substeps, as the
        bridge's randomised command latency does (`G1Sim`, 0-20 ms): the previous targets act until then.
        """
        a = self.idx.actuator_ids
        if latency_steps is None or not np.any(latency_steps > 0):
            self.ctrl[:, a] = joint_targets
            self.batch.step(nstep=self.substeps)
            return
        lat = np.minimum(np.asarray(latency_steps, dtype=np.int64), self.substeps)
        late = int(lat.max())
        for k in range(late):
            on = lat <= k
            if on.any():
                self.ctrl[np.ix_(on, a)] = joint_targets[on]
            self.batch.step(nstep=1)
        self.ctrl[:, a] = joint_targets
        if self.substeps > late:
            self.batch.step(nstep=self.substeps - late)

    @property
    def base_height(self) -> np.ndarray:
        return self.qpos[:, 2]
