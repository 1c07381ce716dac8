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

from g1_robot import CONTROL_PERIOD_S, NUM_JOINTS, robot_table
from g1_robot.model import ModelConfig, ModelIndex, build_model
from g1_sim_bridge.randomization import RandomizationRanges


@dataclass(frozen=True)
class BatchConfig:
    nsim: int = 64
    nthread: int = 2
    control_period: float = CONTROL_PERIOD_S
    model: ModelConfig = ModelConfig(timestep=0.005, foot="box", visual_meshes=False, jacobian="sparse")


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
        # every simulation steps substep by substep until the largest latency. Tried and dropped: one latency
        # group at a time, each loaded twice per period: bit-identical, but 5-14 % slower at 192 simulations
        # (calls on subsets balance worse over the thread pool than whole-batch substeps cost in loads).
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

    # ------------------------------------------------------------------ domain randomisation
    def enable_randomization(self) -> None:
        """Give every simulation its own copy of the randomised model fields (needed before `randomize`)."""
        b, m = self.batch, self.model
        self.dr_friction = b.expand("geom_friction")
        self.dr_mass = b.expand("body_mass")
        self.dr_gain = b.expand("actuator_gainprm")
        self.dr_bias = b.expand("actuator_biasprm")
        self.dr_force = b.expand("actuator_forcerange")
        self.dr_inertia = b.expand("body_inertia")
        self.dr_jfric = b.expand("dof_frictionloss")
        self._nominal = (m.geom_friction.copy(), m.body_mass.copy(), m.actuator_gainprm.copy(),
                         m.actuator_biasprm.copy(), m.actuator_forcerange.copy())
        self._nominal_inertia, self._nominal_jfric = m.body_inertia.copy(), m.dof_frictionloss.copy()
        self.foot_geoms = np.concatenate(self.idx.foot_geoms)

    def randomize(self, ids: np.ndarray, rng: np.random.Generator, R: RandomizationRanges) -> np.ndarray:
        """A fresh draw from the bridge's ranges for simulations ``ids``, the batched counterpart of
        ``G1Sim.randomize`` (``randomization.apply_model_params`` plus motor strength): foot friction, body
        mass and inertia (the world body nominal), joint friction, motor strength scaling kp, kd and the
        effort limit. Returns each simulation's command latency in whole physics substeps (for `step`)."""
        fr, ms, g, bi, fo = self._nominal
        k = len(ids)
        r, dt = rng, self.model.opt.timestep
        self.dr_friction[ids] = fr
        self.dr_friction[np.ix_(ids, self.foot_geoms, [0])] = r.uniform(*R.foot_friction, (k, 1, 1))
        mass_s = r.uniform(*R.mass_scale, (k, ms.shape[0]))
        inertia_s = r.uniform(*R.inertia_scale, (k, ms.shape[0]))
        mass_s[:, 0] = inertia_s[:, 0] = 1.0
        self.dr_mass[ids] = ms * mass_s
        self.dr_inertia[ids] = self._nominal_inertia * inertia_s[..., None]
        self.dr_jfric[ids] = self._nominal_jfric
        self.dr_jfric[np.ix_(ids, self.idx.dof_adr)] = r.uniform(*R.joint_friction, (k, NUM_JOINTS))
        # the bridge rounds its latency to whole 1 ms steps; here to whole physics substeps
        latency_steps = np.rint(r.uniform(*R.latency_s, k) / dt).astype(np.int64)
        s = r.uniform(*R.motor_strength, (k, NUM_JOINTS))
        a = self.idx.actuator_ids
        self.dr_gain[ids] = g
        self.dr_bias[ids] = bi
        self.dr_force[ids] = fo
        self.dr_gain[np.ix_(ids, a, [0])] = g[a, 0][None, :, None] * s[..., None]
        self.dr_bias[np.ix_(ids, a, [1, 2])] = bi[a][:, [1, 2]][None] * s[..., None]
        self.dr_force[np.ix_(ids, a, [0, 1])] = fo[a][None] * s[..., None]
        return latency_steps

    @property
    def base_height(self) -> np.ndarray:
        return self.qpos[:, 2]
