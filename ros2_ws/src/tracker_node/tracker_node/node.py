"""tracker_node: executes G1 references on the (simulated) robot through the /tracker/track action.

Each /g1/state from the bridge is one 50 Hz control tick on the bridge's clock (lockstep or realtime):
the controller turns it into /g1/joint_targets. A wall-clock watchdog sends a damped hold when no state
has arrived for more than 3 control periods, and ends the trial if the state stays away.
"""
from __future__ import annotations

import json
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from style_msgs.action import TrackReference
from style_msgs.msg import JointTargets, RobotReference, RobotState, TrackingStatus
from style_msgs.srv import ResetSim, UpdateReference

from builtin_interfaces.msg import Time

from g1_robot import CONTROL_PERIOD_S, JOINT_NAMES
from g1_robot.reference import G1Reference
from styleg1_common.paths import DEPLOYED_TRACKER_POLICY, DEPLOYED_VELOCITY_ESTIMATOR, deployed_tracker_policy
from styleg1_ros.interfaces import CLOCK_MODES, TOPICS
from styleg1_ros.messages import (REFERENCE_PREFIX, estimate_message, reference_from_msg, robot_description_msg,
                                   tf_message)
from styleg1_ros.params import declare_options, option
from styleg1_ros.realtime import (GcPauses, freeze_heap, lower_nice, parse_priority, prepare_process,
                                   raise_thread_priority, threads_fifo)
from styleg1_ros.run import Spin, run_node
from tracker_node.controller import Command, Mode, TrackingController
from tracker_node.latency import LatencyStats, stale_after_s




def _vec3(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=np.float64)

class Trial:
    def __init__(self, ref: G1Reference, start_frame: int):
        self.ref, self.start_frame = ref, start_frame
        self.started = False
        self.done = threading.Event()
        self.success, self.reason = False, ""
        self.frame, self.progress, self.error = 0, 0.0, 0.0
        self.frames_tracked = 0
        self.sim_t0 = None
        self.sim_t = None
        self.ignored_states = 0  # states from before the trial's reset, or older than the last one
        self.splices: list[dict] = []  # live changes taken (UpdateReference)
        self.min_reset_count = 0  # the bridge's reset_count from the trial's reset on


STATE_GAP_WINDOW = 25  # the lockstep bridge's pace: the median of the last 25 gaps between states


@dataclass
class TrackerOptions:
    """The tracker's ROS parameters (``--ros-args -p name:=value`` or ``--params-file``)."""

    policy: Path | None = option(None, f"policy checkpoint (default {DEPLOYED_TRACKER_POLICY})")
    controller: str = option("auto", "policy: the checkpoint; pd: PD playback of the reference (baseline); auto: "
                             "the policy if its checkpoint exists", choices=("auto", "policy", "pd"))
    estimator: str = option("learned", "the pose estimate the anchor observation reads: learned (leg odometry + IMU "
                            f"with the learned slip correction, {DEPLOYED_VELOCITY_ESTIMATOR}), kinematic (leg "
                            "odometry + IMU alone) or the path of a velocity model")
    mode: str = option("lockstep", "the bridge's clock mode: sets the QoS of /g1/state and /g1/joint_targets",
                       choices=CLOCK_MODES)
    idle_hold: bool = option(True, "realtime: between trials, answer every state (after a trial: the policy on its "
                             "last frame held still for 3 s, then a PD hold of the last target)")
    stats_out: Path | None = option(None, "write every trial's outcome and latency (JSON) at exit")
    fault_at_tick: int = option(-1, "tests only: raise inside the state callback at this tick", lo=-1, hi=10**9)
    rt_priority: str = option("auto", "realtime: SCHED_FIFO priority of the control thread (the one that answers "
                              "/g1/state; 'auto' = 20, 'off'; falls back to nice). The action server's threads keep "
                              "`nice`: at FIFO priority they fought the control thread for the GIL", dynamic=True)
    nice: int = option(-5, "realtime: nice value of the tracker's threads (negative needs privileges; refused -> "
                       "normal priority)", lo=-20, hi=19)
    cpus: list[int] = option([], "pin the tracker process to these CPUs (empty: no pinning)")
    control_period: float = option(CONTROL_PERIOD_S, "s, the watchdog's period and the stale-state unit (lockstep: "
                                   "or the bridge's own pace between states, when slower)", lo=0.001, hi=1.0)
    stale_periods: int = option(3, "control periods without state before the damped hold", lo=1, hi=1000)
    stale_abort_s: float = option(5.0, "end the trial after this long without state (a lost DDS sample is re-sent "
                                  "at the next reliable heartbeat, ~3 s)", lo=0.01, hi=600.0)
    max_wall_factor: float = option(20.0, "abort after this x reference duration of wall time", lo=1.0, hi=1e4)


class TrackerNode(Node):
    IDLE_SETTLE_S = 3.0

    def __init__(self):
        super().__init__("tracker_node")
        args = self.args = declare_options(self, TrackerOptions)
        path = args.policy if args.policy else deployed_tracker_policy()
        use = None if args.controller == "pd" else (path if Path(path).is_file() else None)
        if args.controller == "policy" and use is None:
            raise SystemExit(f"controller:=policy: no checkpoint at {path}")
        try:
            self.controller = TrackingController.from_checkpoint(use, args.estimator)
        except (FileNotFoundError, ValueError) as e:
            raise SystemExit(f"estimator:={args.estimator}: {e}")
        if abs(self.controller.cfg.control_dt - args.control_period) > 1e-9:
            # the policy acts once per state; a bridge publishing at another period would run it at the wrong rate
            raise SystemExit(f"the policy was trained at a control period of {1e3 * self.controller.cfg.control_dt:g} "
                             f"ms, control_period is {1e3 * args.control_period:g} ms")
        if self.controller.policy is None and args.controller != "pd":
            self.get_logger().warning(f"no policy at {path}: tracking by PD playback of the reference "
                                      f"(zero residual)")
        warm = self.controller.warm_up()
        self.get_logger().info(f"controller warmed up in {warm * 1e3:.0f} ms (first-call allocations off the "
                               f"control path)")
        self.cb = ReentrantCallbackGroup()
        self.lock = threading.RLock()
        self.trial: Trial | None = None
        self.seq = 0
        self.last_state_wall = time.monotonic()
        self.stale_reported = False
        self.latency = LatencyStats()
        self.gc_pauses = GcPauses()
        self.resetting = False       # a goal's reset is in flight
        self._idle_last_t = 0.0      # bridge time of the last state answered by the idle hold
        self._idle_from = None       # (bridge time, pose) of the start of the current idle stretch
        self._settling = False
        self.idle_ticks = 0
        self.trials: list[dict] = []  # outcome and latency figures of every trial (written by --stats-out)
        # The control path lives on a node of its own, spun by a single-threaded executor in its own thread:
        # rclpy's MultiThreadedExecutor, which the action server needs (its execute callback blocks a worker
        # for the whole trial), spins hot while submitted callbacks wait for a free worker and then holds the
        # GIL most of the time (py-spy: 60-85 % of the GIL samples in its dispatch loop), which starved the
        # state callback for 100-650 ms on 2 shared cores (the realtime falls). Here the state callback runs
        # inline as soon as its executor wakes.
        self.control_node = rclpy.create_node("tracker_node_control", context=self.context)
        self.pub_targets = self.control_node.create_publisher(JointTargets, "/g1/joint_targets",
                                                              TOPICS["/g1/joint_targets"].qos(args.mode))
        self.pub_status = self.control_node.create_publisher(TrackingStatus, "/tracker/status",
                                                             TOPICS["/tracker/status"].qos())
        # the reference drawn as a ghost beside the robot: the same URDF on frames "reference/..."
        self.pub_ghost = self.control_node.create_publisher(TOPICS["/tf"].msg_class(), "/tf", TOPICS["/tf"].qos())
        self.pub_ghost_description = self.control_node.create_publisher(
            TOPICS["/reference_description"].msg_class(), "/reference_description", TOPICS["/reference_description"].qos())
        self.pub_ghost_description.publish(robot_description_msg(ghost=True))
        self.pub_odometry = self.control_node.create_publisher(TOPICS["/tracker/odometry"].msg_class(),
                                                               "/tracker/odometry", TOPICS["/tracker/odometry"].qos())
        self.control_node.create_subscription(RobotState, "/g1/state", self.on_state,
                                              TOPICS["/g1/state"].qos(args.mode))
        self.reset_client = self.create_client(ResetSim, "/g1/reset", callback_group=self.cb)
        self.action = ActionServer(self, TrackReference, "/tracker/track", execute_callback=self.execute,
                                   goal_callback=self.on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
                                   callback_group=self.cb)
        self.create_service(UpdateReference, "/tracker/update_reference", self.on_update, callback_group=self.cb)
        self.control_node.create_timer(args.control_period, self.watchdog)
        estimate = "leg odometry + IMU" + (" with the learned slip correction" if self.controller.odometry.velocity
                                           is not None else "")
        self.get_logger().info(f"tracker up: controller '{self.controller.name}', pose estimate {estimate} "
                               f"(estimator:={args.estimator}), stale after {args.stale_periods} x "
                               f"{args.control_period * 1e3:.0f} ms")

    # ------------------------------------------------------------------ action
    def on_goal(self, goal) -> GoalResponse:
        with self.lock:
            if self.trial is not None and not self.trial.done.is_set():
                self.get_logger().error("goal rejected: a trial is running")
                return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def execute(self, goal_handle):
        try:
            return self._execute(goal_handle)
        finally:
            with self.lock:
                self.resetting = False
                self._idle_from = None  # the next idle stretch blends from this trial's last target

    def _execute(self, goal_handle):
        req = goal_handle.request
        result = TrackReference.Result()
        try:
            ref = reference_from_msg(req.reference)
            if req.start_frame >= ref.num_frames - 1:
                raise ValueError(f"start_frame {req.start_frame} is past the reference's {ref.num_frames} frames")
        except ValueError as e:
            result.success, result.reason = False, f"bad reference: {e}"
            self.get_logger().error(result.reason)
            goal_handle.abort()
            return result
        reset_wall = None
        if req.reset_to_start:
            with self.lock:
                # keep the robot commanded until the reset lands, but answer no state of the reset pose
                # (its clock restarts, so those are the states stamped earlier than the last one seen)
                self.resetting = True
            ok, msg, count = self._reset_to(req.reference, int(req.start_frame))
            if not ok:
                result.success, result.reason = False, f"reset failed: {msg}"
                goal_handle.abort()
                return result
            reset_wall = time.monotonic()
        trial = Trial(ref, int(req.start_frame))
        trial.reset_wall = reset_wall
        trial.min_reset_count = count if req.reset_to_start else 0
        with self.lock:
            self.trial = trial
            self.latency = LatencyStats()
            self.gc_pauses.pauses.clear()
            self.last_state_wall = time.monotonic()
            self.stale_reported = False
        self.get_logger().info(f"tracking '{ref.reference_id}' ({ref.duration:.1f} s) from frame {req.start_frame}")
        deadline = time.monotonic() + self.args.max_wall_factor * max(ref.duration, 1.0) + 30.0
        while not trial.done.wait(0.1):
            if goal_handle.is_cancel_requested:
                self._finish(trial, False, "canceled")
                break
            if time.monotonic() > deadline:
                self._finish(trial, False, "wall-clock timeout")
                break
            try:
                goal_handle.publish_feedback(self._feedback(trial))
            except Exception as e:  # noqa: BLE001 - a feedback that cannot be filled must not kill the trial
                self._fail(trial, "feedback", e)
        result.success, result.reason = trial.success, trial.reason
        result.tracking_error = trial.error
        result.frames_tracked = trial.frames_tracked
        result.duration_s = float((trial.sim_t - trial.sim_t0) if trial.sim_t0 is not None else 0.0)
        if trial.reason == "canceled":
            goal_handle.canceled()
        elif trial.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        lat = {**self.latency.summary(), "gc": self.gc_pauses.summary()}
        self.gc_pauses.pauses.clear()
        self.trials.append({"reference": ref.reference_id, "success": trial.success, "reason": trial.reason,
                            "tracking_error": trial.error, "ticks": trial.frames_tracked,
                            "ignored_states": trial.ignored_states, "splices": trial.splices, "latency": lat})
        self.get_logger().info(f"trial ended: {trial.reason}, error {trial.error:.4f}, {trial.frames_tracked} ticks; "
                               f"latency {json.dumps(lat)}")
        return result

    def on_update(self, req: UpdateReference.Request, res: UpdateReference.Response) -> UpdateReference.Response:
        """Swap in a reference that continues the running one (a live style change); the trial goes on."""
        try:
            new = reference_from_msg(req.reference)
        except ValueError as e:
            res.success, res.message = False, f"bad reference: {e}"
            self.get_logger().error(f"update refused: {res.message}")
            return res
        with self.lock:
            trial = self.trial
            if trial is None or trial.done.is_set():
                res.success, res.message = False, "no trial is running: nothing to update"
            elif not trial.started:
                res.success, res.message = False, "the trial has not started yet: send the reference with the goal"
            else:
                try:
                    res.committed_frame = self.controller.splice_in(new, int(req.splice_frame))
                except ValueError as e:
                    res.success, res.message = False, str(e)
                else:
                    old_id = trial.ref.reference_id
                    trial.ref = new
                    trial.splices.append({"from": old_id, "to": new.reference_id, "splice_frame": int(req.splice_frame),
                                          "committed_frame": int(res.committed_frame), "sim_t": trial.sim_t})
                    res.success = True
                    res.message = (f"reference {new.reference_id} takes over from frame {req.splice_frame} "
                                   f"(the robot is at frame {trial.frame}, committed through {res.committed_frame})")
        if res.success:  # (one logging call site may not change severity between calls: rclpy refuses)
            self.get_logger().info(f"update: {res.message}")
        else:
            self.get_logger().error(f"update refused: {res.message}")
        return res

    @staticmethod
    def _feedback(trial: Trial) -> TrackReference.Feedback:
        """Feedback from clipped, validated values: a message field must never be what fails a trial."""
        T = trial.ref.num_frames
        frame = int(min(max(int(trial.frame), 0), max(T - 1, 0)))
        progress = float(np.clip(np.nan_to_num(trial.progress), 0.0, 1.0))
        err = float(trial.error) if np.isfinite(trial.error) else -1.0
        return TrackReference.Feedback(progress=progress, frame=frame, tracking_error=err)

    def _fail(self, trial: Trial, where: str, e: BaseException) -> None:
        """An exception inside the node ends the trial as failed, naming the node and what went wrong."""
        self.get_logger().error(f"tracker_node error in {where}: {type(e).__name__}: {e}\n{traceback.format_exc()}")
        try:
            self._finish(trial, False, f"tracker_node error in {where}: {type(e).__name__}: {e}")
        except Exception:  # noqa: BLE001 - even the status could not be sent: end the trial regardless
            trial.success, trial.reason = False, f"tracker_node error in {where}: {type(e).__name__}: {e}"
            trial.done.set()

    def _reset_to(self, ref_msg: RobotReference, frame: int) -> tuple[bool, str, int]:
        """(success, message, the reset_count the states carry from this reset on)."""
        if not self.reset_client.wait_for_service(timeout_sec=10.0):
            return False, "/g1/reset not available", 0
        req = ResetSim.Request(mode=ResetSim.Request.MODE_REFERENCE_FRAME, reference=ref_msg, frame=frame,
                               place_on_ground=True)
        # resent every 3 s: a bridge that has just restarted can lose the reply to the first call
        futs = []
        for _ in range(4):
            done = threading.Event()
            fut = self.reset_client.call_async(req)
            fut.add_done_callback(lambda _: done.set())
            futs.append(fut)
            if done.wait(3.0) or any(f.done() for f in futs):
                res = next(f for f in futs if f.done()).result()
                return bool(res.success), res.message, int(res.reset_count)
        return False, "/g1/reset did not answer", 0

    def _finish(self, trial: Trial, success: bool, reason: str) -> None:
        with self.lock:
            if trial.done.is_set():
                return
            trial.success, trial.reason = success, reason
            trial.done.set()
            self._publish_status(Mode.STOPPED if not success else Mode.IDLE, trial, reason)

    # ------------------------------------------------------------------ control
    def on_state(self, msg: RobotState) -> None:
        entered = time.monotonic()
        with self.lock:
            self._locked_at = time.monotonic()
            self._locked_cpu = time.thread_time()
            trial = self.trial
            if trial is None or trial.done.is_set():
                self.last_state_wall = entered
                if self.args.mode == "realtime" and self.args.idle_hold:
                    try:
                        self._idle_tick(msg)
                    except Exception as e:  # noqa: BLE001 - never kill the executor; say what happened
                        self.get_logger().error(f"idle hold failed: {type(e).__name__}: {e}")
                return
            try:
                self._control_tick(msg, trial, entered)
            except Exception as e:  # noqa: BLE001 - an error in a callback ends the trial, never silently
                self._fail(trial, "on_state", e)

    def _plausible(self, msg: RobotState, trial: Trial, t: float) -> bool:
        """Whether a state belongs to this trial. Best-effort delivery can hand us a state published before
        the trial's reset (its clock from before the reset, which would start the trial at the wrong time
        and make every later frame index negative) or, rarely, one older than the last one used."""
        if msg.reset_count < trial.min_reset_count:
            return False  # published before the trial's reset (in flight while it happened)
        if trial.sim_t is not None and t <= trial.sim_t + 1e-9:
            return False
        if not trial.started and trial.reset_wall is not None:
            since_reset = time.monotonic() - trial.reset_wall
            # after a reset the bridge's clock starts again at 0: a state whose clock ran further than the
            # wall time since the reset (plus slack for a lockstep bridge, ~5x real time) predates it
            if t > 10.0 * since_reset + 1.0:
                return False
        return True

    def _control_tick(self, msg: RobotState, trial: Trial, entered: float) -> None:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if not self._plausible(msg, trial, t):
            trial.ignored_states += 1
            return
        self.last_state_wall = entered
        self.latency.state(entered, t)
        if self.stale_reported:
            self.get_logger().info("state stream back: tracking resumes")
            self.stale_reported = False
        if not trial.started:
            self.controller.start(trial.ref, t, trial.start_frame)
            trial.started, trial.sim_t0 = True, t
        trial.sim_t = t
        o = msg.imu_orientation
        res = self.controller.step(
            t, np.array([o.w, o.x, o.y, o.z]),
            np.array([msg.imu_angular_velocity.x, msg.imu_angular_velocity.y, msg.imu_angular_velocity.z]),
            np.asarray(msg.joint_positions, dtype=np.float64), np.asarray(msg.joint_velocities, dtype=np.float64),
            robot_status=int(msg.status), acc=_vec3(msg.imu_linear_acceleration))
        trial.frame, trial.progress, trial.error = res.frame, res.progress, res.tracking_error
        if trial.frames_tracked == self.args.fault_at_tick:
            # fault injection for the tests: the error a negative frame index once raised in TrackingStatus
            raise OverflowError("can't convert negative value to unsigned int (injected by fault_at_tick)")
        if res.command is not None and not res.done:
            t_step = time.monotonic()
            cpu_step = time.thread_time() - self._locked_cpu
            self._send(res.command, t)
            done = time.monotonic()
            self.latency.compute.append(done - entered)
            if done - entered > 0.05:
                self.get_logger().warning(
                    f"slow control tick: {1e3 * (done - entered):.0f} ms (waiting for the lock "
                    f"{1e3 * (self._locked_at - entered):.0f} ms, control law {1e3 * (t_step - self._locked_at):.0f} ms of "
                    f"which {1e3 * cpu_step:.0f} ms on this thread's CPU, "
                    f"publish {1e3 * (done - t_step):.0f} ms)")
            trial.frames_tracked += 1
            self._publish_ghost(trial, res.frame, t)  # after the command: off the control path's latency
            odo = self.controller.odometry
            self.pub_odometry.publish(estimate_message(t, odo.pos[0], odo.orientation_wxyz(
                np.array([[o.w, o.x, o.y, o.z]]))[0], odo.vel[0]))
        self._publish_status(res.mode, trial, res.reason)
        if res.done:
            self._finish(trial, res.success, res.reason)
            if self.args.mode == "realtime" and self.args.idle_hold:
                self._idle_from = None
                self._idle_tick(msg)  # this state is answered too: the robot is never left uncommanded

    def _idle_tick(self, msg: RobotState) -> None:
        """Realtime, between trials: answer every state with a command, so the robot is never left
        uncommanded (a robot whose controller goes quiet falls; the bridge's stale hold is the last resort).

        After a trial the policy keeps running on the reference's last frame held still (``IDLE_SETTLE_S``
        of it): a walk ends in motion, and a PD hold of its last pose cannot balance that (measured: the
        robot fell ~1 s after the end of a walk under PD hold). Then, and before any trial, a PD hold of the
        last commanded pose with the policy's gains (the robot stands under PD once it is still)."""
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if self.resetting and t < self._idle_last_t - 1e-9:
            return  # the reset pose: the trial is about to command it
        self._idle_last_t = t
        c = self.controller
        if self._idle_from is None:
            self._idle_from = (t, c.last_target.copy() if c.last_target is not None else None)
            if c.policy is not None and getattr(c, "ref", None) is not None and c.last_target is not None:
                c.start(c.ref.held_last_frame(self.IDLE_SETTLE_S + 1.0), t)
                self._settling = True
            else:
                self._settling = False
        t_from, _ = self._idle_from
        if self._settling and int(msg.status) == 0 and t - t_from < self.IDLE_SETTLE_S:
            o = msg.imu_orientation
            res = c.step(t, np.array([o.w, o.x, o.y, o.z]),
                         np.array([msg.imu_angular_velocity.x, msg.imu_angular_velocity.y, msg.imu_angular_velocity.z]),
                         np.asarray(msg.joint_positions, dtype=np.float64),
                         np.asarray(msg.joint_velocities, dtype=np.float64), robot_status=int(msg.status),
                         acc=_vec3(msg.imu_linear_acceleration))
            if res.command is not None:
                self._send(res.command, t)
                self.idle_ticks += 1
                return
        self._settling = False
        # never the measured pose: it has sagged under gravity, and holding it sags further (measured: a fall
        # within 5 s); before any trial the bridge stands in the default pose, so that is the target
        q = c.last_target if c.last_target is not None else c.table.default_pose
        self._send(Command(c.table.clamp(q), c.kp.copy(), c.kd.copy()), t)
        self.idle_ticks += 1

    @staticmethod
    def _stamp(t: float | None) -> Time:
        """Commands and status carry the bridge-clock time of the state they answer (lockstep: sim time)."""
        sec, nsec = divmod(int(round((t or 0.0) * 1e9)), 1_000_000_000)
        return Time(sec=sec, nanosec=nsec)

    def _send(self, cmd, t: float | None) -> None:
        self.seq += 1
        m = JointTargets()
        m.header.stamp = self._stamp(t)
        m.sequence = self.seq
        m.joint_names = list(JOINT_NAMES)
        m.positions = cmd.positions.tolist()
        m.kp = cmd.kp.tolist()
        m.kd = cmd.kd.tolist()
        self.pub_targets.publish(m)

    def _publish_ghost(self, trial: Trial, frame: int, t: float) -> None:
        pose = trial.ref.frame_pose(int(frame))
        self.pub_ghost.publish(tf_message(t, pose.joint_pos, pose.root_pos, pose.root_quat_wxyz, prefix=REFERENCE_PREFIX))

    def _publish_status(self, mode: Mode, trial: Trial, message: str) -> None:
        fb = self._feedback(trial)  # the same clipped values as the action feedback
        s = TrackingStatus(mode=int(mode), reference_id=trial.ref.reference_id, frame=fb.frame, progress=fb.progress,
                           tracking_error=fb.tracking_error, message=message)
        s.header.stamp = self._stamp(trial.sim_t)
        self.pub_status.publish(s)

    def watchdog(self) -> None:
        with self.lock:
            trial = self.trial
            if trial is None or trial.done.is_set() or not trial.started:
                return
            try:
                self._watch(trial)
            except Exception as e:  # noqa: BLE001
                self._fail(trial, "watchdog", e)

    def _watch(self, trial: Trial) -> None:
        silent = time.monotonic() - self.last_state_wall
        # lockstep: the bridge's pace from the trial's own state gaps (the latency figures record them)
        if silent <= stale_after_s(self.args.mode, self.args.control_period, self.args.stale_periods,
                                   self.latency.gap[-STATE_GAP_WINDOW:]):
            return
        if not self.stale_reported:
            self.get_logger().warning(f"no robot state for {silent * 1e3:.0f} ms: holding with damping")
            self.stale_reported = True
        self._send(self.controller.hold(), trial.sim_t)
        self._publish_status(Mode.HOLD, trial, f"stale state ({silent * 1e3:.0f} ms)")
        if silent > self.args.stale_abort_s:
            self._finish(trial, False, f"stale state for {silent:.1f} s")


def main(argv: list[str] | None = None) -> int:
    def build(_args) -> Spin:
        import torch

        # One intra-op thread: a batch-1 MLP gains nothing from more, and OpenMP workers spin-waiting after
        # each call starve the bridge and the DDS threads on a small machine (seen as 0.1-1.9 s lockstep stalls).
        torch.set_num_threads(1)
        node = TrackerNode()
        args = node.args
        notes = []
        control_setup = None
        if args.mode == "realtime":
            notes = prepare_process(args.cpus or None)
            # every thread so far and the executor threads created after this get the nice value; DDS's own threads
            # (they deliver the state and carry the targets) SCHED_FIFO two steps below rt_priority, the control thread
            # alone rt_priority (measured beside a busy process: compute p99 2.4 ms against 5.0 ms at nice -5 only, and
            # state -> command p99 ~3 ms once DDS's threads are FIFO too; the whole process at FIFO was worse, its
            # action-server threads then fought the control thread for the GIL)
            notes.append(f"threads: {lower_nice(args.nice)}")
            priority = parse_priority(str(args.rt_priority))
            if priority is not None:
                notes.append(f"DDS threads: {threads_fifo(max(1, priority - 2))}")
                control_setup = lambda: raise_thread_priority(priority)  # noqa: E731
            notes.append(freeze_heap())

        def on_stop() -> int:
            with node.lock:
                if node.trial is not None:
                    node.trial.done.set()
            if args.stats_out:
                args.stats_out.parent.mkdir(parents=True, exist_ok=True)
                args.stats_out.write_text(json.dumps({"mode": args.mode, "trials": node.trials,
                                                      "idle_ticks": node.idle_ticks}, indent=2))
            return 0
        # the action server on a multi-threaded executor, the control path on its own (see TrackerNode)
        return Spin([(node, MultiThreadedExecutor(num_threads=3)), (node.control_node, SingleThreadedExecutor())],
                    on_stop=on_stop, notes=notes, thread_setup=(None, control_setup))
    return run_node("tracker_node", build, argv)


if __name__ == "__main__":
    raise SystemExit(main())
