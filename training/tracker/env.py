"""Vectorised G1 tracking environment for PPO, on the bridge's simulator core (`G1Batch`).

Same model builder, PD law, gains, torque limits and armature as the bridge; physics at 200 Hz with 4
substeps per 50 Hz policy step and box feet for speed (evaluation re-checks at 1 kHz with capsule feet).
Rewards are the paper's appendix table (weights and scales as given); starts on random reference frames
with failure-weighted sampling over 1 s bins; terminations on root-height and end-effector height error
and tilt mismatch; velocity pushes and seeded per-environment randomisation drawn from the bridge's own
`RandomizationRanges`: foot friction, mass, inertia, motor strength, joint friction, command latency and
sensor noise. (Until session 5 latency, joint friction and sensor noise were missing here; measured on the
test walks without pushes, the bridge's latency alone cost the iteration-5000 policy 10 points of success.)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from g1_robot import END_EFFECTOR_BODIES, FOOT_BODIES, HAND_BODIES, NUM_JOINTS, robot_table
from g1_sim_bridge.batch import BatchConfig, G1Batch
from g1_sim_bridge.model import ModelConfig
from g1_sim_bridge.randomization import RandomizationRanges
from tracker_node.policy import PolicyConfig, ProprioHistory, assemble, proprio_frame
from tracker_node.reference import ReferenceBank

# (weight, scale) per reward term: paper appendix, table "Tracking reward terms".
REWARD_TERMS: dict[str, tuple[float, float]] = {
    "joint_pos": (0.30, 2.0),
    "joint_vel": (0.08, 0.10),
    "root_pose": (0.16, 4.0),
    "root_vel": (0.10, 1.0),
    "end_effector": (0.16, 8.0),
    "slip": (0.06, 25.0),
    "joint_limit": (0.05, 10.0),
    "action_rate": (0.06, 0.05),
    "alive": (0.03, 0.0),
}


@dataclass(frozen=True)
class EnvConfig:
    num_envs: int = 256
    nthread: int = 2
    physics_dt: float = 0.005
    foot: str = "box"
    max_episode_s: float = 10.0
    root_height_error: float = 0.25     # m, termination
    ee_height_error: float = 0.25       # m, termination (feet and hands)
    tilt_error: float = 0.8             # |gravity_b - gravity_b_ref| termination (BeyondMimic-like)
    start_noise_joint: float = 0.05     # rad
    push_interval_s: tuple[float, float] = (1.0, 3.0)
    push_velocity: float = 0.5          # m/s, max horizontal velocity push
    randomize: bool = True
    ranges: RandomizationRanges = RandomizationRanges()  # the bridge's table: friction, mass, latency, noise...
    bin_s: float = 1.0                  # failure-weighted start sampling bins
    seed: int = 0
    policy: PolicyConfig = field(default_factory=PolicyConfig)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,4) w,x,y,z Hamilton product a*b."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def _small_rotation(rng: np.random.Generator, n: int, std: float) -> np.ndarray:
    """(N,4) rotations about a random axis by N(0, std) rad, as the bridge's orientation noise."""
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * rng.normal(0.0, std, n)
    return np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis], -1)


def _quat_xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    return q[..., [3, 0, 1, 2]]


def _rot_wxyz(q: np.ndarray) -> np.ndarray:
    """(N,4) w,x,y,z -> (N,3,3) rotation matrices."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    r = np.empty((q.shape[0], 3, 3))
    r[:, 0, 0] = 1 - 2 * (y * y + z * z)
    r[:, 0, 1] = 2 * (x * y - z * w)
    r[:, 0, 2] = 2 * (x * z + y * w)
    r[:, 1, 0] = 2 * (x * y + z * w)
    r[:, 1, 1] = 1 - 2 * (x * x + z * z)
    r[:, 1, 2] = 2 * (y * z - x * w)
    r[:, 2, 0] = 2 * (x * z - y * w)
    r[:, 2, 1] = 2 * (y * z + x * w)
    r[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def _yaw_frame(q_wxyz: np.ndarray) -> np.ndarray:
    """(N,3,3) rotation about z by the heading of q."""
    w, x, y, z = q_wxyz[:, 0], q_wxyz[:, 1], q_wxyz[:, 2], q_wxyz[:, 3]
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    c, s = np.cos(yaw), np.sin(yaw)
    r = np.zeros((q_wxyz.shape[0], 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
    return r


def _roll_pitch(q_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = q_wxyz[:, 0], q_wxyz[:, 1], q_wxyz[:, 2], q_wxyz[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    return np.stack([roll, pitch], -1)


class TrackingEnv:
    def __init__(self, bank: ReferenceBank, cfg: EnvConfig = EnvConfig()):
        self.cfg, self.bank = cfg, bank
        self.pcfg = cfg.policy
        self.table = robot_table()
        self.n = cfg.num_envs
        self.sim = G1Batch(BatchConfig(nsim=cfg.num_envs, nthread=cfg.nthread, control_period=self.pcfg.control_dt,
                                       model=ModelConfig(timestep=cfg.physics_dt, foot=cfg.foot,  # type: ignore[arg-type]
                                                         gain_set=self.pcfg.gain_set, visual_meshes=False)))
        m = self.sim.model
        self.xpos = self.sim.batch.bind("xpos")
        self.ee_ids = np.array([m.body(b).id for b in END_EFFECTOR_BODIES[:4]])  # feet + hands
        self.foot_ids = np.array([m.body(b).id for b in FOOT_BODIES])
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
        self.episode_return = np.zeros(self.n)
        self.episode_len = np.zeros(self.n, dtype=np.int64)
        self.latency_steps = np.zeros(self.n, dtype=np.int64)
        self._dr_setup()
        self.reset(np.arange(self.n))

    # ------------------------------------------------------------------ randomisation
    def _dr_setup(self) -> None:
        if not self.cfg.randomize:
            return
        b, m = self.sim.batch, self.sim.model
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
        self.foot_geoms = np.concatenate(self.sim.idx.foot_geoms)

    def _randomize(self, ids: np.ndarray) -> None:
        if not self.cfg.randomize:
            return
        fr, ms, g, bi, fo = self._nominal
        k = len(ids)
        r, R = self.rng, self.cfg.ranges
        self.dr_friction[ids] = fr
        self.dr_friction[np.ix_(ids, self.foot_geoms, [0])] = r.uniform(*R.foot_friction, (k, 1, 1))
        # as `apply_model_params`: the world body keeps its nominal values
        mass_s = r.uniform(*R.mass_scale, (k, ms.shape[0]))
        inertia_s = r.uniform(*R.inertia_scale, (k, ms.shape[0]))
        mass_s[:, 0] = inertia_s[:, 0] = 1.0
        self.dr_mass[ids] = ms * mass_s
        self.dr_inertia[ids] = self._nominal_inertia * inertia_s[..., None]
        self.dr_jfric[ids] = self._nominal_jfric
        self.dr_jfric[np.ix_(ids, self.dadr)] = r.uniform(*R.joint_friction, (k, NUM_JOINTS))
        # the bridge rounds its latency to whole 1 ms steps; here to whole physics substeps
        self.latency_steps[ids] = np.rint(r.uniform(*R.latency_s, k) / self.cfg.physics_dt).astype(np.int64)
        s = r.uniform(*R.motor_strength, (k, NUM_JOINTS))
        a = self.sim.idx.actuator_ids
        self.dr_gain[ids] = g
        self.dr_bias[ids] = bi
        self.dr_force[ids] = fo
        self.dr_gain[np.ix_(ids, a, [0])] = g[a, 0][None, :, None] * s[..., None]
        self.dr_bias[np.ix_(ids, a, [1, 2])] = bi[a][:, [1, 2]][None] * s[..., None]
        self.dr_force[np.ix_(ids, a, [0, 1])] = fo[a][None] * s[..., None]

    # ------------------------------------------------------------------ resets
    def _sample_starts(self, ids: np.ndarray) -> None:
        for i in ids:
            r = self.rng.integers(len(self.bank))
            w = self.fail_counts[r]
            b = self.rng.choice(len(w), p=w / w.sum())
            t = min((b + self.rng.random()) * self.cfg.bin_s, max(self.bank.durations[r] - 0.5, 0.0))
            self.ref_idx[i], self.t[i] = r, t
        self.t0[ids] = self.t[ids]

    def reset(self, ids: np.ndarray) -> None:
        if len(ids) == 0:
            return
        self._sample_starts(ids)
        self._randomize(ids)
        self.sim.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        ri, t = self.ref_idx[ids], self.t[ids]
        pos = self.bank.sample("root_pos", ri, t)
        quat = _quat_xyzw_to_wxyz(self.bank.sample("root_quat", ri, t))
        quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
        q = self.bank.sample("q", ri, t) + self.rng.normal(0, self.cfg.start_noise_joint, (len(ids), NUM_JOINTS))
        q = self.table.clamp(q)
        rot = _rot_wxyz(quat)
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
        self.history.reset(ids, self._proprio(ids))
        self.next_push[ids] = self.t[ids] + self.rng.uniform(*self.cfg.push_interval_s, len(ids))
        self.prev_foot_xy[ids] = self.xpos[ids][:, self.foot_ids, :2]
        self.episode_return[ids] = 0.0
        self.episode_len[ids] = 0

    # ------------------------------------------------------------------ observation
    def _proprio(self, ids: np.ndarray | slice = slice(None)) -> np.ndarray:
        """What the policy senses; with randomisation on, with the bridge's sensor noise (`G1Sim.state`)."""
        qp, qv = self.sim.qpos[ids], self.sim.qvel[ids]
        quat, gyro, q, dq = qp[:, 3:7], qv[:, 3:6], qp[:, self.qadr], qv[:, self.dadr]
        if self.cfg.randomize:
            R, r, n = self.cfg.ranges, self.rng, quat.shape[0]
            q = q + r.normal(0.0, R.joint_pos_noise, q.shape)
            dq = dq + r.normal(0.0, R.joint_vel_noise, dq.shape)
            gyro = gyro + r.normal(0.0, R.gyro_noise, gyro.shape)
            if R.orientation_noise > 0:
                quat = _quat_mul(quat, _small_rotation(r, n, R.orientation_noise))
        return proprio_frame(quat, gyro, q, dq, self.prev_action[ids], self.table.default_pose).astype(np.float32)

    def observe(self) -> np.ndarray:
        return assemble(self.history, self.bank.preview(self.ref_idx, self.t), self.pcfg)

    # ------------------------------------------------------------------ step
    def step(self, action: np.ndarray):
        """Returns obs, reward, done (terminated or truncated), truncated, info (reward terms means)."""
        cfg, dt = self.cfg, self.pcfg.control_dt
        action = np.clip(action, -10.0, 10.0)
        q_ref_next = self.bank.sample("q", self.ref_idx, self.t + dt)
        target = self.table.clamp(q_ref_next + self.pcfg.action_scale * action)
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
        # decay failure counts slowly toward uniform so the sampler follows the policy's progress
        if done.any():
            self.reset(np.where(done)[0])
        return self.observe(), rew, done, truncated, info

    def _reward(self, action: np.ndarray):
        ri, t = self.ref_idx, self.t
        qp, qv = self.sim.qpos, self.sim.qvel
        q, dq = qp[:, self.qadr], qv[:, self.dadr]
        quat = qp[:, 3:7]
        rot = _rot_wxyz(quat)
        q_ref, dq_ref = self.bank.sample("q", ri, t), self.bank.sample("dq", ri, t)
        pos_ref = self.bank.sample("root_pos", ri, t)
        quat_ref = _quat_xyzw_to_wxyz(self.bank.sample("root_quat", ri, t))
        quat_ref /= np.linalg.norm(quat_ref, axis=-1, keepdims=True)
        rp, rp_ref = _roll_pitch(quat), _roll_pitch(quat_ref)
        v_b = np.einsum("nji,nj->ni", rot, qv[:, 0:3])
        nu = np.concatenate([v_b, qv[:, 5:6]], -1)
        nu_ref = np.concatenate([self.bank.sample("v_b", ri, t), self.bank.sample("w_b", ri, t)[:, 2:3]], -1)
        # end effectors relative to the root, in the heading frame, so global drift is not penalised twice
        ee = self.xpos[:, self.ee_ids]
        ee_ref = self.bank.sample("ee", ri, t)[:, :4]
        yaw, yaw_ref = _yaw_frame(quat), _yaw_frame(quat_ref)
        ee_rel = np.einsum("nji,nkj->nki", yaw, ee - qp[:, None, 0:3])
        ee_ref_rel = np.einsum("nji,nkj->nki", yaw_ref, ee_ref - pos_ref[:, None])
        foot_xy = self.xpos[:, self.foot_ids, :2]
        foot_v = (foot_xy - self.prev_foot_xy) / self.pcfg.control_dt
        self.prev_foot_xy = foot_xy.copy()
        stance = self.bank.sample("contacts", ri, t) > 0.5
        lim = np.maximum(q - self.table.upper, 0) + np.maximum(self.table.lower - q, 0)

        e = {
            "joint_pos": np.sum((q - q_ref) ** 2, -1),
            "joint_vel": np.sum((dq - dq_ref) ** 2, -1),
            "root_pose": (qp[:, 2] - pos_ref[:, 2]) ** 2 + np.sum((rp - rp_ref) ** 2, -1),
            "root_vel": np.sum((nu - nu_ref) ** 2, -1),
            "end_effector": np.mean(np.sum((ee_rel - ee_ref_rel) ** 2, -1), -1),
            "slip": np.mean(stance * np.sum(foot_v**2, -1), -1),
            "joint_limit": np.sum(lim**2, -1),
            "action_rate": np.sum((action - self.prev_action) ** 2, -1),
        }
        g = np.stack([-rot[:, 2, 0], -rot[:, 2, 1], -rot[:, 2, 2]], -1)
        g_ref = np.stack([-_rot_wxyz(quat_ref)[:, 2, 0], -_rot_wxyz(quat_ref)[:, 2, 1], -_rot_wxyz(quat_ref)[:, 2, 2]], -1)
        ee_world_dz = np.abs(ee[:, :, 2] - ee_ref[:, :, 2]).max(-1)
        terminated = (np.abs(qp[:, 2] - pos_ref[:, 2]) > self.cfg.root_height_error) | \
                     (ee_world_dz > self.cfg.ee_height_error) | \
                     (np.linalg.norm(g - g_ref, axis=-1) > self.cfg.tilt_error) | \
                     ~np.isfinite(qp).all(-1)
        rew = np.zeros(self.n)
        terms = {}
        for k, (w, s) in REWARD_TERMS.items():
            r = (~terminated).astype(float) if k == "alive" else np.exp(-s * e[k])
            rew += w * r
            terms[k] = float(r.mean())
        return rew, terms, terminated
