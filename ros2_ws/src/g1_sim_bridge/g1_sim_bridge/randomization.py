"""Seeded domain randomisation of the G1 model (mass, inertia, friction, joint friction, motor strength,
latency, sensor noise).

Ranges follow what G1 trackers train with (BeyondMimic/mjlab: friction 0.3-1.6, gains +-10 %, latency
0-20 ms). A draw is a plain dataclass so that a trial can record exactly what the robot was.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np


@dataclass(frozen=True)
class RandomizationRanges:
    mass_scale: tuple[float, float] = (0.9, 1.1)          # per body
    inertia_scale: tuple[float, float] = (0.9, 1.1)       # per body
    foot_friction: tuple[float, float] = (0.3, 1.6)       # sliding friction of the feet
    joint_friction: tuple[float, float] = (0.0, 0.3)      # Nm, dry friction per joint
    motor_strength: tuple[float, float] = (0.9, 1.1)      # scales kp, kd and the effort limit per joint
    latency_s: tuple[float, float] = (0.0, 0.02)          # command latency
    joint_pos_noise: float = 0.01    # rad, std
    joint_vel_noise: float = 0.15    # rad/s, std
    gyro_noise: float = 0.05         # rad/s, std
    acc_noise: float = 0.1           # m/s^2, std
    orientation_noise: float = 0.01  # rad, std of a small random rotation


@dataclass
class RandomizationSample:
    """One draw; `nominal()` is the un-randomised robot."""

    seed: int
    mass_scale: np.ndarray = field(default_factory=lambda: np.ones(0))
    inertia_scale: np.ndarray = field(default_factory=lambda: np.ones(0))
    foot_friction: float = 0.6
    joint_friction: np.ndarray = field(default_factory=lambda: np.zeros(0))
    motor_strength: np.ndarray = field(default_factory=lambda: np.ones(0))
    latency_s: float = 0.0
    joint_pos_noise: float = 0.0
    joint_vel_noise: float = 0.0
    gyro_noise: float = 0.0
    acc_noise: float = 0.0
    orientation_noise: float = 0.0

    def as_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(self).items()}


def sample(ranges: RandomizationRanges, seed: int, nbody: int, njoint: int) -> RandomizationSample:
    rng = np.random.default_rng(seed)
    u = lambda r, n=None: rng.uniform(r[0], r[1], n)  # noqa: E731
    return RandomizationSample(
        seed=seed,
        mass_scale=u(ranges.mass_scale, nbody),
        inertia_scale=u(ranges.inertia_scale, nbody),
        foot_friction=float(u(ranges.foot_friction)),
        joint_friction=u(ranges.joint_friction, njoint),
        motor_strength=u(ranges.motor_strength, njoint),
        latency_s=float(u(ranges.latency_s)),
        joint_pos_noise=ranges.joint_pos_noise,
        joint_vel_noise=ranges.joint_vel_noise,
        gyro_noise=ranges.gyro_noise,
        acc_noise=ranges.acc_noise,
        orientation_noise=ranges.orientation_noise,
    )


@dataclass
class NominalParams:
    """The model's un-randomised parameters, kept so that draws never compound."""

    body_mass: np.ndarray
    body_inertia: np.ndarray
    geom_friction: np.ndarray
    dof_frictionloss: np.ndarray

    @staticmethod
    def of(model: mujoco.MjModel) -> "NominalParams":
        return NominalParams(model.body_mass.copy(), model.body_inertia.copy(), model.geom_friction.copy(),
                             model.dof_frictionloss.copy())

    def restore(self, model: mujoco.MjModel) -> None:
        model.body_mass[:] = self.body_mass
        model.body_inertia[:] = self.body_inertia
        model.geom_friction[:] = self.geom_friction
        model.dof_frictionloss[:] = self.dof_frictionloss


def apply_model_params(model: mujoco.MjModel, nominal: NominalParams, s: RandomizationSample,
                       dof_adr: np.ndarray, foot_geoms: np.ndarray) -> None:
    """Write a draw's physical parameters into `model` (motor strength and latency live in the sim)."""
    nominal.restore(model)
    if s.mass_scale.size:
        model.body_mass[1:] = nominal.body_mass[1:] * s.mass_scale[1:]
        model.body_inertia[1:] = nominal.body_inertia[1:] * s.inertia_scale[1:, None]
    model.geom_friction[foot_geoms, 0] = s.foot_friction
    if s.joint_friction.size:
        model.dof_frictionloss[dof_adr] = s.joint_friction
