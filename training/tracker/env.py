"""Vectorised G1 tracking environment for PPO, on the bridge's simulator core (`G1Batch`).

Same model builder, PD law, gains, torque limits and armature as the bridge; physics at 200 Hz with 4
substeps per 50 Hz policy step and box feet for speed (evaluation re-checks at 1 kHz with capsule feet).
Rewards are the paper's appendix table (weights and scales as given, `rewards.py`); starts on random reference frames
with failure-weighted sampling over 1 s bins (optionally the references too, by their failure rate:
``adaptive_refs``); terminations on root-height and end-effector height error and tilt mismatch (optionally on the
pelvis's horizontal distance from the reference's, ``anchor_error``); velocity pushes and seeded per-environment
randomisation drawn from the bridge's own `RandomizationRanges`: foot friction, mass, inertia, motor strength, joint
friction, command latency and sensor noise (without the bridge's latency, measured on the test walks without pushes,
a policy lost 10 points of success). A policy that observes the anchor (``PolicyConfig.anchor``) gets its own position
from the robot's state estimate (``tracker_node.estimator.LegOdometry``, run here on the simulated, noisy sensors as
on the robot, the soles from the sensed joints) and is rewarded for the true pelvis path (``RewardWeights.anchored``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from g1_robot import END_EFFECTOR_BODIES, FOOT_BODIES, HAND_BODIES, NUM_JOINTS, robot_table
from g1_robot.model import ModelConfig
from g1_sim_bridge.batch import BatchConfig, G1Batch
from g1_sim_bridge.randomization import RandomizationRanges
from styleg1_common.geometry import (gravity_in_base_wxyz, quat_mul, quat_to_matrix_wxyz, random_small_rotation,
                                     rpy_from_wxyz, xyzw_to_wxyz, yaw_frame_wxyz, yaw_from_wxyz)
from tracker_node.controller import load_velocity_estimator
from tracker_node.estimator import FootKinematics, LegOdometry, heading_rotate
from tracker_node.policy import PolicyConfig, ProprioHistory, action_to_target, assemble, proprio_frame
from tracker_node.reference import ReferenceBank
from training.tracker.rewards import ERRORS, RewardWeights, TrackingSample, reward

@dataclass(frozen=True)
class EnvConfig:
    num_envs: int = 256
    nthread: int = 2
    physics_dt: float = 0.005
    foot: str = "box"
    jacobian: str = "sparse"            # ModelConfig.jacobian: same physics, ~19 % cheaper at 200 Hz here
    max_episode_s: float = 10.0
    root_height_error: float = 0.25     # m, termination
    ee_height_error: float = 0.25       # m, termination (feet and hands)
    tilt_error: float = 0.8             # |gravity_b - gravity_b_ref| termination (BeyondMimic-like)
    anchor_error: float = 0.0           # m, termination on the true horizontal pelvis distance from the reference's
                                        # (PHC / OmniH2O-like; 0 = off): falling behind or straying ends the episode
    start_noise_joint: float = 0.05     # rad
    push_interval_s: tuple[float, float] = (1.0, 3.0)
    push_velocity: float = 0.5          # m/s, max horizontal velocity push
    randomize: bool = True
    ranges: RandomizationRanges = RandomizationRanges()  # the bridge's table: friction, mass, latency, noise...
    estimator: str = "kinematic"        # the anchor's pose estimate (`tracker_node.controller.load_velocity_estimator`):
                                        # "kinematic" leg odometry alone, "learned" the deployed slip correction, or
                                        # a velocity model's path (one fitted to this physics: velocity_estimator
                                        # collect --physics training)
    bin_s: float = 1.0                  # failure-weighted start sampling bins
    adaptive_refs: float = 0.0          # share of starts whose reference is drawn by its failure rate (the rest
                                        # uniform over references; 0 = every reference alike)
    failure_rate_step: float = 0.05     # the per-reference failure rate's moving-average step, per ended episode
    seed: int = 0
    rewards: RewardWeights = RewardWeights()  # weights and scales of the reward terms (rewards.py)
    policy: PolicyConfig = field(default_factory=PolicyConfig)


class TrackingEnv:
    def __init__(self, bank: ReferenceBank, cfg: EnvConfig = EnvConfig()):
        self.cfg, self.bank = cfg, bank
        self.pcfg = cfg.policy
        self.table = robot_table()
        self.n = cfg.num_envs
        self.sim = G1Batch(BatchConfig(nsim=cfg.num_envs, nthread=cfg.nthread, control_period=self.pcfg.control_dt,
                                       model=ModelConfig(timestep=cfg.physics_dt, foot=cfg.foot,  # type: ignore[arg-type]
                                                         gain_set=self.pcfg.gain_set, visual_meshes=False,
                                                         jacobian=cfg.jacobian)))
        m = self.sim.model
        self.xpos = self.sim.batch.bind("xpos")
        self.sensordata = self.sim.batch.bind("sensordata")
        self.acc_adr = self.sim.idx.acc_adr
        self.ee_ids = np.array([m.body(b).id for b in END_EFFECTOR_BODIES[:4]])  # feet + hands
        self.foot_ids = np.array([m.body(b).id for b in FOOT_BODIES])
        self.odometry = LegOdometry(self.n, control_dt=self.pcfg.control_dt,
                                    velocity=load_velocity_estimator(cfg.estimator))
        self.kinematics = FootKinematics()
        self.recorder = None  # an `EpisodeRecorder` keeps what the estimate was fed, per episode (velocity_estimator)
        self.refit = None     # an `OnlineRefit` gets every tick's velocity-model input and true velocity
        self.prev_root_xy = np.zeros((self.n, 2))  # the true pelvis xy at the last estimate update
        assert tuple(END_EFFECTOR_BODIES[:4]) == (*FOOT_BODIES, *HAND_BODIES)
        self.qadr, self.dadr = self.sim.idx.qpos_adr, self.sim.idx.dof_adr
        self.rng = np.random.default_rng(cfg.seed)
        self.ref_idx = np.zeros(self.n, dtype=np.int64)
        self.t = np.zeros(self.n)
        self.t0 = np.zeros(self.n)
        self.prev_action = np.zeros((self.n, NUM_JOINTS))
        self.history = ProprioHistory(self.n, self.pcfg.history)
        self.next_push = np.zeros(self.n)
        self.prev_foot_xy = np.zeros((self.n, 2, 2))
        nbins = np.ceil(bank.durations / cfg.bin_s).astype(int) + 1
        self.fail_counts = [np.ones(k) for k in nbins]
        self.ref_failure = np.full(len(bank), 0.5)  # each reference's episode failure rate (moving average)
        self.episode_return = np.zeros(self.n)
        self.episode_len = np.zeros(self.n, dtype=np.int64)
        self.latency_steps = np.zeros(self.n, dtype=np.int64)
        if cfg.randomize:
            self.sim.enable_randomization()
        self.reset(np.arange(self.n))

    # ------------------------------------------------------------------ randomisation
    def _randomize(self, ids: np.ndarray) -> None:
        if self.cfg.randomize:
            self.latency_steps[ids] = self.sim.randomize(ids, self.rng, self.cfg.ranges)

    # ------------------------------------------------------------------ resets
    def reference_probabilities(self) -> np.ndarray:
        """Where episodes start: ``adaptive_refs`` of the starts by each reference's failure rate, the rest uniform
        (BeyondMimic's adaptive sampling, over references; within one, by failure-weighted 1 s bins)."""
        n, a = len(self.bank), self.cfg.adaptive_refs
        uniform = np.full(n, 1.0 / n)
        if a <= 0.0:
            return uniform
        f = self.ref_failure + 1e-3
        return (1.0 - a) * uniform + a * f / f.sum()

    def _sample_starts(self, ids: np.ndarray) -> None:
        probs = self.reference_probabilities() if self.cfg.adaptive_refs > 0.0 else None
        for i in ids:
            r = self.rng.integers(len(self.bank)) if probs is None else self.rng.choice(len(probs), p=probs)
            w = self.fail_counts[r]
            b = self.rng.choice(len(w), p=w / w.sum())
            t = min((b + self.rng.random()) * self.cfg.bin_s, max(self.bank.durations[r] - 0.5, 0.0))
            self.ref_idx[i], self.t[i] = r, t
        self.t0[ids] = self.t[ids]

    def reset(self, ids: np.ndarray) -> None:
        if len(ids) == 0:
            return
        if self.recorder is not None:
            self.recorder.end(ids)
        self._sample_starts(ids)
        self._randomize(ids)
        self.sim.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        ri, t = self.ref_idx[ids], self.t[ids]
        pos = self.bank.sample("root_pos", ri, t)
        quat = xyzw_to_wxyz(self.bank.sample("root_quat", ri, t))
        quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
        q = self.bank.sample("q", ri, t) + self.rng.normal(0, self.cfg.start_noise_joint, (len(ids), NUM_JOINTS))
        q = self.table.clamp(q)
        rot = quat_to_matrix_wxyz(quat)
        qpos = np.zeros((len(ids), self.sim.model.nq))
        qvel = np.zeros((len(ids), self.sim.model.nv))
        qpos[:, 0:3], qpos[:, 3:7], qpos[:, self.qadr] = pos, quat, q
        qvel[:, 0:3] = np.einsum("nij,nj->ni", rot, self.bank.sample("v_b", ri, t))
        qvel[:, 3:6] = self.bank.sample("w_b", ri, t)
        qvel[:, self.dadr] = self.bank.sample("dq", ri, t)
        qpos[:, 2] += 0.01  # start just above the floor; the reference feet are on it
        self.sim.qpos[ids] = qpos
        self.sim.qvel[ids] = qvel
        self.sim.ctrl[np.ix_(ids, self.sim.idx.actuator_ids)] = q
        self.sim.batch.forward(ids)
        self.prev_action[ids] = 0.0
        self.odometry.reset(ids, pos, yaw_from_wxyz(quat))
        self.history.reset(ids, self._proprio(ids))
        self.next_push[ids] = self.t[ids] + self.rng.uniform(*self.cfg.push_interval_s, len(ids))
        self.prev_foot_xy[ids] = self.xpos[ids][:, self.foot_ids, :2]
        self.episode_return[ids] = 0.0
        self.episode_len[ids] = 0

    # ------------------------------------------------------------------ observation
    def _proprio(self, ids: np.ndarray | None = None) -> np.ndarray:
        """What the policy senses; with randomisation on, with the bridge's sensor noise (`G1Sim.state`). The state
        estimate is updated from the same sensed orientation."""
        tick = ids is None  # a control tick of every robot (not a reset's first update)
        ids = np.arange(self.n) if ids is None else ids
        qp, qv = self.sim.qpos[ids], self.sim.qvel[ids]
        quat, gyro, q, dq = qp[:, 3:7], qv[:, 3:6], qp[:, self.qadr], qv[:, self.dadr]
        if self.cfg.randomize:
            R, r, n = self.cfg.ranges, self.rng, quat.shape[0]
            q = q + r.normal(0.0, R.joint_pos_noise, q.shape)
            dq = dq + r.normal(0.0, R.joint_vel_noise, dq.shape)
            gyro = gyro + r.normal(0.0, R.gyro_noise, gyro.shape)
            if R.orientation_noise > 0:
                quat = quat_mul(quat, random_small_rotation(r, n, R.orientation_noise))
        # the soles relative to the pelvis in its frame, by forward kinematics of the sensed joints, as the robot
        # computes them (`tracker_node.controller`)
        feet_b = self.kinematics.points_in_base(q)
        acc = self.sensordata[ids][:, self.acc_adr:self.acc_adr + 3]
        if self.cfg.randomize:
            acc = acc + self.rng.normal(0.0, self.cfg.ranges.acc_noise, acc.shape)
        self.odometry.update(feet_b, quat, ids, acc=acc, gyro=gyro, q=q, dq=dq)
        if self.refit is not None and tick:
            v = (qp[:, 0:2] - self.prev_root_xy) / self.pcfg.control_dt
            self.refit.observe(self.odometry.window, heading_rotate(v, yaw_from_wxyz(quat), inverse=True))
        self.prev_root_xy[ids] = qp[:, 0:2]
        if self.recorder is not None:
            self.recorder.record(ids, time=self.t[ids], quat_wxyz=quat, gyro=gyro, q=q, dq=dq, acc=acc,
                                 root_pos=qp[:, 0:3], root_quat_wxyz=qp[:, 3:7])
        return proprio_frame(quat, gyro, q, dq, self.prev_action[ids], self.table.default_pose).astype(np.float32)

    def observe(self) -> np.ndarray:
        anchor = self.bank.anchor(self.ref_idx, self.t, self.odometry.xy, self.odometry.yaw) if self.pcfg.anchor \
            else None
        return assemble(self.history, self.bank.preview(self.ref_idx, self.t), self.pcfg, anchor)

    # ------------------------------------------------------------------ step
    def step(self, action: np.ndarray):
        """Returns obs, reward, done (terminated or truncated), truncated, info (reward terms means)."""
        cfg, dt = self.cfg, self.pcfg.control_dt
        action = np.clip(action, -10.0, 10.0)
        q_ref_next = self.bank.sample("q", self.ref_idx, self.t + dt)
        target = action_to_target(q_ref_next, action, self.pcfg)
        self.sim.step(target, self.latency_steps if cfg.randomize else None)
        self.t += dt
        self.episode_len += 1

        # pushes
        due = self.t >= self.next_push
        if due.any():
            ids = np.where(due)[0]
            ang = self.rng.uniform(0, 2 * np.pi, len(ids))
            mag = self.rng.uniform(0, cfg.push_velocity, len(ids))
            self.sim.qvel[ids, 0] += mag * np.cos(ang)
            self.sim.qvel[ids, 1] += mag * np.sin(ang)
            self.next_push[ids] = self.t[ids] + self.rng.uniform(*cfg.push_interval_s, len(ids))

        rew, terms, terminated = self._reward(action)
        self.prev_action = action
        self.history.push(self._proprio())
        self.episode_return += rew
        truncated = (self.t >= self.bank.durations[self.ref_idx] - 1e-6) | \
                    (self.t - self.t0 >= cfg.max_episode_s - 1e-6)
        truncated &= ~terminated
        done = terminated | truncated
        info = {"terms": terms, "terminated": terminated.copy(), "truncated": truncated.copy(),
                "episode_return": self.episode_return[done].copy(), "episode_len": self.episode_len[done].copy()}
        if terminated.any():
            for i in np.where(terminated)[0]:
                b = min(int(self.t[i] / cfg.bin_s), len(self.fail_counts[self.ref_idx[i]]) - 1)
                self.fail_counts[self.ref_idx[i]][b] += 1.0
        for i in np.where(done)[0]:  # each reference's failure rate over its ended episodes
            r = self.ref_idx[i]
            self.ref_failure[r] += cfg.failure_rate_step * (float(terminated[i]) - self.ref_failure[r])
        if done.any():
            self.reset(np.where(done)[0])
        return self.observe(), rew, done, truncated, info

    def _reward(self, action: np.ndarray):
        ri, t = self.ref_idx, self.t
        qp, qv = self.sim.qpos, self.sim.qvel
        q, dq = qp[:, self.qadr], qv[:, self.dadr]
        quat = qp[:, 3:7]
        rot = quat_to_matrix_wxyz(quat)
        q_ref, dq_ref = self.bank.sample("q", ri, t), self.bank.sample("dq", ri, t)
        pos_ref = self.bank.sample("root_pos", ri, t)
        quat_ref = xyzw_to_wxyz(self.bank.sample("root_quat", ri, t))
        quat_ref /= np.linalg.norm(quat_ref, axis=-1, keepdims=True)
        rp, rp_ref = rpy_from_wxyz(quat)[:, :2], rpy_from_wxyz(quat_ref)[:, :2]
        v_b = np.einsum("nji,nj->ni", rot, qv[:, 0:3])
        nu = np.concatenate([v_b, qv[:, 5:6]], -1)
        nu_ref = np.concatenate([self.bank.sample("v_b", ri, t), self.bank.sample("w_b", ri, t)[:, 2:3]], -1)
        # end effectors relative to the root, in the heading frame, so global drift is not penalised twice
        ee = self.xpos[:, self.ee_ids]
        ee_ref = self.bank.sample("ee", ri, t)[:, :4]
        yaw, yaw_ref = yaw_frame_wxyz(quat), yaw_frame_wxyz(quat_ref)
        ee_rel = np.einsum("nji,nkj->nki", yaw, ee - qp[:, None, 0:3])
        ee_ref_rel = np.einsum("nji,nkj->nki", yaw_ref, ee_ref - pos_ref[:, None])
        foot_xy = self.xpos[:, self.foot_ids, :2]
        foot_v = (foot_xy - self.prev_foot_xy) / self.pcfg.control_dt
        self.prev_foot_xy = foot_xy.copy()
        stance = self.bank.sample("contacts", ri, t) > 0.5
        lim = np.maximum(q - self.table.upper, 0) + np.maximum(self.table.lower - q, 0)

        sample = TrackingSample(
            q=q, q_ref=q_ref, dq=dq, dq_ref=dq_ref, root_z=qp[:, 2], root_z_ref=pos_ref[:, 2], roll_pitch=rp,
            roll_pitch_ref=rp_ref, nu=nu, nu_ref=nu_ref, ee_rel=ee_rel, ee_ref_rel=ee_ref_rel, foot_v=foot_v,
            stance=stance, limit_excess=lim, action=action, prev_action=self.prev_action,
            anchor_xy=qp[:, 0:2], anchor_xy_ref=pos_ref[:, :2], yaw=yaw_from_wxyz(quat), yaw_ref=yaw_from_wxyz(quat_ref))
        g, g_ref = gravity_in_base_wxyz(quat), gravity_in_base_wxyz(quat_ref)
        ee_world_dz = np.abs(ee[:, :, 2] - ee_ref[:, :, 2]).max(-1)
        terminated = (np.abs(qp[:, 2] - pos_ref[:, 2]) > self.cfg.root_height_error) | \
                     (ee_world_dz > self.cfg.ee_height_error) | \
                     (np.linalg.norm(g - g_ref, axis=-1) > self.cfg.tilt_error) | \
                     ~np.isfinite(qp).all(-1)
        if self.cfg.anchor_error > 0.0:  # the anchor_pos reward term's own error (squared horizontal distance)
            terminated |= ERRORS["anchor_pos"](sample) > self.cfg.anchor_error ** 2
        rew, terms = reward(sample, terminated, self.cfg.rewards)
        return rew, terms, terminated


def drive(env: TrackingEnv, policy, steps: int):
    """Step ``env`` for ``steps`` control ticks with ``policy``'s mean action (no exploration noise), yielding each
    tick's ``done`` (environments that ended are already reset): the loop of the tools that measure a trained policy
    in the training physics (`training.tracker.estimate_bias`, `velocity_estimator collect --physics training`)."""
    import torch

    obs = env.observe()
    for _ in range(steps):
        with torch.no_grad():
            obs, _, done, _, _ = env.step(policy.dist(torch.as_tensor(obs)).mean.numpy())
        yield done
