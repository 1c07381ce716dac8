"""The tracking reward as small named terms with their weights in one dataclass (as mjlab's task configs).

Each term is ``weight * exp(-scale * error)`` with the error a function of one `TrackingSample` (what the
robot did and what the reference asked for at the same instant, batched over environments); ``alive`` pays
``weight`` while not terminated. Weights and scales are the paper's appendix table "Tracking reward terms"
(weights sum to 1). ``RewardWeights.anchored()`` adds BeyondMimic's global anchor terms (pelvis position and heading
against the reference's, in the world) for a policy that observes the anchor error, the paper's terms scaled so
that the weights still sum to 1.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Term:
    weight: float
    scale: float


@dataclass(frozen=True)
class RewardWeights:
    joint_pos: Term = Term(0.30, 2.0)
    joint_vel: Term = Term(0.08, 0.10)
    root_pose: Term = Term(0.16, 4.0)
    root_vel: Term = Term(0.10, 1.0)
    end_effector: Term = Term(0.16, 8.0)
    slip: Term = Term(0.06, 25.0)
    joint_limit: Term = Term(0.05, 10.0)
    action_rate: Term = Term(0.06, 0.05)
    alive: Term = Term(0.03, 0.0)
    anchor_pos: Term = Term(0.0, 4.0)       # horizontal pelvis position error (m^2): std 0.5 m
    anchor_heading: Term = Term(0.0, 4.0)   # pelvis heading error (rad^2): std 0.5 rad

    @staticmethod
    def anchored(pos: float = 0.12, heading: float = 0.08, pos_scale: float | None = None,
                 heading_scale: float | None = None) -> "RewardWeights":
        """The paper's terms scaled by 1 - pos - heading, plus the anchor terms with these weights (and kernel
        scales: the defaults' std 0.5 m / 0.5 rad unless given)."""
        base = RewardWeights()
        k = 1.0 - pos - heading
        scaled = {f.name: Term(getattr(base, f.name).weight * k, getattr(base, f.name).scale) for f in fields(base)}
        scaled["anchor_pos"] = Term(pos, base.anchor_pos.scale if pos_scale is None else pos_scale)
        scaled["anchor_heading"] = Term(heading, base.anchor_heading.scale if heading_scale is None else heading_scale)
        return RewardWeights(**scaled)

    def items(self) -> list[tuple[str, Term]]:
        return [(f.name, getattr(self, f.name)) for f in fields(self)]


@dataclass
class TrackingSample:
    """Robot and reference at one instant, (N, ...) over environments; frames as named."""

    q: np.ndarray; q_ref: np.ndarray                # (N,29) joint positions
    dq: np.ndarray; dq_ref: np.ndarray              # (N,29) joint velocities
    root_z: np.ndarray; root_z_ref: np.ndarray      # (N,) pelvis height
    roll_pitch: np.ndarray; roll_pitch_ref: np.ndarray  # (N,2)
    nu: np.ndarray; nu_ref: np.ndarray              # (N,4) root-frame linear velocity and yaw rate
    ee_rel: np.ndarray; ee_ref_rel: np.ndarray      # (N,K,3) end effectors from the root, heading frame
    foot_v: np.ndarray                              # (N,2,2) horizontal foot velocities
    stance: np.ndarray                              # (N,2) reference stance mask
    limit_excess: np.ndarray                        # (N,29) rad beyond the joint limits
    action: np.ndarray; prev_action: np.ndarray     # (N,29)
    anchor_xy: np.ndarray; anchor_xy_ref: np.ndarray  # (N,2) pelvis position in the world (true, not estimated)
    yaw: np.ndarray; yaw_ref: np.ndarray            # (N,) pelvis heading


def joint_pos(s: TrackingSample) -> np.ndarray:
    return np.sum((s.q - s.q_ref) ** 2, -1)


def joint_vel(s: TrackingSample) -> np.ndarray:
    return np.sum((s.dq - s.dq_ref) ** 2, -1)


def root_pose(s: TrackingSample) -> np.ndarray:
    return (s.root_z - s.root_z_ref) ** 2 + np.sum((s.roll_pitch - s.roll_pitch_ref) ** 2, -1)


def root_vel(s: TrackingSample) -> np.ndarray:
    return np.sum((s.nu - s.nu_ref) ** 2, -1)


def end_effector(s: TrackingSample) -> np.ndarray:
    return np.mean(np.sum((s.ee_rel - s.ee_ref_rel) ** 2, -1), -1)


def slip(s: TrackingSample) -> np.ndarray:
    """Horizontal speed of the feet the reference has in stance."""
    return np.mean(s.stance * np.sum(s.foot_v ** 2, -1), -1)


def joint_limit(s: TrackingSample) -> np.ndarray:
    return np.sum(s.limit_excess ** 2, -1)


def action_rate(s: TrackingSample) -> np.ndarray:
    return np.sum((s.action - s.prev_action) ** 2, -1)


def anchor_pos(s: TrackingSample) -> np.ndarray:
    return np.sum((s.anchor_xy - s.anchor_xy_ref) ** 2, -1)


def anchor_heading(s: TrackingSample) -> np.ndarray:
    return np.angle(np.exp(1j * (s.yaw - s.yaw_ref))) ** 2


ERRORS: dict[str, Callable[[TrackingSample], np.ndarray]] = {
    f.__name__: f for f in (joint_pos, joint_vel, root_pose, root_vel, end_effector, slip, joint_limit, action_rate,
                            anchor_pos, anchor_heading)
}


def reward(s: TrackingSample, terminated: np.ndarray, weights: RewardWeights = RewardWeights()
           ) -> tuple[np.ndarray, dict[str, float]]:
    """Total reward (N,) and each term's mean (for the curves)."""
    total = np.zeros(terminated.shape[0])
    terms = {}
    for name, t in weights.items():
        if t.weight == 0.0:
            continue
        r = (~terminated).astype(float) if name == "alive" else np.exp(-t.scale * ERRORS[name](s))
        total += t.weight * r
        terms[name] = float(r.mean())
    return total, terms
