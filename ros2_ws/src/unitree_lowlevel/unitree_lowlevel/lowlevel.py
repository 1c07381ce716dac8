"""Unitree hg ``LowState`` / ``LowCmd`` <-> the robot table's joint order, in one place below the hardware bridge and
the simulated robot behind the same topics (messages by attribute: no rclpy here; ``unitree_lowlevel.cdr`` does the
same on serialized bytes, without building message objects).

Motor slot ``UNITREE_MOTOR_INDEX[name]`` of the 35 carries table joint ``name``; the six slots the G1 does not
use get ``mode 0`` and zeros in a command and are ignored in a state. ``LowState.reserve[0]`` is the simulated
robot's reset epoch (how many resets it served): a real G1 sends 0 there and is never reset, so a bridge in
front of a simulator can drop the states of a robot pose that a reset has replaced.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from g1_robot import JOINT_NAMES, UNITREE_MOTOR_INDEX

from unitree_lowlevel.crc import N_MOTORS, lowstate_crc, sign_lowcmd

@dataclass
class MotorCommand:
    """One command for the 29 joints (robot table order); ``enable`` False = motors off (zero torque)."""

    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    enable: bool = True


SLOTS = np.array([UNITREE_MOTOR_INDEX[n] for n in JOINT_NAMES], dtype=np.int64)  # table joint i -> motor slot
MODE_ENABLE = 1


@dataclass
class LowStateView:
    """One ``LowState`` in table order."""

    tick: int                 # the robot's millisecond counter
    epoch: int                # reserve[0]: the simulated robot's reset epoch (0 on a real robot)
    mode_machine: int
    q: np.ndarray
    dq: np.ndarray
    tau_est: np.ndarray
    quat_wxyz: np.ndarray
    gyro: np.ndarray
    acc: np.ndarray

    @property
    def t(self) -> float:
        return self.tick * 1e-3


def read_lowstate(msg) -> LowStateView:
    ms = msg.motor_state
    if len(ms) != N_MOTORS:
        raise ValueError(f"LowState has {len(ms)} motor states, expected {N_MOTORS}")
    q = np.array([ms[s].q for s in SLOTS], dtype=np.float64)
    dq = np.array([ms[s].dq for s in SLOTS], dtype=np.float64)
    tau = np.array([ms[s].tau_est for s in SLOTS], dtype=np.float64)
    i = msg.imu_state
    return LowStateView(int(msg.tick), int(msg.reserve[0]), int(msg.mode_machine), q, dq, tau,
                        np.asarray(i.quaternion, dtype=np.float64), np.asarray(i.gyroscope, dtype=np.float64),
                        np.asarray(i.accelerometer, dtype=np.float64))


def fill_lowstate(msg, tick: int, q, dq, tau_est, quat_wxyz, gyro, acc, rpy=(0.0, 0.0, 0.0), epoch: int = 0,
                  mode_machine: int = 5):
    """Write a state into a ``LowState`` (its 35 motor states exist already) and sign it as the robot does."""
    msg.tick = int(tick) & 0xFFFFFFFF
    msg.mode_pr, msg.mode_machine = 0, int(mode_machine)
    msg.reserve = [int(epoch) & 0xFFFFFFFF, 0, 0, 0]
    i = msg.imu_state
    i.quaternion = [float(v) for v in quat_wxyz]
    i.gyroscope = [float(v) for v in gyro]
    i.accelerometer = [float(v) for v in acc]
    i.rpy = [float(v) for v in rpy]
    for j, s in enumerate(SLOTS):
        m = msg.motor_state[s]
        m.mode = MODE_ENABLE
        m.q, m.dq, m.tau_est = float(q[j]), float(dq[j]), float(tau_est[j])
    msg.crc = lowstate_crc(msg)
    return msg


def fill_lowcmd(msg, cmd: MotorCommand, mode_machine: int):
    """Write a command into a ``LowCmd`` (35 motor commands exist already), echo ``mode_machine``, sign it."""
    msg.mode_pr, msg.mode_machine = 0, int(mode_machine) & 0xFF
    used = set(SLOTS.tolist())
    mode = MODE_ENABLE if cmd.enable else 0
    for j, s in enumerate(SLOTS):
        m = msg.motor_cmd[s]
        m.mode = mode
        m.q, m.dq, m.tau = float(cmd.q[j]), float(cmd.dq[j]), float(cmd.tau[j])
        m.kp, m.kd = float(cmd.kp[j]), float(cmd.kd[j])
    for s in range(N_MOTORS):
        if s not in used:
            m = msg.motor_cmd[s]
            m.mode, m.q, m.dq, m.tau, m.kp, m.kd = 0, 0.0, 0.0, 0.0, 0.0, 0.0
    return sign_lowcmd(msg)


def read_lowcmd(msg) -> MotorCommand:
    """A ``LowCmd`` in table order; a disabled motor (mode 0) gets zero gains and torque (no torque at all)."""
    mc = msg.motor_cmd
    if len(mc) != N_MOTORS:
        raise ValueError(f"LowCmd has {len(mc)} motor commands, expected {N_MOTORS}")
    on = np.array([mc[s].mode == MODE_ENABLE for s in SLOTS])
    get = lambda f: np.array([getattr(mc[s], f) for s in SLOTS], dtype=np.float64)  # noqa: E731
    q, dq, tau, kp, kd = (get(f) for f in ("q", "dq", "tau", "kp", "kd"))
    return MotorCommand(q, dq, np.where(on, tau, 0.0), np.where(on, kp, 0.0), np.where(on, kd, 0.0),
                        enable=bool(on.any()))
