"""ROS 2 bridge around the G1 simulator core: state out, joint targets in, reset/perturb services.

Two clock modes behind one interface:
- lockstep: every JointTargets message that answers the latest state (header.stamp = that state's time,
  or unstamped) advances the simulation by one control period (20 ms) and the new state is published;
  a message answering an older state only sets the targets. Deterministic and as fast as the CPU allows.
- realtime: the simulation is paced to the wall clock. PD runs as MuJoCo position actuators, so the
  1 kHz PD steps are taken in C, a control period's worth (or the part of it up to a target's arrival) per
  call: the physics thread wakes once per 20 ms to publish the state, and a target callback first brings
  the simulation up to its arrival time, so the new targets act from the step they arrived on. No Python
  wake-up per millisecond (that loop missed 8-20 % of its ticks on 2 shared cores). The control streams
  use best-effort keep-last QoS in this mode (``interfaces.TopicSpec.qos`` says why); stale targets put the
  robot in a damped hold.
"""
from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from style_msgs.msg import FootContacts, JointTargets, RobotState
from style_msgs.srv import Perturb, ResetSim

from g1_robot import CONTROL_PERIOD_S
from styleg1_common.geometry import xyzw_to_wxyz
from styleg1_ros.interfaces import CLOCK_MODES, TOPICS
from styleg1_ros.messages import (ground_truth_messages, reference_from_msg, robot_description_msg, state_messages,
                                  tf_message)
from styleg1_ros.params import declare_options, option
from styleg1_ros.realtime import (RT_PRIORITY_HELP, parse_priority, percentiles_ms, raise_thread_priority,
                                   robot_side_placement, write_stats)
from styleg1_ros.run import Spin, run_node
from g1_robot.model import ModelConfig
from g1_sim_bridge.pacing import PhysicsThread, WallClockAnchor
from g1_sim_bridge.sim import G1Sim, InvalidPose, InvalidTargets, SimConfig



class TickStats:
    """How well the realtime physics holds the wall clock.

    For every physics step the bridge knows when it was due (t0 + k dt) and when the state that contains it
    was published; the *period error* of a 20 ms publication is |actual interval - 20 ms|. A PD step is
    *missed* when the physics reached it more than one PD period after it was due, i.e. a state or a
    target application would have been at least one step late.
    """

    def __init__(self) -> None:
        self.period_errors: list[float] = []   # s, |interval between state publications - control period|
        self.lag: list[float] = []             # s, wall time past the due time of the last step of each chunk
        self.steps = 0
        self.missed = 0
        self._last_pub: float | None = None

    def chunk(self, n_steps: int, lateness_s: float, dt: float) -> None:
        """n physics steps taken in one call; the last of them was due ``lateness_s`` ago."""
        self.steps += n_steps
        self.lag.append(lateness_s)
        if lateness_s > dt:
            # every step of the chunk that was due more than one period before this call
            self.missed += min(n_steps, int(lateness_s / dt))

    def published(self, wall: float, period: float) -> None:
        if self._last_pub is not None:
            self.period_errors.append(abs((wall - self._last_pub) - period))
        self._last_pub = wall

    def summary(self) -> dict:
        if not self.steps:
            return {"ticks": 0}
        pe = percentiles_ms(self.period_errors)
        lag = percentiles_ms(self.lag)
        return {"ticks": self.steps, "missed": self.missed, "missed_fraction": self.missed / self.steps,
                "p50_ms": pe.get("p50_ms"), "p99_ms": pe.get("p99_ms"), "max_ms": pe.get("max_ms"),
                "publications": pe.get("n", 0) + 1,
                "lag_p50_ms": lag.get("p50_ms"), "lag_p99_ms": lag.get("p99_ms"), "lag_max_ms": lag.get("max_ms")}


def apply_reset(sim: G1Sim, req: ResetSim.Request) -> str:
    """Serve a ResetSim request on a simulator (this bridge, and the simulated robot behind Unitree's topics);
    InvalidPose / ValueError when refused. Returns what was done."""
    if req.mode == ResetSim.Request.MODE_DEFAULT:
        sim.reset_default()
    elif req.mode == ResetSim.Request.MODE_POSE:
        p, o = req.root_pose.position, req.root_pose.orientation
        sim.reset([p.x, p.y, p.z], xyzw_to_wxyz([o.x, o.y, o.z, o.w]), req.joint_positions,
                  joint_names=list(req.joint_names) or None, place_on_ground=req.place_on_ground)
    elif req.mode == ResetSim.Request.MODE_REFERENCE_FRAME:
        pose = reference_from_msg(req.reference, min_frames=1).frame_pose(req.frame)
        sim.reset(pose.root_pos, pose.root_quat_wxyz, pose.joint_pos, joint_vel=pose.joint_vel,
                  root_lin_vel=pose.root_lin_vel, root_ang_vel=pose.root_ang_vel, place_on_ground=req.place_on_ground)
    else:
        raise InvalidPose(f"unknown reset mode {req.mode}")
    if req.randomize:
        sim.randomize(int(req.seed))
    return f"reset to mode {req.mode}" + (f", randomization seed {req.seed}" if req.randomize else "")


def apply_perturb(sim: G1Sim, req: Perturb.Request, res: Perturb.Response, log) -> Perturb.Response:
    try:
        sim.push([req.force.x, req.force.y, req.force.z], [req.torque.x, req.torque.y, req.torque.z],
                 req.duration_s, req.body)
    except ValueError as e:
        res.success, res.message = False, f"perturbation refused: {e}"
        log.error(res.message)
        return res
    res.success, res.message = True, f"pushing {req.body or 'pelvis'} for {req.duration_s:.2f} s"
    return res


@dataclass
class BridgeOptions:
    """The bridge's ROS parameters (``--ros-args -p name:=value`` or ``--params-file``)."""

    mode: str = option("lockstep", "clock mode", choices=CLOCK_MODES)
    pd_rate: float = option(1000.0, "PD / physics rate, Hz", lo=100.0, hi=10000.0)
    control_period: float = option(CONTROL_PERIOD_S, "s: advanced per command (lockstep), state publication period "
                                   "(realtime), and the simulator's stale-target period", lo=0.001, hi=1.0)
    gain_set: str = option("stiff", "default PD gains (robot table gain set)")
    randomize_seed: int = option(-1, ">= 0: domain randomisation draw", lo=-1, hi=2**31 - 1)
    rt_priority: str = option("auto", RT_PRIORITY_HELP.format(thread="physics"), dynamic=True)
    cpus: list[int] = option([], "pin the bridge process to these CPUs (empty: no pinning)")
    stats_out: Path | None = option(None, "write loop timing / CPU figures (JSON) at exit")
    lockstep_speed: float = option(0.0, "lockstep: advance the clock at most this many times faster than the wall "
                                   "clock (0: as fast as the controller answers; 1: at the robot's pace, to watch it or "
                                   "change its style live while it still walks)", lo=0.0, hi=1000.0)


class G1BridgeNode(Node):
    SUBSTEP_WAKE = 5  # PD steps between wake-ups of the realtime physics thread
    WAKE_MARGIN_S = 5e-5

    def __init__(self):
        super().__init__("g1_sim_bridge")
        args = self.args = declare_options(self, BridgeOptions)
        self.rt_priority = parse_priority(str(args.rt_priority))
        self.lock = threading.RLock()
        self.sim = G1Sim(SimConfig(model=ModelConfig(timestep=1.0 / args.pd_rate, gain_set=args.gain_set),
                                   control_period=args.control_period))
        if args.randomize_seed >= 0:
            self.sim.randomize(args.randomize_seed)
        qos = lambda name: TOPICS[name].qos(args.mode)  # noqa: E731
        pub = lambda cls, name: self.create_publisher(cls, name, qos(name))  # noqa: E731
        self.pub_state = pub(RobotState, "/g1/state")
        self.pub_js = pub(JointState, "/g1/joint_states")
        self.pub_imu = pub(Imu, "/g1/imu")
        self.pub_gt = pub(Odometry, "/g1/ground_truth")
        self.pub_contacts = pub(FootContacts, "/g1/contacts")
        self.pub_clock = pub(Clock, "/clock")
        self.pub_tf = pub(TOPICS["/tf"].msg_class(), "/tf")
        self.pub_description = pub(TOPICS["/robot_description"].msg_class(), "/robot_description")
        self.pub_description.publish(robot_description_msg())
        self.create_subscription(JointTargets, "/g1/joint_targets", self.on_targets, qos("/g1/joint_targets"))
        self.create_service(ResetSim, "/g1/reset", self.on_reset)
        self.create_service(Perturb, "/g1/perturb", self.on_perturb)
        self.commands = 0
        self.reset_count = 0  # served /g1/reset calls, stamped into every state (RobotState.reset_count)
        self.rejected = 0
        self._commands_since_reset = 0
        self._last_error_log = 0.0
        self.tick_stats = TickStats()
        self.clock = WallClockAnchor(self.sim.dt)  # realtime: the sim step tied to a wall time (pacing.py)
        self._published_wall: dict[int, float] = {}  # sim step of a published state -> its wall time
        self.state_to_command: list[float] = []      # s, state publication -> the command answering it arrives
        self.state_to_command_at: list[float] = []   # monotonic time of each arrival
        self._publish_every = max(1, round(args.control_period / self.sim.dt))
        self.crashed = False
        self.stale_answers = 0  # lockstep commands that answered an older state (applied, not stepped)
        self.physics = PhysicsThread(self._realtime_loop, realtime=args.mode == "realtime")
        self._stop = self.physics.stop_event
        if args.mode == "lockstep":
            # Until a controller answers, re-send the initial state so a late joiner can start the loop.
            self.create_timer(0.25, self._announce)
            self.publish_all()
        self.get_logger().info(
            f"G1 bridge up: mode={args.mode}, PD {args.pd_rate:.0f} Hz, gains '{args.gain_set}', "
            f"randomization seed {args.randomize_seed}")

    # ------------------------------------------------------------------ inputs
    def on_targets(self, msg: JointTargets) -> None:
        arrived = time.perf_counter()
        with self.lock:
            if self.args.mode == "realtime":
                # the targets act from the step they arrived on: bring the physics up to now first
                self._catch_up(arrived)
                stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                if stamp > self.sim.sim_time + 0.1:
                    # answers a state of the clock before the last reset (in flight while it happened): a
                    # command for a robot that is no longer in that pose
                    self.stale_answers += 1
                    return
                stamp_step = int(round(stamp / self.sim.dt))
                sent = self._published_wall.get(stamp_step)
                if sent is not None and self.commands > 0:
                    self.state_to_command.append(arrived - sent)
                    self.state_to_command_at.append(time.monotonic())
            try:
                self.sim.set_targets(msg.positions, msg.velocities, msg.kp, msg.kd,
                                     list(msg.joint_names) or None, msg.sequence)
            except InvalidTargets as e:
                self.rejected += 1
                self.get_logger().error(f"rejected joint targets (seq {msg.sequence}): {e}")
                if self.args.mode == "lockstep":
                    self.publish_all()  # answer so a lockstep controller is not left waiting
                return
            if self.commands == 0:
                # loop figures cover the commanded trial, not the start-up of the other processes
                self.tick_stats = TickStats()
                self.state_to_command = []
                self.state_to_command_at = []
                self.physics.restart_clock()
            self.commands += 1
            self._commands_since_reset += 1
            if self.args.mode == "lockstep":
                stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                if stamp > 0.0 and stamp < self.sim.sim_time - 1e-6:
                    # Answers an older state (a controller's stale-state hold while our last state was in
                    # flight, or a second answer to a re-announced state): the targets apply, but only the
                    # answer to the latest state advances the clock, so DDS delays cannot change the motion.
                    self.stale_answers += 1
                    return
                self.sim.advance(self.args.control_period)
                self._log_events()
                self._pace()
                self.publish_all()

    def on_reset(self, req: ResetSim.Request, res: ResetSim.Response) -> ResetSim.Response:
        with self.lock:
            try:
                res.message = apply_reset(self.sim, req)
            except (InvalidPose, ValueError) as e:
                res.success, res.message = False, f"reset refused: {e}"
                self.get_logger().error(res.message)
                return res
            self._commands_since_reset = 0
            self.reset_count += 1
            self._reanchor(time.perf_counter())
            res.success, res.reset_count = True, self.reset_count
            self.get_logger().info(res.message)
            self.publish_all()
            return res

    def on_perturb(self, req: Perturb.Request, res: Perturb.Response) -> Perturb.Response:
        with self.lock:
            return apply_perturb(self.sim, req, res, self.get_logger())

    # ------------------------------------------------------------------ outputs
    def _announce(self) -> None:
        with self.lock:
            if self._commands_since_reset == 0:
                self.publish_all()

    def _log_events(self) -> None:
        log = self.get_logger()
        for ev in self.sim.drain_events():
            if ev.startswith("OK"):
                log.info(ev)
            else:
                log.warning(ev)

    def publish_all(self) -> None:
        st = self.sim.state()
        gt = self.sim.ground_truth()
        msg, js, imu = state_messages(st.sim_time, st.joint_pos, st.joint_vel, st.joint_effort, st.imu_quat_wxyz,
                                      st.imu_gyro, st.imu_acc, status=int(st.status), status_text=st.status_text,
                                      sim_step=st.sim_step, last_target_sequence=st.last_target_sequence,
                                      reset_count=self.reset_count)
        self.pub_state.publish(msg)
        self.pub_js.publish(js)
        self.pub_imu.publish(imu)
        od, fc = ground_truth_messages(st.sim_time, gt.base_pos, gt.base_quat_wxyz, *gt.twist_body, gt.foot_contact,
                                       gt.foot_force)
        self.pub_gt.publish(od)
        self.pub_contacts.publish(fc)
        # the links as they are (simulator truth, not the noisy sensors), for RViz / Foxglove
        self.pub_tf.publish(tf_message(st.sim_time, self.sim.data.qpos[self.sim.idx.qpos_adr], gt.base_pos,
                                       gt.base_quat_wxyz))
        self.pub_clock.publish(Clock(clock=msg.header.stamp))

    # ------------------------------------------------------------------ realtime loop
    def _realtime_loop(self) -> None:
        self.get_logger().info(f"physics thread: {raise_thread_priority(self.rt_priority)}")
        try:
            self._paced_steps()
        except Exception as e:  # noqa: BLE001 - the loop must not die silently
            self.get_logger().fatal(f"physics loop crashed: {type(e).__name__}: {e}")
            self.crashed = True
            self._stop.set()

    def _pace(self) -> None:
        """Lockstep at ``lockstep_speed``: hold the next state back until the wall clock has caught up with it."""
        speed = self.args.lockstep_speed
        if speed <= 0.0:
            return
        now = time.perf_counter()
        anchor = getattr(self, "_pace_anchor", None)
        if anchor is None or self._commands_since_reset <= 1 or self.sim.sim_time < anchor[1]:
            self._pace_anchor = (now, self.sim.sim_time)
            return
        wait = anchor[0] + (self.sim.sim_time - anchor[1]) / speed - now
        if wait > 0.0:
            time.sleep(wait)
        elif wait < -0.5:
            self._pace_anchor = (now, self.sim.sim_time)  # fell behind (a slow controller): do not race to catch up

    def _reanchor(self, now: float) -> None:
        """Tie the current sim step to the wall time ``now`` (start, reset, or after a long stall)."""
        self.clock.anchor(now, self.sim.step_count)
        self._published_wall.clear()

    def _catch_up(self, now: float) -> None:
        """Step the physics to the step due at wall time ``now``: in C, one call per stretch between two
        state publications (which happen at every multiple of the control period the physics passes)."""
        if not self.clock.anchored:
            return
        behind = self.clock.stalled(now, self.sim.step_count)
        if behind:
            # the machine stalled for longer than a blink: re-anchor instead of sprinting to catch up
            self.get_logger().warning(f"physics fell {behind * 1e3:.0f} ms behind the wall clock: re-anchoring")
            self._reanchor(now)
            return
        due = self.clock.due(now)
        every = self._publish_every
        while self.sim.step_count < due:
            start = self.sim.step_count
            stop = min(due, self.clock.next_multiple(start, every))
            lateness = now - self.clock.wall_of(stop)
            self.sim.step(stop - start)
            if self.sim.step_count < start:  # the simulator reset itself (blow-up): restart the clock there
                self._reanchor(time.perf_counter())
                self._log_events()
                self.publish_all()
                return
            self.tick_stats.chunk(stop - start, lateness, self.sim.dt)
            if self.sim.step_count % every == 0:
                self._log_events()
                self.publish_all()
                wall = time.perf_counter()
                self.tick_stats.published(wall, self.args.control_period)
                self._published_wall[self.sim.step_count] = wall
                if len(self._published_wall) > 64:
                    for k in sorted(self._published_wall)[:-32]:
                        del self._published_wall[k]

    def _paced_steps(self) -> None:
        """Wake every ``SUBSTEP_WAKE`` PD steps (5 ms) and step the physics up to the wall clock: the stretch
        left at a publication is short, so the state goes out close to its due time (stepping a whole 20 ms
        period at the publication boundary made the publication jitter ~1.5 ms at p99)."""
        with self.lock:
            self._reanchor(time.perf_counter())
        wake_every = max(1, min(self._publish_every, self.SUBSTEP_WAKE))
        while not self._stop.is_set():
            with self.lock:
                # just after the step is due: a wake-up a hair early would floor to the step before and leave
                # the publication for the next wake-up
                wake_at = self.clock.wall_of(self.clock.next_multiple(self.sim.step_count, wake_every)) \
                    + self.WAKE_MARGIN_S
            delay = wake_at - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
            with self.lock:
                self._catch_up(time.perf_counter())

    def start(self) -> None:
        self.physics.start()

    def stop(self) -> dict:
        wall, cpu_share = self.physics.stop()
        stats = {
            "mode": self.args.mode, "wall_s": wall, "sim_time_s": self.sim.sim_time,
            "stale_answers": self.stale_answers,
            "cpu_share": cpu_share,
            "commands": self.commands, "rejected": self.rejected, "ticks": self.tick_stats.summary(),
            "state_to_command": percentiles_ms(self.state_to_command),
            # (monotonic arrival time s, latency ms) of each: a run's report takes the trial's window from them
            "state_to_command_samples": [[round(t, 4), round(1e3 * d, 3)]
                                         for t, d in zip(self.state_to_command_at, self.state_to_command)],
        }
        return stats


def main(argv: list[str] | None = None) -> int:
    def build(_args) -> Spin:
        node = G1BridgeNode()
        notes, setup = robot_side_placement(node.args.cpus or None, node.rt_priority) \
            if node.args.mode == "realtime" else ([], None)
        node.start()

        def on_stop() -> int:
            stats = node.stop()
            node.get_logger().info(f"bridge stopping: {json.dumps(stats)}")
            write_stats(node.args.stats_out, stats)
            return 1 if node.crashed else 0
        return Spin([(node, SingleThreadedExecutor())], alive=lambda: not node.crashed, on_stop=on_stop, notes=notes,
                    thread_setup=(setup,))
    return run_node("g1_sim_bridge", build, argv)


if __name__ == "__main__":
    raise SystemExit(main())
