"""The reference-preview tracking policy, its observation layout and its checkpoint contract.

Observation (paper section 4.1), assembled identically by the training environment and the node:
- proprioception per frame: gravity in the base frame (3), base angular velocity (3), joint positions
  relative to the default pose (29), joint velocities (29), previous action (29) -> 93, for the current
  frame and `history - 1` past control steps (newest first);
- preview: 10 instants over the next 1 s, each root height, roll, pitch, root-frame linear velocity,
  yaw rate and the 29 joint references (36 per instant), compressed by a small temporal encoder;
- anchor (``PolicyConfig.anchor``): for now and the 10 preview instants, the reference pelvis' (x, y) from the
  robot's estimated pelvis, in the robot's heading frame, and the heading difference (33 values,
  ``ReferenceBank.anchor``), so that the policy sees when it falls behind or turns away. The robot's position comes
  from the state estimate a G1 can run (``tracker_node.estimator``), in training as in deployment.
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
from tracker_node.reference import (ANCHOR_FEATURES, ANCHOR_INSTANTS, PREVIEW_FEATURES, PREVIEW_HORIZON_S,
                                    PREVIEW_INSTANTS)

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
    anchor: bool = False                  # the anchor observation (path and heading error, path ahead)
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
    def anchor_dim(self) -> int:
        return ANCHOR_FEATURES * ANCHOR_INSTANTS if self.anchor else 0

    @property
    def obs_dim(self) -> int:
        return self.proprio_dim + self.preview_dim + self.anchor_dim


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
        self.actor = _mlp([cfg.proprio_dim + cfg.preview_latent + cfg.anchor_dim, *cfg.hidden])
        self.mu = nn.Linear(cfg.hidden[-1], NUM_JOINTS)
        nn.init.zeros_(self.mu.bias)
        self.mu.weight.data.mul_(0.01)
        self.log_std = nn.Parameter(torch.full((NUM_JOINTS,), math.log(0.5)))  # std 0.5 x action scale
        self.critic = nn.Sequential(_mlp([cfg.obs_dim, *cfg.critic_hidden]), nn.Linear(cfg.critic_hidden[-1], 1))

    def _split(self, obs_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        a, b = self.cfg.proprio_dim, self.cfg.proprio_dim + self.cfg.preview_dim
        return obs_n[:, :a], obs_n[:, a:b], obs_n[:, b:]

    def actor_mean(self, obs: torch.Tensor) -> torch.Tensor:
        obs_n = self.norm(obs)
        p, v, a = self._split(obs_n)
        return self.mu(self.actor(torch.cat([p, self.actor_preview(v), a], dim=-1)))

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(self.norm(obs)).squeeze(-1)

    def dist(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.actor_mean(obs), self.log_std.exp().expand(obs.shape[0], -1))

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action for deployment (batch of observations)."""
        return self.actor_mean(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    def frozen_actor(self):
        """The deterministic actor traced and frozen for deployment, obs (N, obs_dim) -> actions (N, 29): the same
        network and weights with torch's per-module Python dispatch taken out (measured at batch 1 on one core:
        ~280 us against ~430 us per call). The policy must not change afterwards (its normaliser is folded in)."""
        policy = self.eval()

        class _Actor(nn.Module):
            def __init__(self):
                super().__init__()
                self.policy = policy

            def forward(self, x):
                return self.policy.actor_mean(x)

        with torch.inference_mode():
            example = torch.zeros(1, self.cfg.obs_dim)
            traced = torch.jit.freeze(torch.jit.trace(_Actor().eval(), (example,), check_trace=False))

        def act(obs: np.ndarray) -> np.ndarray:
            with torch.inference_mode():
                return traced(torch.as_tensor(obs, dtype=torch.float32)).numpy()
        return act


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


def assemble(history: ProprioHistory, preview: np.ndarray, cfg: PolicyConfig,
             anchor: np.ndarray | None = None) -> np.ndarray:
    """The observation: proprioceptive history, preview and (``cfg.anchor``) the anchor block (N, 11, 3)."""
    pv = preview if cfg.use_preview else preview[:, :1]
    parts = [history.flat(), pv.reshape(pv.shape[0], -1)]
    if cfg.anchor:
        if anchor is None:
            raise ValueError("this policy observes the anchor (path) error: pass the anchor block")
        parts.append(anchor.reshape(anchor.shape[0], -1))
    return np.concatenate(parts, axis=-1).astype(np.float32)


def grow_state_dict(policy: TrackerPolicy, old: dict) -> list[str]:
    """Warm start ``policy`` from the weights ``old`` of a policy with fewer inputs (the anchor block added): every
    tensor of equal shape is copied; an input layer with more columns gets the old columns and zeros for the new
    ones (so the warm-started policy acts exactly as the old one until it learns to use them); the normaliser's new
    dimensions keep mean 0 / variance 1 (``init_new_norm_dims`` sets them from data). Returns the grown keys."""
    sd = policy.state_dict()
    grown = []
    for k, v in old.items():
        if k not in sd:
            raise KeyError(f"warm start: {k} is not in the new policy")
        new = sd[k]
        if new.shape == v.shape:
            sd[k] = v.clone()
        elif v.ndim == 2 and new.ndim == 2 and new.shape[0] == v.shape[0] and new.shape[1] > v.shape[1]:
            sd[k] = torch.zeros_like(new)
            sd[k][:, :v.shape[1]] = v
            grown.append(k)
        elif v.ndim == 1 and new.ndim == 1 and new.shape[0] > v.shape[0] and k.startswith("norm."):
            sd[k] = new.clone()
            sd[k][:v.shape[0]] = v
            grown.append(k)
        else:
            raise ValueError(f"warm start: {k} has shape {tuple(v.shape)}, the new policy {tuple(new.shape)}")
    policy.load_state_dict(sd)
    return grown


def warm_start(policy: TrackerPolicy, state_dict: dict, observe) -> int | None:
    """Load ``state_dict`` into ``policy``, growing its inputs where the policy observes more (``grow_state_dict``);
    when it grew, the new inputs' normalisation comes from ``observe()`` (a batch of observations). Returns the old
    input width when the inputs grew, else None."""
    grown = grow_state_dict(policy, state_dict)
    if not grown:
        return None
    old_dim = int(state_dict["norm.mean"].shape[0])
    init_new_norm_dims(policy, observe(), old_dim)
    return old_dim


@torch.no_grad()
def init_new_norm_dims(policy: TrackerPolicy, obs: np.ndarray, first: int) -> None:
    """Set the normaliser's dimensions ``first:`` from a batch of observations (the grown inputs' statistics; the
    running count is shared by all dimensions and too large by then for them to adapt by themselves)."""
    x = torch.as_tensor(obs, dtype=torch.float32)[:, first:]
    policy.norm.mean[first:] = x.mean(0)
    policy.norm.var[first:] = x.var(0, unbiased=False).clamp_min(1e-4)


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
    if abs(float(c.control_dt) - CONTROL_PERIOD_S) > 1e-9:
        raise ContractError(f"{path}: trained at a control period of {1e3 * c.control_dt:g} ms, the robot table's is "
                            f"{1e3 * CONTROL_PERIOD_S:g} ms")
    policy = TrackerPolicy(cfg)
    policy.load_state_dict(blob["state_dict"])
    policy.eval()
    return policy, c
