"""The reference-preview tracking policy, its observation layout and its checkpoint contract.

Observation (paper section 4.1), assembled identically by the training environment and the node:
- proprioception per frame: gravity in the base frame (3), base angular velocity (3), joint positions
  relative to the default pose (29), joint velocities (29), previous action (29) -> 93, for the current
  frame and `history - 1` past control steps (newest first);
- preview: 10 instants over the next 1 s, each root height, roll, pitch, root-frame linear velocity,
  yaw rate and the 29 joint references (36 per instant), compressed by a small temporal encoder.
Action: 29 residuals; joint-position target = reference joints at t + dt + action_scale * action.

The checkpoint carries joint names, gains, action scale, default pose and this layout, and `load_policy`
checks them against the robot table so that a joint-order or gain mismatch cannot pass silently.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from g1_robot import ACTION_SCALE_RAD, CONTROL_PERIOD_S, JOINT_NAMES, NUM_JOINTS, robot_table
from styleg1_common.geometry import gravity_in_base_wxyz
from tracker_node.reference import PREVIEW_FEATURES, PREVIEW_HORIZON_S, PREVIEW_INSTANTS

PROPRIO_FEATURES = 3 + 3 + 3 * NUM_JOINTS


@dataclass(frozen=True)
class PolicyConfig:
    history: int = 3                      # proprioceptive frames (current + past)
    preview_instants: int = PREVIEW_INSTANTS
    preview_horizon_s: float = PREVIEW_HORIZON_S
    preview_latent: int = 64
    hidden: tuple[int, ...] = (256, 128)
    critic_hidden: tuple[int, ...] = (256, 128)
    use_preview: bool = True              # False: the "no preview" ablation (current reference frame only)
    gain_set: str = "stiff"
    action_scale: float = ACTION_SCALE_RAD  # rad per unit action, residual around the reference
    control_dt: float = CONTROL_PERIOD_S

    @property
    def proprio_dim(self) -> int:
        return PROPRIO_FEATURES * self.history

    @property
    def preview_dim(self) -> int:
        return PREVIEW_FEATURES * (self.preview_instants if self.use_preview else 1)

    @property
    def obs_dim(self) -> int:
        return self.proprio_dim + self.preview_dim


def _mlp(sizes: list[int], act=nn.ELU) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), act()]
    return nn.Sequential(*layers)


class RunningNorm(nn.Module):
    """Observation normalisation with running statistics; frozen (not updated) in eval mode."""

    def __init__(self, dim: int, clip: float = 10.0):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(1e-4))
        self.clip = clip

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        self.update_from_moments(x.mean(0), x.var(0, unbiased=False), x.shape[0])

    @torch.no_grad()
    def update_from_moments(self, b_mean: torch.Tensor, b_var: torch.Tensor, n) -> None:
        """Merge a batch given by its mean, variance and size (several ranks' batches, all-reduced, merge
        exactly as their concatenation would)."""
        delta = b_mean - self.mean
        tot = self.count + n
        self.mean += delta * n / tot
        self.var = (self.var * self.count + b_var * n + delta**2 * self.count * n / tot) / tot
        self.count = tot

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / torch.sqrt(self.var + 1e-8)).clamp(-self.clip, self.clip)


class PreviewEncoder(nn.Module):
    """Temporal conv over the preview instants -> one latent vector."""

    def __init__(self, cfg: PolicyConfig):
        super().__init__()
        self.cfg = cfg
        n = cfg.preview_instants if cfg.use_preview else 1
        self.conv = nn.Sequential(nn.Conv1d(PREVIEW_FEATURES, 64, kernel_size=3, padding=1), nn.ELU(),
                                  nn.Conv1d(64, 64, kernel_size=3, padding=1, stride=2), nn.ELU())
        self.out = nn.Sequential(nn.Linear(64 * ((n + 1) // 2), cfg.preview_latent), nn.ELU())

    def forward(self, preview_flat: torch.Tensor) -> torch.Tensor:
        n = self.cfg.preview_instants if self.cfg.use_preview else 1
        x = preview_flat.view(-1, n, PREVIEW_FEATURES).transpose(1, 2)
        return self.out(self.conv(x).flatten(1))


class TrackerPolicy(nn.Module):
    def __init__(self, cfg: PolicyConfig = PolicyConfig()):
        super().__init__()
        self.cfg = cfg
        self.norm = RunningNorm(cfg.obs_dim)
        self.actor_preview = PreviewEncoder(cfg)
        self.actor = _mlp([cfg.proprio_dim + cfg.preview_latent, *cfg.hidden])
        self.mu = nn.Linear(cfg.hidden[-1], NUM_JOINTS)
        nn.init.zeros_(self.mu.bias)
        self.mu.weight.data.mul_(0.01)
        self.log_std = nn.Parameter(torch.full((NUM_JOINTS,), math.log(0.5)))  # std 0.5 x action scale
        self.critic = nn.Sequential(_mlp([cfg.obs_dim, *cfg.critic_hidden]), nn.Linear(cfg.critic_hidden[-1], 1))

    def _split(self, obs_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return obs_n[:, :self.cfg.proprio_dim], obs_n[:, self.cfg.proprio_dim:]

    def actor_mean(self, obs: torch.Tensor) -> torch.Tensor:
        obs_n = self.norm(obs)
        p, v = self._split(obs_n)
        return self.mu(self.actor(torch.cat([p, self.actor_preview(v)], dim=-1)))

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(self.norm(obs)).squeeze(-1)

    def dist(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.actor_mean(obs), self.log_std.exp().expand(obs.shape[0], -1))

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action for deployment (batch of observations)."""
        return self.actor_mean(torch.as_tensor(obs, dtype=torch.float32)).numpy()


def action_to_target(q_ref_next: np.ndarray, action: np.ndarray | None, cfg: "PolicyConfig") -> np.ndarray:
    """The one action -> joint-target rule (node and training env): the reference's joints one control
    period ahead plus the scaled residual, clamped to the joint limits. ``action`` None: PD playback."""
    target = q_ref_next if action is None else q_ref_next + cfg.action_scale * action
    return robot_table().clamp(target)


# ---------------------------------------------------------------------------------------------------
# Observation assembly (numpy, batched over environments). One implementation for env and node.
# ---------------------------------------------------------------------------------------------------
def proprio_frame(quat_wxyz: np.ndarray, ang_vel_b: np.ndarray, q: np.ndarray, dq: np.ndarray,
                  prev_action: np.ndarray, default_pose: np.ndarray) -> np.ndarray:
    return np.concatenate([gravity_in_base_wxyz(quat_wxyz), ang_vel_b, q - default_pose, dq * 0.1, prev_action], axis=-1)


class ProprioHistory:
    """Fixed-length history of proprioceptive frames for N environments (newest first)."""

    def __init__(self, n: int, history: int):
        self.buf = np.zeros((n, history, PROPRIO_FEATURES), dtype=np.float32)

    def reset(self, ids: np.ndarray, frame: np.ndarray) -> None:
        self.buf[ids] = frame[:, None, :]

    def push(self, frame: np.ndarray) -> None:
        self.buf[:, 1:] = self.buf[:, :-1]
        self.buf[:, 0] = frame

    def flat(self) -> np.ndarray:
        return self.buf.reshape(self.buf.shape[0], -1)


def assemble(history: ProprioHistory, preview: np.ndarray, cfg: PolicyConfig) -> np.ndarray:
    pv = preview if cfg.use_preview else preview[:, :1]
    return np.concatenate([history.flat(), pv.reshape(pv.shape[0], -1)], axis=-1).astype(np.float32)


# ---------------------------------------------------------------------------------------------------
# Checkpoint contract.
# ---------------------------------------------------------------------------------------------------
@dataclass
class Contract:
    joint_names: list[str]
    kp: list[float]
    kd: list[float]
    default_pose: list[float]
    action_scale: float
    control_dt: float
    policy: dict
    extra: dict = field(default_factory=dict)

    @staticmethod
    def for_config(cfg: PolicyConfig) -> "Contract":
        t = robot_table()
        kp, kd = t.gains(cfg.gain_set)
        return Contract(list(JOINT_NAMES), kp.tolist(), kd.tolist(), t.default_pose.tolist(), cfg.action_scale,
                        cfg.control_dt, {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()})


def save_policy(path: Path, policy: TrackerPolicy, extra: dict | None = None) -> None:
    c = Contract.for_config(policy.cfg)
    c.extra = extra or {}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": policy.state_dict(), "contract": asdict(c)}, path)


class ContractError(ValueError):
    pass


def load_policy(path: Path) -> tuple[TrackerPolicy, Contract]:
    blob = torch.load(path, map_location="cpu", weights_only=True)
    c = Contract(**blob["contract"])
    if list(c.joint_names) != list(JOINT_NAMES):
        raise ContractError(f"{path}: joint order differs from the robot table")
    pcfg = dict(c.policy)
    pcfg["hidden"] = tuple(pcfg["hidden"])
    pcfg["critic_hidden"] = tuple(pcfg["critic_hidden"])
    cfg = PolicyConfig(**pcfg)
    t = robot_table()
    kp, kd = t.gains(cfg.gain_set)
    if not (np.allclose(c.kp, kp) and np.allclose(c.kd, kd)):
        raise ContractError(f"{path}: PD gains differ from the robot table's '{cfg.gain_set}' set")
    if not np.allclose(c.default_pose, t.default_pose):
        raise ContractError(f"{path}: default pose differs from the robot table")
    policy = TrackerPolicy(cfg)
    policy.load_state_dict(blob["state_dict"])
    policy.eval()
    return policy, c
