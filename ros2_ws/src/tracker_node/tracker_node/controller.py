"""The tracker's control law and safety rules, without ROS: one call per robot state.

The node feeds it each /g1/state; it returns the joint targets to send and what happened. Keeping this
out of the node lets offline evaluation run the very same controller against the simulator core.
Safety (SPEC section 8): targets clamped to joint limits; a NaN anywhere -> hold; a fall or divergence
reported by the robot -> stop; stale state is detected by the node (wall clock) and handled with `hold()`.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np

from g1_robot import NUM_JOINTS, robot_table
from g1_robot.reference import G1Reference
from styleg1_common.geometry import yaw_from_wxyz
from tracker_node.estimator import FootKinematics, LegOdometry, VelocityModel
from tracker_node.policy import (PolicyConfig, ProprioHistory, TrackerPolicy, action_to_target, assemble, load_policy,
                                 proprio_frame)
from tracker_node.reference import PREVIEW_HORIZON_S, ReferenceBank

# the reference fields the control law reads (preview, tracking error, targets): a splice may not change them in
# the frames already committed
TRACKED_FIELDS = ("root_position", "root_orientation", "joint_positions", "joint_velocities", "root_linear_velocity_b",
                  "root_angular_velocity_b")



# RobotState statuses that end a trial (style_msgs/RobotState STATUS_*): the robot fell, the simulation blew up, or
# the hardware bridge's safety machine is damping the motors after a fault
STOP_REASONS = {2: "fall", 3: "diverged", 4: "safety stop"}

class Mode(IntEnum):
    """Mirrors style_msgs/TrackingStatus MODE_*."""

    IDLE = 0
    TRACKING = 1
    HOLD = 2
    STOPPED = 3


@dataclass
class Command:
    positions: np.ndarray
    kp: np.ndarray
    kd: np.ndarray


@dataclass
class StepResult:
    command: Command | None
    mode: Mode
    done: bool
    success: bool
    reason: str
    frame: int
    progress: float
    tracking_error: float


def load_velocity_estimator(estimator: str | Path) -> VelocityModel | None:
    """"learned": the deployed velocity model; "kinematic": none (leg odometry alone); else a model's path."""
    if str(estimator) == "kinematic":
        return None
    if str(estimator) == "learned":
        from styleg1_common.paths import deployed_velocity_estimator

        return VelocityModel.from_checkpoint(deployed_velocity_estimator())
    return VelocityModel.from_checkpoint(Path(estimator))


def normalised_joint_error(q: np.ndarray, q_ref: np.ndarray) -> float:
    """Mean over joints of |q - q_ref| / joint range (0 = perfect, 1 = a full range off)."""
    t = robot_table()
    return float(np.mean(np.abs(q - q_ref) / (t.upper - t.lower)))


class TrackingController:
    """Runs one reference: policy (or plain PD playback when no policy is given) plus safety rules."""

    HOLD_KD_SCALE = 3.0

    def __init__(self, policy: TrackerPolicy | None, cfg: PolicyConfig | None = None,
                 velocity: VelocityModel | None = None):
        self.policy = policy
        self.cfg = policy.cfg if policy is not None else (cfg or PolicyConfig())
        self._act = policy.frozen_actor() if policy is not None else None
        self.table = robot_table()
        self.kp, self.kd = self.table.gains(self.cfg.gain_set)
        self.bank: ReferenceBank | None = None
        self.last_target: np.ndarray | None = None
        self.last_q: np.ndarray | None = None
        self.mode = Mode.IDLE
        # the robot's own pose estimate (leg odometry + IMU heading, with the learned slip correction when
        # ``velocity`` is given): the anchor observation's source, published by the node as nav_msgs/Odometry
        self.kinematics = FootKinematics()
        self.odometry = LegOdometry(1, control_dt=self.cfg.control_dt, velocity=velocity)
        # diagnosis only: False feeds an anchor-observing policy a zero path error (it then believes it is on the path)
        self.observe_anchor = True
        # an external pose source (motion capture, external odometry): a callable giving the pelvis (x, y) and yaw in
        # the trial's frame, which then replaces the leg-odometry estimate (None: the estimate)
        self.external_pose = None

    @staticmethod
    def from_checkpoint(path: Path | None, estimator: str | Path = "learned") -> "TrackingController":
        """The policy at ``path`` (None or missing: PD playback) with the state estimate ``estimator``:
        "learned" (the deployed velocity model, ``styleg1_common.paths.DEPLOYED_VELOCITY_ESTIMATOR``), "kinematic"
        (leg odometry alone) or the path of a velocity model."""
        velocity = load_velocity_estimator(estimator)
        if path is None or not Path(path).is_file():
            return TrackingController(None, velocity=velocity)
        policy, _ = load_policy(Path(path))
        return TrackingController(policy, velocity=velocity)

    def warm_up(self, ticks: int = 3) -> float:
        """Run the control law a few ticks on a still reference at the default pose, then forget it.

        The first policy call of a process allocates and selects torch's kernels; a node calls this before it
        serves so that cost never lands on a control tick. (Measured here: 4 ms in all, so it was not the cause
        of the realtime stalls, which were the executor's; see tracker_node.node.) Returns the seconds it took."""
        import time

        t0 = time.perf_counter()
        T, q = 10, self.table.default_pose
        ref = G1Reference(fps=50.0, root_position=np.tile([0.0, 0.0, 0.78], (T, 1)),
                          root_orientation=np.tile([0.0, 0.0, 0.0, 1.0], (T, 1)), joint_positions=np.tile(q, (T, 1)),
                          joint_velocities=np.zeros((T, NUM_JOINTS)), root_linear_velocity_b=np.zeros((T, 3)),
                          root_angular_velocity_b=np.zeros((T, 3)), foot_contacts=np.ones((T, 2)),
                          end_effector_positions=np.zeros((T, 1, 3)), reference_id="warm-up").checked()
        self.start(ref, 0.0)
        for k in range(ticks):
            self.step(self.cfg.control_dt * k, np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), q.copy(), np.zeros(NUM_JOINTS))
        self.bank, self.last_target, self.last_q, self.mode = None, None, None, Mode.IDLE
        if hasattr(self, "ref"):
            del self.ref
        return time.perf_counter() - t0

    @property
    def name(self) -> str:
        return "policy" if self.policy is not None else "pd-playback"

    def start(self, ref: G1Reference, t0: float, start_frame: int = 0) -> None:
        self.bank = ReferenceBank([ref])
        self.ref = ref
        self.t0 = t0 - start_frame / ref.fps
        self.prev_action = np.zeros((1, NUM_JOINTS))
        self.history: ProprioHistory | None = None
        self.errors: list[float] = []
        self.last_q: np.ndarray | None = None
        self.last_target: np.ndarray | None = None
        self.tr = start_frame / ref.fps  # reference time of the last step (before the first: the start)
        self.mode = Mode.TRACKING
        # the estimate starts at the reference's pose of the start frame: the trial's frame is the reference's
        pose = ref.frame_pose(start_frame)
        self.odometry.reset([0], pose.root_pos[None], [float(yaw_from_wxyz(pose.root_quat_wxyz))])

    def committed_frame(self) -> int:
        """The last reference frame the controller has used or will use before its next step: the 1 s preview of
        the last step, one control period on, and the frame above it that interpolation reads."""
        ref = self.ref
        return int(np.floor((max(self.tr, 0.0) + PREVIEW_HORIZON_S + self.cfg.control_dt) * ref.fps)) + 1

    def splice_in(self, new: G1Reference, at: int) -> int:
        """Replace the running reference with ``new`` from frame ``at`` on, without a restart (same clock, history
        and tracking error): a live style change. ``new`` must equal the running reference in every tracked field
        before ``at``, and ``at`` must lie past :meth:`committed_frame`; ValueError says which is not so. Returns the
        committed frame."""
        if self.bank is None or self.mode != Mode.TRACKING:
            raise ValueError("no reference is being tracked")
        old = self.ref
        if abs(new.fps - old.fps) > 1e-9:
            raise ValueError(f"frame rate {new.fps:g} Hz differs from the running reference's {old.fps:g} Hz")
        committed = self.committed_frame()
        if at <= committed:
            raise ValueError(f"too late: splice frame {at} is already committed (the robot is at frame "
                             f"{int(round(max(self.tr, 0.0) * old.fps))}, its preview reaches frame {committed})")
        if at >= new.num_frames - 1 or at > old.num_frames:
            raise ValueError(f"splice frame {at} is past the references' ends ({old.num_frames} / {new.num_frames} "
                             "frames)")
        for k in TRACKED_FIELDS:
            a, b = np.asarray(getattr(old, k))[:at], np.asarray(getattr(new, k))[:at]
            if a.shape != b.shape or not np.allclose(a, b, rtol=0.0, atol=1e-9):
                bad = int(np.argmax(np.abs(a - b).reshape(at, -1).max(axis=1) > 1e-9)) if a.shape == b.shape else 0
                raise ValueError(f"the new reference differs from the running one before the splice ({k}, frame {bad})")
        self.bank = ReferenceBank([new])
        self.ref = new
        return committed

    def hold(self) -> Command:
        """Damped hold at the last commanded pose: it was keeping the robot up, while the measured pose
        has sagged under gravity (holding that sags further). Measured or default pose if none was sent."""
        q = self.last_target if self.last_target is not None else \
            self.last_q if self.last_q is not None else self.table.default_pose
        return Command(self.table.clamp(q), self.kp.copy(), self.kd * self.HOLD_KD_SCALE)

    def step(self, t: float, quat_wxyz: np.ndarray, ang_vel_b: np.ndarray, q: np.ndarray, dq: np.ndarray,
             robot_status: int = 0, acc: np.ndarray | None = None) -> StepResult:
        """One control tick on the measured state (``acc``: the IMU's specific force, m/s^2, for the state
        estimate's flight phases; None: the estimate assumes a foot on the floor)."""
        assert self.bank is not None, "start() first"
        ref, dt = self.ref, self.cfg.control_dt
        tr = t - self.t0
        self.tr = tr
        # a state stamped before the start (tr < 0) must not give a negative index (unsigned message fields)
        frame = int(np.clip(round(tr * ref.fps), 0, ref.num_frames - 1))
        progress = float(np.clip(tr / ref.duration, 0.0, 1.0)) if ref.duration > 0 else 1.0
        err = float(np.mean(self.errors)) if self.errors else 0.0
        if robot_status in STOP_REASONS:
            self.mode = Mode.STOPPED
            reason = STOP_REASONS[robot_status]
            return StepResult(self.hold(), self.mode, True, False, reason, frame, progress, err)
        values = np.concatenate([quat_wxyz, ang_vel_b, q, dq])
        if not np.isfinite(values).all():
            self.mode = Mode.HOLD
            return StepResult(self.hold(), self.mode, False, False, "non-finite state", frame, progress, err)
        self.last_q = q.copy()
        if acc is None and self.odometry.velocity is not None:
            acc = np.array([0.0, 0.0, 9.81])  # a state without the accelerometer: read as standing still
        self.odometry.update(self.kinematics.points_in_base(q)[None], quat_wxyz[None],
                             acc=None if acc is None else np.asarray(acc, dtype=np.float64)[None],
                             gyro=ang_vel_b[None], q=q[None], dq=dq[None])
        if self.external_pose is not None:
            xy, yaw = self.external_pose()
            self.odometry.pos[0, :2], self.odometry.yaw[0] = xy, yaw
        q_ref_now = self.bank.sample("q", np.array([0]), np.array([tr]))[0]
        self.errors.append(normalised_joint_error(q, q_ref_now))
        err = float(np.mean(self.errors))
        if tr >= ref.duration - 1e-6:
            self.mode = Mode.IDLE
            return StepResult(None, self.mode, True, True, "completed", frame, 1.0, err)
        frame_vec = proprio_frame(quat_wxyz[None], ang_vel_b[None], q[None], dq[None], self.prev_action,
                                  self.table.default_pose).astype(np.float32)
        if self.history is None:
            self.history = ProprioHistory(1, self.cfg.history)
            self.history.reset(np.array([0]), frame_vec)
        else:
            self.history.push(frame_vec)
        q_next = self.bank.sample("q", np.array([0]), np.array([tr + dt]))[0]
        if self.policy is not None:
            anchor = self.bank.anchor(np.array([0]), np.array([tr]), self.odometry.xy, self.odometry.yaw) \
                if self.cfg.anchor else None
            if anchor is not None and not self.observe_anchor:
                anchor = np.zeros_like(anchor)
            obs = assemble(self.history, self.bank.preview(np.array([0]), np.array([tr])), self.cfg, anchor)
            action = np.clip(self._act(obs), -10.0, 10.0)
            if not np.isfinite(action).all():
                self.mode = Mode.HOLD
                return StepResult(self.hold(), self.mode, False, False, "non-finite action", frame, progress, err)
            self.prev_action = action
            self.last_target = action_to_target(q_next, action[0], self.cfg)
        else:
            self.last_target = action_to_target(q_next, None, self.cfg)
        self.mode = Mode.TRACKING
        return StepResult(Command(self.last_target.copy(), self.kp.copy(), self.kd.copy()), self.mode, False, False,
                          "", frame, progress, err)
