"""tracker_node: executes G1 references on the (simulated) robot through the /tracker/track action.

Each /g1/state from the bridge is one 50 Hz control tick on the bridge's clock (lockstep or realtime):
the controller turns it into /g1/joint_targets. A wall-clock watchdog sends a damped hold when no state
has arrived for more than 3 control periods, and ends the trial if the state stays away.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from style_msgs.action import TrackReference
from style_msgs.msg import JointTargets, RobotReference, RobotState, TrackingStatus
from style_msgs.srv import ResetSim

from builtin_interfaces.msg import Time

from g1_robot import JOINT_NAMES, repo_root
from styleg1_bringup.interfaces import READY_LINE, TOPICS
from tracker_node.controller import Mode, TrackingController
from tracker_node.reference import ReferenceArrays

DEFAULT_POLICY = "models/tracker/walk_generalist/policy.pt"


def reference_from_msg(msg: RobotReference) -> ReferenceArrays:
    """RobotReference -> ReferenceArrays; ValueError naming what is wrong."""
    T = int(msg.num_frames)
    if T < 2:
        raise ValueError(f"reference has {T} frame(s); need at least 2")
    if msg.fps <= 0 or not np.isfinite(msg.fps):
        raise ValueError(f"reference fps {msg.fps} is not positive")
    names = list(msg.joint_names)
    if names and names != list(JOINT_NAMES):
        unknown = [n for n in names if n not in JOINT_NAMES]
        raise ValueError(f"reference joints must be the robot table's 29 in order (unknown: {unknown[:3]})")
    K = len(msg.end_effector_names) or max(1, len(msg.end_effector_positions) // (3 * T))
    d = {
        "fps": np.asarray(msg.fps), "root_position": np.asarray(msg.root_position),
        "root_orientation": np.asarray(msg.root_orientation), "joint_positions": np.asarray(msg.joint_positions),
        "joint_velocities": np.asarray(msg.joint_velocities) if len(msg.joint_velocities) else np.zeros(T * 29),
        "root_linear_velocity_b": np.asarray(msg.root_linear_velocity_b) if len(msg.root_linear_velocity_b) else np.zeros(T * 3),
        "root_angular_velocity_b": np.asarray(msg.root_angular_velocity_b) if len(msg.root_angular_velocity_b) else np.zeros(T * 3),
        "foot_contacts": np.asarray(msg.foot_contacts, dtype=np.float64) if len(msg.foot_contacts) else np.ones(T * 2),
        "end_effector_positions": np.asarray(msg.end_effector_positions) if len(msg.end_effector_positions) else np.zeros(T * 3),
    }
    sizes = {"root_position": 3, "root_orientation": 4, "joint_positions": 29, "joint_velocities": 29,
             "root_linear_velocity_b": 3, "root_angular_velocity_b": 3, "foot_contacts": 2}
    for k, w in sizes.items():
        if d[k].size != T * w:
            raise ValueError(f"reference field {k} has {d[k].size} values, expected {T}x{w}")
    if d["end_effector_positions"].size % (T * 3):
        raise ValueError("reference end_effector_positions is not T x K x 3")
    del K
    return ReferenceArrays.from_object(d, name=msg.reference_id)


def reference_to_msg(ref: ReferenceArrays, end_effector_names: list[str] | None = None) -> RobotReference:
    from g1_robot import END_EFFECTOR_BODIES

    m = RobotReference()
    m.reference_id, m.fps, m.num_frames = ref.name, float(ref.fps), ref.num_frames
    m.joint_names = list(JOINT_NAMES)
    m.root_position = ref.root_position.ravel().tolist()
    m.root_orientation = ref.root_orientation.ravel().tolist()
    m.joint_positions = ref.joint_positions.ravel().tolist()
    m.joint_velocities = ref.joint_velocities.ravel().tolist()
    m.root_linear_velocity_b = ref.root_linear_velocity_b.ravel().tolist()
    m.root_angular_velocity_b = ref.root_angular_velocity_b.ravel().tolist()
    m.foot_contacts = [int(v > 0.5) for v in ref.foot_contacts.ravel()]
    m.end_effector_names = end_effector_names or list(END_EFFECTOR_BODIES[:ref.end_effector_positions.shape[1]])
    m.end_effector_positions = ref.end_effector_positions.ravel().tolist()
    m.feasibility.feasible = True
    return m


class Trial:
    def __init__(self, ref: ReferenceArrays, start_frame: int):
        self.ref, self.start_frame = ref, start_frame
        self.started = False
        self.done = threading.Event()
        self.success, self.reason = False, ""
        self.frame, self.progress, self.error = 0, 0.0, 0.0
        self.frames_tracked = 0
        self.sim_t0 = None
        self.sim_t = None


class TrackerNode(Node):
    def __init__(self, args: argparse.Namespace):
        super().__init__("tracker_node")
        self.args = args
        path = args.policy if args.policy else repo_root() / DEFAULT_POLICY
        use = None if args.controller == "pd" else (path if Path(path).is_file() else None)
        if args.controller == "policy" and use is None:
            raise SystemExit(f"--controller policy: no checkpoint at {path}")
        self.controller = TrackingController.from_checkpoint(use)
        if self.controller.policy is None and args.controller != "pd":
            self.get_logger().warning(f"no policy at {path}: tracking by PD playback of the reference "
                                      f"(zero residual)")
        self.cb = ReentrantCallbackGroup()
        self.lock = threading.RLock()
        self.trial: Trial | None = None
        self.seq = 0
        self.last_state_wall = time.monotonic()
        self.stale_reported = False
        self.pub_targets = self.create_publisher(JointTargets, "/g1/joint_targets", TOPICS["/g1/joint_targets"].qos())
        self.pub_status = self.create_publisher(TrackingStatus, "/tracker/status", TOPICS["/tracker/status"].qos())
        self.create_subscription(RobotState, "/g1/state", self.on_state, TOPICS["/g1/state"].qos(), callback_group=self.cb)
        self.reset_client = self.create_client(ResetSim, "/g1/reset", callback_group=self.cb)
        self.action = ActionServer(self, TrackReference, "/tracker/track", execute_callback=self.execute,
                                   goal_callback=self.on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
                                   callback_group=self.cb)
        self.create_timer(args.control_period, self.watchdog, callback_group=self.cb)
        self.get_logger().info(f"tracker up: controller '{self.controller.name}', stale after "
                               f"{args.stale_periods} x {args.control_period * 1e3:.0f} ms")

    # ------------------------------------------------------------------ action
    def on_goal(self, goal) -> GoalResponse:
        with self.lock:
            if self.trial is not None and not self.trial.done.is_set():
                self.get_logger().error("goal rejected: a trial is running")
                return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def execute(self, goal_handle):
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
        if req.reset_to_start:
            ok, msg = self._reset_to(req.reference, int(req.start_frame))
            if not ok:
                result.success, result.reason = False, f"reset failed: {msg}"
                goal_handle.abort()
                return result
        trial = Trial(ref, int(req.start_frame))
        with self.lock:
            self.trial = trial
            self.last_state_wall = time.monotonic()
            self.stale_reported = False
        self.get_logger().info(f"tracking '{ref.name}' ({ref.duration:.1f} s) from frame {req.start_frame}")
        deadline = time.monotonic() + self.args.max_wall_factor * max(ref.duration, 1.0) + 30.0
        while not trial.done.wait(0.1):
            if goal_handle.is_cancel_requested:
                self._finish(trial, False, "canceled")
                break
            if time.monotonic() > deadline:
                self._finish(trial, False, "wall-clock timeout")
                break
            fb = TrackReference.Feedback(progress=trial.progress, frame=trial.frame, tracking_error=trial.error)
            goal_handle.publish_feedback(fb)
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
        self.get_logger().info(f"trial ended: {trial.reason}, error {trial.error:.4f}, {trial.frames_tracked} ticks")
        return result

    def _reset_to(self, ref_msg: RobotReference, frame: int) -> tuple[bool, str]:
        if not self.reset_client.wait_for_service(timeout_sec=10.0):
            return False, "/g1/reset not available"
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
                return bool(res.success), res.message
        return False, "/g1/reset did not answer"

    def _finish(self, trial: Trial, success: bool, reason: str) -> None:
        with self.lock:
            if trial.done.is_set():
                return
            trial.success, trial.reason = success, reason
            trial.done.set()
            self._publish_status(Mode.STOPPED if not success else Mode.IDLE, trial, reason)

    # ------------------------------------------------------------------ control
    def on_state(self, msg: RobotState) -> None:
        with self.lock:
            self.last_state_wall = time.monotonic()
            trial = self.trial
            if trial is None or trial.done.is_set():
                return
            if self.stale_reported:
                self.get_logger().info("state stream back: tracking resumes")
                self.stale_reported = False
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if not trial.started:
                self.controller.start(trial.ref, t, trial.start_frame)
                trial.started, trial.sim_t0 = True, t
            trial.sim_t = t
            o = msg.imu_orientation
            res = self.controller.step(
                t, np.array([o.w, o.x, o.y, o.z]),
                np.array([msg.imu_angular_velocity.x, msg.imu_angular_velocity.y, msg.imu_angular_velocity.z]),
                np.asarray(msg.joint_positions, dtype=np.float64), np.asarray(msg.joint_velocities, dtype=np.float64),
                robot_status=int(msg.status))
            trial.frame, trial.progress, trial.error = res.frame, res.progress, res.tracking_error
            if res.command is not None and not res.done:
                self._send(res.command, t)
                trial.frames_tracked += 1
            self._publish_status(res.mode, trial, res.reason)
            if res.done:
                self._finish(trial, res.success, res.reason)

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

    def _publish_status(self, mode: Mode, trial: Trial, message: str) -> None:
        s = TrackingStatus(mode=int(mode), reference_id=trial.ref.name, frame=int(trial.frame),
                           progress=float(trial.progress), tracking_error=float(trial.error), message=message)
        s.header.stamp = self._stamp(trial.sim_t)
        self.pub_status.publish(s)

    def watchdog(self) -> None:
        with self.lock:
            trial = self.trial
            if trial is None or trial.done.is_set() or not trial.started:
                return
            silent = time.monotonic() - self.last_state_wall
            if silent <= self.args.stale_periods * self.args.control_period:
                return
            if not self.stale_reported:
                self.get_logger().warning(f"no robot state for {silent * 1e3:.0f} ms: holding with damping")
                self.stale_reported = True
            self._send(self.controller.hold(), trial.sim_t)
            self._publish_status(Mode.HOLD, trial, f"stale state ({silent * 1e3:.0f} ms)")
            if silent > self.args.stale_abort_s:
                self._finish(trial, False, f"stale state for {silent:.1f} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tracker_node", description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, default=None, help=f"checkpoint (default {DEFAULT_POLICY})")
    ap.add_argument("--controller", choices=("auto", "policy", "pd"), default="auto",
                    help="policy: the checkpoint; pd: PD playback of the reference (baseline); auto: policy if present")
    ap.add_argument("--control-period", type=float, default=0.02)
    ap.add_argument("--stale-periods", type=int, default=3)
    ap.add_argument("--stale-abort-s", type=float, default=5.0,
                    help="end the trial after this long without state (a lost DDS sample is re-sent at the next "
                         "reliable heartbeat, ~3 s; the damped hold starts after --stale-periods)")
    ap.add_argument("--max-wall-factor", type=float, default=20.0, help="abort after this x reference duration of wall time")
    args = ap.parse_args(rclpy.utilities.remove_ros_args(sys.argv[1:] if argv is None else argv))
    import torch

    # One intra-op thread: a batch-1 MLP gains nothing from more, and OpenMP workers spin-waiting after each
    # call starve the bridge and the DDS threads on a small machine (seen as 0.1-1.9 s lockstep stalls).
    torch.set_num_threads(1)
    rclpy.init()
    node = TrackerNode(args)
    ex = MultiThreadedExecutor(num_threads=3)
    ex.add_node(node)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(f"{READY_LINE} tracker_node pid={os.getpid()}", flush=True)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    while not stop.is_set() and rclpy.ok():
        stop.wait(0.1)
    with node.lock:
        if node.trial is not None:
            node.trial.done.set()
    ex.shutdown(timeout_sec=2.0)
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
