"""The simulated G1: one robot, 1 kHz PD toward the latest joint targets, resets, pushes, domain
randomisation, and fall / blow-up detection.

This is the simulator the ROS bridge serves and that tracker training and evaluation step; it imports no
ROS. Quaternions here are MuJoCo's (w, x, y, z); the node converts to ROS's (x, y, z, w) at the boundary.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from enum import IntEnum

import mujoco
import numpy as np

from g1_robot import CONTROL_PERIOD_S, JOINT_NAMES, NUM_JOINTS, robot_table
from g1_robot.model import ModelConfig, ModelIndex, build_model
from styleg1_common.geometry import tilt_wxyz
from g1_sim_bridge.randomization import (
    NominalParams, RandomizationRanges, RandomizationSample, apply_model_params, sample,
)


class SimStatus(IntEnum):
    """Mirrors style_msgs/RobotState STATUS_* constants."""

    OK = 0
    STALE_HOLD = 1
    FALLEN = 2
    DIVERGED = 3


class InvalidTargets(ValueError):
    """Joint targets the sim refuses (wrong length, NaN, unknown names); the previous targets stay."""


class InvalidPose(ValueError):
    """A reset pose the sim refuses; the state is left as it was."""


@dataclass(frozen=True)
class SimConfig:
    model: ModelConfig = ModelConfig()
    control_period: float = CONTROL_PERIOD_S  # s, the tracker's period (50 Hz)
    stale_periods: int = 3           # no targets for longer than this many periods -> hold with damping
    hold_kd_scale: float = 3.0       # damping multiplier while holding
    fall_height: float = 0.35        # m, pelvis below this -> fallen
    fall_tilt_deg: float = 60.0      # pelvis z axis further than this from vertical -> fallen
    max_joint_speed: float = 100.0   # rad/s; faster is a numerical blow-up
    reset_joint_tolerance: float = 0.02  # rad a reset pose may exceed a limit by (then clamped)
    health_check_every: int = 5      # physics steps between fall / blow-up checks when stepping one at a time


@dataclass
class JointTargetsCmd:
    """A validated command in table order."""

    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    sequence: int = 0
    tau: np.ndarray | None = None  # N m feed-forward per joint (a motor driver's tau; None = 0)


@dataclass
class StateSnapshot:
    """Proprioception as a robot's sensors give it (noise applied when randomisation is on)."""

    sim_time: float
    sim_step: int
    status: SimStatus
    status_text: str
    last_target_sequence: int
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    joint_effort: np.ndarray
    imu_quat_wxyz: np.ndarray
    imu_gyro: np.ndarray
    imu_acc: np.ndarray


@dataclass
class GroundTruth:
    """Simulator truth for evaluation only (the tracker must not see it)."""

    sim_time: float
    base_pos: np.ndarray
    base_quat_wxyz: np.ndarray
    base_lin_vel_world: np.ndarray
    base_ang_vel_world: np.ndarray
    foot_contact: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=bool))
    foot_force: np.ndarray = field(default_factory=lambda: np.zeros(2))
    base_rot: np.ndarray = field(default_factory=lambda: np.eye(3))  # pelvis -> world

    @property
    def twist_body(self) -> tuple[np.ndarray, np.ndarray]:
        """(linear, angular) velocity of the pelvis in its own frame (nav_msgs/Odometry's twist convention)."""
        return self.base_rot.T @ self.base_lin_vel_world, self.base_rot.T @ self.base_ang_vel_world


class G1Sim:
    def __init__(self, cfg: SimConfig = SimConfig(), ranges: RandomizationRanges = RandomizationRanges()):
        self.cfg = cfg
        self.ranges = ranges
        self.table = robot_table()
        self.model = build_model(cfg.model)
        self.data = mujoco.MjData(self.model)
        self.idx = ModelIndex.of(self.model)
        self.dt = self.model.opt.timestep
        self.steps_per_control = max(1, round(cfg.control_period / self.dt))
        self._stale_steps = cfg.stale_periods * self.steps_per_control
        self._nominal = NominalParams.of(self.model)
        self._foot_geoms = np.concatenate(self.idx.foot_geoms)
        self._default_kp, self._default_kd = self.table.gains(cfg.model.gain_set)
        self.randomization = RandomizationSample(seed=-1)  # nominal
        self._strength = np.ones(NUM_JOINTS)
        self._latency_steps = 0
        self._noise_rng = np.random.default_rng(0)
        self._pending: deque[tuple[int, JointTargetsCmd]] = deque()
        self._push_until = -1
        self._push_body = -1
        self.status = SimStatus.OK
        self.status_text = "ok"
        self.events: list[str] = []          # human-readable log of status changes since the last drain
        self.reset_default()

    # ------------------------------------------------------------------ resets
    def reset_default(self) -> None:
        self.reset(np.array([0.0, 0.0, 0.8]), np.array([1.0, 0.0, 0.0, 0.0]), self.table.default_pose,
                   place_on_ground=True)

    def reset(self, root_pos, root_quat_wxyz, joint_pos, joint_vel=None, root_lin_vel=None,
              root_ang_vel=None, place_on_ground: bool = False, joint_names: list[str] | None = None) -> None:
        """Put the robot in a pose; InvalidPose (state untouched) if the pose is not one the G1 can take."""
        root_pos = self._vec(root_pos, 3, "root position", InvalidPose)
        quat = self._vec(root_quat_wxyz, 4, "root orientation", InvalidPose)
        qn = float(np.linalg.norm(quat))
        if qn < 1e-6:
            raise InvalidPose("root orientation quaternion has zero norm")
        quat = quat / qn
        q = self._joint_vector(joint_pos, joint_names, "joint positions", InvalidPose)
        tol = self.cfg.reset_joint_tolerance
        bad = np.where((q < self.table.lower - tol) | (q > self.table.upper + tol))[0]
        if bad.size:
            j = bad[0]
            raise InvalidPose(
                f"joint {JOINT_NAMES[j]} = {q[j]:.3f} rad is outside its limits "
                f"[{self.table.lower[j]:.3f}, {self.table.upper[j]:.3f}] ({bad.size} joint(s) out of range)")
        q = self.table.clamp(q)
        if not (-0.5 <= root_pos[2] <= 3.0):
            raise InvalidPose(f"root height {root_pos[2]:.3f} m is outside [-0.5, 3.0] m")
        dq = np.zeros(NUM_JOINTS) if joint_vel is None else self._joint_vector(
            joint_vel, joint_names, "joint velocities", InvalidPose)
        v = np.zeros(3) if root_lin_vel is None else self._vec(root_lin_vel, 3, "root linear velocity", InvalidPose)
        w = np.zeros(3) if root_ang_vel is None else self._vec(root_ang_vel, 3, "root angular velocity", InvalidPose)

        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[0:3] = root_pos
        d.qpos[3:7] = quat
        d.qpos[self.idx.qpos_adr] = q
        d.qvel[0:3] = v
        d.qvel[3:6] = w
        d.qvel[self.idx.dof_adr] = dq
        mujoco.mj_forward(m, d)
        if place_on_ground:
            d.qpos[2] -= self.lowest_foot_point()
            mujoco.mj_forward(m, d)
        self._pending.clear()
        self._push_until = -1
        d.xfrc_applied[:] = 0.0
        self._cmd = JointTargetsCmd(q.copy(), np.zeros(NUM_JOINTS), self._default_kp.copy(), self._default_kd.copy())
        self._apply(self._cmd)
        self._last_cmd_step = 0
        self._step = 0
        self._badqacc = int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
        self._set_status(SimStatus.OK, "ok")

    def lowest_foot_point(self) -> float:
        """World z (m) of the lowest point of the foot collision geoms in the current pose."""
        m, d = self.model, self.data
        low = math.inf
        for g in self._foot_geoms:
            pos, mat, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                axis = mat[:, 2] * size[1]
                low = min(low, pos[2] - abs(axis[2]) - size[0])
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                low = min(low, pos[2] - float(np.abs(mat[2, :]) @ size))
            else:
                low = min(low, pos[2] - m.geom_rbound[g])
        return low

    # ------------------------------------------------------------------ commands
    def set_targets(self, positions, velocities=None, kp=None, kd=None, joint_names: list[str] | None = None,
                    sequence: int = 0, tau=None) -> None:
        """Queue joint targets (applied after the randomised latency). InvalidTargets leaves the old ones."""
        names = list(joint_names) if joint_names else None
        if names is not None and len(names) != len(set(names)):
            raise InvalidTargets("duplicate joint names in targets")
        q = self._partial(positions, names, self._cmd.q, "positions")
        dq = self._partial(velocities, names, np.zeros(NUM_JOINTS), "velocities")
        kp_ = self._partial(kp, names, self._default_kp, "kp")
        kd_ = self._partial(kd, names, self._default_kd, "kd")
        if (kp_ < 0).any() or (kd_ < 0).any():
            raise InvalidTargets("negative PD gains")
        tau_ = None if tau is None or len(tau) == 0 else self._partial(tau, names, np.zeros(NUM_JOINTS), "tau")
        cmd = JointTargetsCmd(self.table.clamp(q), dq, kp_, kd_, int(sequence), tau_)
        self._last_cmd_step = self._step
        if self.status == SimStatus.STALE_HOLD:
            self._set_status(SimStatus.OK, "targets resumed")
        if self._latency_steps == 0:
            self._apply(cmd)
        else:
            self._pending.append((self._step + self._latency_steps, cmd))

    def _partial(self, values, names, base: np.ndarray, what: str) -> np.ndarray:
        if values is None or len(values) == 0:
            return base.copy()
        v = np.asarray(values, dtype=np.float64).ravel()
        if not np.all(np.isfinite(v)):
            raise InvalidTargets(f"target {what} contain NaN or Inf")
        if names is None:
            if v.size != NUM_JOINTS:
                raise InvalidTargets(f"target {what} have {v.size} entries, expected {NUM_JOINTS} "
                                     f"(or give joint_names)")
            return v.copy()
        if v.size != len(names):
            raise InvalidTargets(f"target {what} have {v.size} entries for {len(names)} joint names")
        try:
            ix = self.table.index_of(names)
        except KeyError as e:
            raise InvalidTargets(str(e.args[0])) from None
        out = base.copy()
        out[ix] = v
        return out

    def _apply(self, cmd: JointTargetsCmd) -> None:
        """Write a command into the actuators: ctrl folds the velocity feed-forward into the setpoint."""
        m, ids, s = self.model, self.idx.actuator_ids, self._strength
        kp, kd = cmd.kp * s, cmd.kd * s
        m.actuator_gainprm[ids, 0] = kp
        m.actuator_biasprm[ids, 1] = -kp
        m.actuator_biasprm[ids, 2] = -kd
        lim = self.table.effort_limit * s
        m.actuator_forcerange[ids, 0] = -lim
        m.actuator_forcerange[ids, 1] = lim
        safe_kp = np.where(kp > 1e-9, kp, 1.0)
        self.data.ctrl[ids] = cmd.q + np.where(kp > 1e-9, kd * cmd.dq / safe_kp, 0.0)
        # feed-forward torque beside the PD actuator, within what the motor can give beyond it (effort limit)
        self.data.qfrc_applied[self.idx.dof_adr] = 0.0 if cmd.tau is None else np.clip(cmd.tau * s, -lim, lim)
        self._applied_seq = cmd.sequence
        self._applied = cmd

    def _hold(self) -> None:
        hold = JointTargetsCmd(self._cmd_safe_pose(), np.zeros(NUM_JOINTS), self._default_kp.copy(),
                               self._default_kd * self.cfg.hold_kd_scale, self._applied.sequence)
        self._apply(hold)

    def _cmd_safe_pose(self) -> np.ndarray:
        return self.table.clamp(self._applied.q)

    # ------------------------------------------------------------------ disturbances
    def push(self, force, torque=(0.0, 0.0, 0.0), duration: float = 0.1, body: str = "") -> None:
        """Apply a world-frame wrench to a body for `duration` seconds."""
        f = self._vec(force, 3, "push force", ValueError)
        t = self._vec(torque, 3, "push torque", ValueError)
        if not (0.0 < duration <= 1.0):
            raise ValueError(f"push duration {duration} s must be in (0, 1]")
        name = body or "pelvis"
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise ValueError(f"unknown body {name!r}")
        if np.linalg.norm(f) > 2000 or np.linalg.norm(t) > 500:
            raise ValueError("push wrench too large (|f| <= 2000 N, |tau| <= 500 Nm)")
        self.data.xfrc_applied[:] = 0.0
        self.data.xfrc_applied[bid, :3] = f
        self.data.xfrc_applied[bid, 3:] = t
        self._push_body = bid
        self._push_until = self._step + max(1, round(duration / self.dt))

    def push_velocity(self, dv_world) -> None:
        """Add a velocity impulse to the base (the pushes tracker training uses)."""
        self.data.qvel[0:3] += self._vec(dv_world, 3, "velocity push", ValueError)

    def randomize(self, seed: int) -> RandomizationSample:
        s = sample(self.ranges, seed, self.model.nbody, NUM_JOINTS)
        self.set_randomization(s)
        return s

    def set_randomization(self, s: RandomizationSample) -> None:
        apply_model_params(self.model, self._nominal, s, self.idx.dof_adr, self._foot_geoms)
        self._strength = s.motor_strength.copy() if s.motor_strength.size else np.ones(NUM_JOINTS)
        self._latency_steps = int(round(s.latency_s / self.dt))
        self._noise_rng = np.random.default_rng(s.seed + 1 if s.seed >= 0 else 0)
        self.randomization = s
        self._apply(self._applied)

    def clear_randomization(self) -> None:
        self.set_randomization(RandomizationSample(seed=-1))

    # ------------------------------------------------------------------ stepping
    @property
    def sim_time(self) -> float:
        return float(self.data.time)

    @property
    def step_count(self) -> int:
        return self._step

    def step(self, n: int = 1) -> SimStatus:
        """Advance n physics steps (1 ms each in the bridge), handling latency, pushes and stale targets.

        Runs MuJoCo in chunks between events so that a 20 ms control period costs one call, not twenty.
        """
        remaining = int(n)
        while remaining > 0:
            k = remaining
            if self._pending:
                k = min(k, max(1, self._pending[0][0] - self._step))
            if self._push_until > self._step:
                k = min(k, self._push_until - self._step)
            if self.status != SimStatus.STALE_HOLD:
                k = min(k, max(1, self._last_cmd_step + self._stale_steps + 1 - self._step))
            mujoco.mj_step(self.model, self.data, nstep=k)
            self._step += k
            remaining -= k
            while self._pending and self._pending[0][0] <= self._step:
                self._apply(self._pending.popleft()[1])
            if self._push_until >= 0 and self._step >= self._push_until:
                self.data.xfrc_applied[:] = 0.0
                self._push_until = -1
            if (k > 1 or self._step % self.cfg.health_check_every == 0) and self._check_health():
                break
            if (self.status == SimStatus.OK and self._step - self._last_cmd_step > self._stale_steps):
                self._set_status(SimStatus.STALE_HOLD,
                                 f"no joint targets for {(self._step - self._last_cmd_step) * self.dt * 1e3:.0f} ms "
                                 f"(> {self.cfg.stale_periods} periods): holding the last pose with damping")
                self._hold()
        return self.status

    def advance(self, seconds: float) -> SimStatus:
        return self.step(max(1, round(seconds / self.dt)))

    def _check_health(self) -> bool:
        """Detect blow-ups (then reset to the default pose and report) and falls; True if diverged."""
        d = self.data
        bad = int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
        diverged = bad != self._badqacc or not np.isfinite(d.qpos).all() or not np.isfinite(d.qvel).all() \
            or float(np.abs(d.qvel[6:]).max()) > self.cfg.max_joint_speed
        if diverged:
            t = self.sim_time
            self.reset_default()
            self._set_status(SimStatus.DIVERGED, f"numerical blow-up at t={t:.3f} s; simulator reset to the default pose")
            return True
        if self.status in (SimStatus.OK, SimStatus.STALE_HOLD):
            z = float(d.qpos[2])
            tilt = math.degrees(float(tilt_wxyz(d.qpos[3:7])))
            if z < self.cfg.fall_height or tilt > self.cfg.fall_tilt_deg:
                self._set_status(SimStatus.FALLEN, f"fall at t={self.sim_time:.3f} s: pelvis height {z:.2f} m, tilt {tilt:.0f} deg")
        return False

    def _set_status(self, status: SimStatus, text: str) -> None:
        if status != self.status or text != self.status_text:
            self.events.append(f"{status.name}: {text}")
        self.status, self.status_text = status, text

    def drain_events(self) -> list[str]:
        ev, self.events = self.events, []
        return ev

    # ------------------------------------------------------------------ readout
    def state(self) -> StateSnapshot:
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)  # sensors and efforts of the current state, not one substep behind
        q = d.qpos[self.idx.qpos_adr].copy()
        dq = d.qvel[self.idx.dof_adr].copy()
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self.idx.imu_site])
        gyro = d.sensordata[self.idx.gyro_adr:self.idx.gyro_adr + 3].copy()
        acc = d.sensordata[self.idx.acc_adr:self.idx.acc_adr + 3].copy()
        s, rng = self.randomization, self._noise_rng
        if s.seed >= 0:
            q += rng.normal(0.0, s.joint_pos_noise, NUM_JOINTS)
            dq += rng.normal(0.0, s.joint_vel_noise, NUM_JOINTS)
            gyro += rng.normal(0.0, s.gyro_noise, 3)
            acc += rng.normal(0.0, s.acc_noise, 3)
            if s.orientation_noise > 0:
                dquat = np.empty(4)
                mujoco.mju_axisAngle2Quat(dquat, rng.normal(size=3) / math.sqrt(3), rng.normal(0, s.orientation_noise))
                out = np.empty(4)
                mujoco.mju_mulQuat(out, quat, dquat)
                quat = out
        return StateSnapshot(
            sim_time=self.sim_time, sim_step=self._step, status=self.status, status_text=self.status_text,
            last_target_sequence=self._applied_seq, joint_pos=q, joint_vel=dq,
            joint_effort=d.actuator_force[self.idx.actuator_ids].copy(), imu_quat_wxyz=quat, imu_gyro=gyro,
            imu_acc=acc,
        )

    def ground_truth(self) -> GroundTruth:
        m, d = self.model, self.data
        contact = np.zeros(2, dtype=bool)
        force = np.zeros(2)
        wrench = np.zeros(6)
        left, right = set(self.idx.foot_geoms[0].tolist()), set(self.idx.foot_geoms[1].tolist())
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if self.idx.floor_geom not in (g1, g2):
                continue
            other = g2 if g1 == self.idx.floor_geom else g1
            side = 0 if other in left else 1 if other in right else -1
            if side < 0:
                continue
            mujoco.mj_contactForce(m, d, i, wrench)
            contact[side] = True
            force[side] += abs(wrench[0])
        rot = d.xmat[self.idx.root_body].reshape(3, 3).copy()
        return GroundTruth(
            sim_time=self.sim_time, base_pos=d.qpos[0:3].copy(), base_quat_wxyz=d.qpos[3:7].copy(),
            base_lin_vel_world=d.qvel[0:3].copy(),
            # the free joint's angular velocity is in the body frame; report it in the world frame
            base_ang_vel_world=rot @ d.qvel[3:6],
            foot_contact=contact, foot_force=force, base_rot=rot,
        )

    # ------------------------------------------------------------------ validation helpers
    @staticmethod
    def _vec(v, n: int, what: str, exc: type[Exception]) -> np.ndarray:
        a = np.asarray(v, dtype=np.float64).ravel()
        if a.size != n:
            raise exc(f"{what} has {a.size} values, expected {n}")
        if not np.isfinite(a).all():
            raise exc(f"{what} contains NaN or Inf")
        return a

    def _joint_vector(self, v, names, what: str, exc: type[Exception]) -> np.ndarray:
        a = np.asarray(v, dtype=np.float64).ravel()
        if not np.isfinite(a).all():
            raise exc(f"{what} contain NaN or Inf")
        if names:
            if a.size != len(names):
                raise exc(f"{what}: {a.size} values for {len(names)} joint names")
            try:
                ix = self.table.index_of(list(names))
            except KeyError as e:
                raise exc(str(e.args[0])) from None
            out = self.table.default_pose.copy() if "position" in what else np.zeros(NUM_JOINTS)
            out[ix] = a
            return out
        if a.size != NUM_JOINTS:
            raise exc(f"{what} have {a.size} values, expected {NUM_JOINTS}")
        return a
