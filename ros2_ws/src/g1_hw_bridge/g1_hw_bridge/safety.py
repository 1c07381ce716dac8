"""The hardware bridge's safety state machine, without ROS: what each ``lowcmd`` may contain, and when to stop.

Phases follow Unitree's deployment practice (zero torque -> damping -> a timed interpolation to the default pose
-> hold -> policy) with the guards those scripts leave out:

* the bridge starts in DAMPING (kp 0, kd ``damping_kd``): a restarted bridge never resumes a policy;
* phase changes are requested (a service in the node) and only along the allowed edges; anything may go to
  DAMPING, and every fault does: ``lowstate`` older than ``stale_s`` (3 control periods), tilt beyond
  ``max_tilt_rad``, an estimated joint torque beyond the motor's effort limit, a non-finite value anywhere in the
  state, or a policy target that is non-finite or outside the joint limits (such a target is never sent);
* every command is clamped: positions to the joint limits, gains to [0, ``max_kp``] / [0, ``max_kd``], the
  feed-forward torque to the effort limit;
* the policy's targets must keep coming: older than ``policy_timeout_s`` -> HOLD at the last pose it commanded
  (never a jump back to the default pose).

Joint order is the robot table's (``g1_robot.JOINT_NAMES``), which is Unitree's motor order 0-28; the node maps it
through ``g1_robot.UNITREE_MOTOR_INDEX`` into the 35 ``motor_cmd`` slots.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from g1_robot import CONTROL_PERIOD_S, NUM_JOINTS, robot_table
from styleg1_common.geometry import tilt_wxyz
from unitree_lowlevel.lowlevel import MotorCommand  # noqa: F401  (what command() returns)


class Phase(IntEnum):
    ZERO_TORQUE = 0
    DAMPING = 1
    STAND_UP = 2
    HOLD = 3
    POLICY = 4


# requested transitions the machine accepts (DAMPING is always accepted; STAND_UP -> HOLD happens by itself)
ALLOWED = {Phase.ZERO_TORQUE: {Phase.DAMPING}, Phase.DAMPING: {Phase.ZERO_TORQUE, Phase.STAND_UP},
           Phase.STAND_UP: set(), Phase.HOLD: {Phase.POLICY, Phase.STAND_UP}, Phase.POLICY: {Phase.HOLD}}


@dataclass(frozen=True)
class SafetyConfig:
    stale_s: float = 3 * CONTROL_PERIOD_S  # lowstate older than this (s) -> DAMPING: 3 control periods
    max_tilt_rad: float = 0.8        # pelvis z axis this far from vertical -> DAMPING
    torque_margin: float = 1.0       # |tau_est| beyond margin x effort limit -> DAMPING
    damping_kd: float = 8.0
    stand_up_s: float = 3.0          # interpolation time to the default pose
    gain_set: str = "stiff"          # gains of stand-up and hold
    max_kp: float = 500.0
    max_kd: float = 20.0
    policy_timeout_s: float = 0.1    # no policy target for this long -> HOLD


@dataclass
class SafetyStateMachine:
    cfg: SafetyConfig = field(default_factory=SafetyConfig)

    def __post_init__(self) -> None:
        self.table = robot_table()
        self.kp_hold, self.kd_hold = self.table.gains(self.cfg.gain_set)
        self.phase = Phase.DAMPING
        self.reason = "started (a bridge starts in damping)"
        self.faults: list[tuple[float, str]] = []
        self.state_t: float | None = None
        self.q = np.zeros(NUM_JOINTS)
        self.dq = np.zeros(NUM_JOINTS)
        self._stand_from: tuple[float, np.ndarray] | None = None
        self.hold_pose = self.table.default_pose.copy()  # what HOLD holds: the default pose, or where a
        # simulator placed the robot (``placed``)
        self._targets: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_policy_q: np.ndarray | None = None
        self._policy_since = 0.0

    # ------------------------------------------------------------------ inputs
    def request(self, phase: Phase, t: float) -> tuple[bool, str]:
        """A phase change asked for by the operator (service); (accepted, message)."""
        phase = Phase(phase)
        if phase == Phase.DAMPING or phase in ALLOWED[self.phase]:
            if phase == Phase.STAND_UP and self.state_t is None:
                return False, "refused: no lowstate received yet"
            self._enter(phase, t, "requested")
            return True, f"{phase.name}"
        return False, f"refused: {self.phase.name} -> {phase.name} is not allowed (from {self.phase.name}: " \
                      f"{sorted(p.name for p in ALLOWED[self.phase] | {Phase.DAMPING})})"

    def on_state(self, t: float, q, dq, tau_est, quat_wxyz) -> None:
        """A lowstate (robot table order); faults -> DAMPING."""
        q, dq, tau = (np.asarray(v, dtype=np.float64) for v in (q, dq, tau_est))
        quat = np.asarray(quat_wxyz, dtype=np.float64)
        self.state_t = t
        if not (np.isfinite(q).all() and np.isfinite(dq).all() and np.isfinite(tau).all() and np.isfinite(quat).all()):
            self.fault(t, "non-finite value in lowstate")
            return
        self.q, self.dq = q, dq
        tilt = float(tilt_wxyz(quat / max(np.linalg.norm(quat), 1e-9)))
        if tilt > self.cfg.max_tilt_rad:
            self.fault(t, f"tilt {np.degrees(tilt):.0f} deg beyond {np.degrees(self.cfg.max_tilt_rad):.0f} deg")
            return
        over = np.abs(tau) > self.cfg.torque_margin * self.table.effort_limit
        if over.any():
            j = int(np.argmax(np.abs(tau) / self.table.effort_limit))
            self.fault(t, f"estimated torque {tau[j]:.0f} Nm beyond the effort limit of joint {j}")

    def on_targets(self, t: float, q, kp=None, kd=None) -> bool:
        """A policy target (``/g1/joint_targets``); a non-finite or out-of-limit one is refused (-> DAMPING)."""
        q = np.asarray(q, dtype=np.float64)
        kp = self.kp_hold if kp is None or len(kp) == 0 else np.asarray(kp, dtype=np.float64)
        kd = self.kd_hold if kd is None or len(kd) == 0 else np.asarray(kd, dtype=np.float64)
        if q.shape != (NUM_JOINTS,) or not (np.isfinite(q).all() and np.isfinite(kp).all() and np.isfinite(kd).all()):
            self.fault(t, "non-finite or malformed policy target")
            return False
        out = (q < self.table.lower - 1e-6) | (q > self.table.upper + 1e-6)
        if out.any():
            self.fault(t, f"policy target outside the joint limits (joints {np.flatnonzero(out).tolist()[:5]})")
            return False
        self._targets = (t, q, kp, kd)
        self._last_policy_q = q
        return True

    def placed(self, t: float, q, policy: bool = False) -> None:
        """A simulator put the robot standing in the pose ``q`` (a reset, which no real robot has): HOLD that
        pose, or go straight on to POLICY when ``policy`` (the sim-to-sim path, where the trial that asked for
        the reset commands the robot from its first state on, as on the direct simulated bridge)."""
        q = np.asarray(q, dtype=np.float64)
        self.q = q.copy()
        self.hold_pose = self.table.clamp(q)
        self.state_t = t
        self._enter(Phase.HOLD, t, "placed by the simulator")
        if policy:
            self._enter(Phase.POLICY, t, "placed by the simulator, policy requested with the reset")

    def fault(self, t: float, why: str) -> None:
        """Damp on a fault; a fault that persists (a robot lying tilted) is recorded once, not at every state."""
        if self.phase in (Phase.DAMPING, Phase.ZERO_TORQUE) and self.faults and \
                self.faults[-1][1].split()[0] == why.split()[0]:
            return  # the same kind of fault again (the tilt of a robot lying there, the next stale period)
        self.faults.append((t, why))
        if self.phase != Phase.ZERO_TORQUE:
            self._enter(Phase.DAMPING, t, f"fault: {why}")

    # ------------------------------------------------------------------ output
    def command(self, t: float) -> MotorCommand:
        """The command to send at time ``t`` (also checks the lowstate's age)."""
        if self.state_t is not None and self.phase != Phase.DAMPING and \
                t - self.state_t > self.cfg.stale_s + 1e-9:
            self.fault(t, f"lowstate stale for {1e3 * (t - self.state_t):.1f} ms")
        z = np.zeros(NUM_JOINTS)
        if self.phase == Phase.ZERO_TORQUE:
            return MotorCommand(self.q.copy(), z, z.copy(), z.copy(), z.copy(), enable=False)
        if self.phase == Phase.DAMPING:
            return MotorCommand(self.table.clamp(self.q), z, z.copy(), z.copy(), np.full(NUM_JOINTS, self.cfg.damping_kd))
        if self.phase == Phase.STAND_UP:
            t0, q0 = self._stand_from
            a = min(1.0, max(0.0, (t - t0) / self.cfg.stand_up_s))
            s = a * a * (3 - 2 * a)  # smoothstep: zero velocity at both ends
            if a >= 1.0:
                self.hold_pose = self.table.default_pose.copy()
                self._enter(Phase.HOLD, t, "stand-up done")
            return self._pd(q0 + s * (self.table.default_pose - q0), self.kp_hold, self.kd_hold)
        if self.phase == Phase.POLICY:
            # the policy has policy_timeout_s from the switch for its first target (held meanwhile), and as long
            # between any two
            last = self._targets[0] if self._targets is not None else self._policy_since
            if t - last > self.cfg.policy_timeout_s:
                self._enter(Phase.HOLD, t, "policy silent")
            elif self._targets is not None:
                _, q, kp, kd = self._targets
                return self._pd(q, kp, kd)
        return self._pd(self.hold_pose, self.kp_hold, self.kd_hold)

    def _pd(self, q, kp, kd) -> MotorCommand:
        z = np.zeros(NUM_JOINTS)
        return MotorCommand(self.table.clamp(np.asarray(q, dtype=np.float64)), z, z.copy(),
                            np.clip(kp, 0.0, self.cfg.max_kp), np.clip(kd, 0.0, self.cfg.max_kd))

    def _enter(self, phase: Phase, t: float, why: str) -> None:
        if phase == Phase.STAND_UP:
            self._stand_from = (t, self.table.clamp(self.q.copy()))
        if phase == Phase.POLICY:
            self._targets = None  # only targets that arrive from now on
            self._policy_since = t
        if phase == Phase.HOLD and self.phase == Phase.POLICY:
            # the policy went silent or was stopped: hold the last pose it commanded, not a jump to the default
            self.hold_pose = self.table.clamp(self._last_policy_q if self._last_policy_q is not None else self.q)
        self.phase, self.reason = phase, why
