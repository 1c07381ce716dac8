"""The hardware bridge: a Unitree G1's ``lowstate`` / ``lowcmd`` behind the same topics as the simulated bridge.

The rest of the graph does not change: ``/g1/state``, ``/g1/joint_states`` and ``/g1/imu`` come out at the control
period of the robot's clock (``LowState.tick``), ``/g1/joint_targets`` go in, in the robot table's joint order.
Between the two sits the safety state machine (``g1_hw_bridge.safety``): every ``lowcmd`` is what it allows,
clamped, CRC-signed, with ``mode_machine`` echoed from the latest ``lowstate``; a ``lowstate`` whose CRC does not
match its contents is refused (counted, never used). Phases are asked for on ``/g1/hw/phase``; the machine's phase,
its last fault and the link figures go out on ``/diagnostics`` (``diagnostic_msgs``, as rqt_robot_monitor reads
them) at 2 Hz and on every change.

Two clock modes:
- realtime (a real robot): in POLICY each new target goes out as a ``lowcmd`` the moment it arrives, once per
  control period, as Unitree's own Python deployment of RL policies does (``unitree_rl_gym`` ``deploy_real``:
  one ``LowCmd`` per policy step, the motor drivers run the PD law and hold the last command in between); a thread
  sends at ``lowcmd_rate`` (default: the control rate, 50 Hz) whenever no command went out for a period — the
  stand-up, hold and damping streams, and a policy that is late. The ``lowstate`` age is checked on every command
  against ``stale_s`` (3 control periods: 60 ms) -> damping. (A 500 Hz Python loop, what Unitree's C++ examples
  run, did not hold its 6 ms stale rule on 2 shared cores: gaps of ~10 ms at p99.)
- lockstep (sim-to-sim only, against ``g1_sim_bridge.unitree_sim`` in lockstep): one ``lowcmd`` per ``lowstate``,
  and at each control-period boundary in POLICY the bridge waits for the targets answering that state, so a
  trial is as deterministic as on the direct bridge. In DAMPING / HOLD the simulated time stands still (one
  command is sent on entering them, so the stream records the change), as a lockstep world waits for its
  controller.

``dry_run`` computes every command and publishes it on ``lowcmd/dry_run`` instead of ``lowcmd``: a check against a
live robot's ``lowstate`` that commands nothing. ``/g1/reset`` exists only in front of a simulator
(``sim_reset``): it is forwarded to the simulated robot's ``/g1/sim/reset``, and the machine then holds the
placed pose, or goes on to POLICY (``policy_on_reset``, the trial runner's path); on a real robot it is refused.
"""
from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from style_msgs.msg import JointTargets
from style_msgs.srv import ResetSim, SetPhase
from unitree_hg.msg import LowCmd, LowState

from g1_robot import CONTROL_PERIOD_S, JOINT_NAMES, NUM_JOINTS
from g1_hw_bridge.safety import Phase, SafetyConfig, SafetyStateMachine
from styleg1_ros.interfaces import CLOCK_MODES, TOPICS
from styleg1_ros.messages import robot_description_msg, state_messages, tf_message
from styleg1_ros.params import declare_options, option
from styleg1_ros.realtime import (RT_PRIORITY_HELP, parse_priority, percentiles_ms, raise_thread_priority,
                                   robot_side_placement, write_stats)
from styleg1_ros.run import Spin, run_node
from unitree_lowlevel.cdr import LowCmdCodec, LowStateCodec

# RobotState.status per phase: the tracker ends a trial on SAFETY_STOP, and reads HOLD as a bridge not taking its
# targets (the simulated bridge's stale hold)
STATUS_OK, STATUS_HOLD, STATUS_SAFETY_STOP = 0, 1, 4


@dataclass
class HwBridgeOptions:
    """The hardware bridge's ROS parameters (``--ros-args -p name:=value`` or ``--params-file``)."""

    mode: str = option("realtime", "realtime (a robot) or lockstep (sim-to-sim against the simulated robot "
                       "in lockstep only)", choices=CLOCK_MODES)
    lowcmd_rate: float = option(1.0 / CONTROL_PERIOD_S, "Hz: the lowcmd stream when no policy target is new "
                                "(realtime); a new policy target is sent at once", lo=10.0, hi=2000.0)
    control_period: float = option(CONTROL_PERIOD_S, "s of robot time between /g1/state publications",
                                   lo=0.002, hi=1.0)
    dry_run: bool = option(False, "publish every command on lowcmd/dry_run instead of lowcmd (commands nothing)")
    sim_reset: bool = option(False, "a simulated robot is behind lowstate: forward /g1/reset to /g1/sim/reset")
    policy_on_reset: bool = option(True, "with sim_reset: a served reset goes on to POLICY (else HOLD the pose)")
    stand_up_s: float = option(3.0, "s: the stand-up interpolation to the default pose", lo=0.1, hi=30.0)
    max_tilt_rad: float = option(0.8, "pelvis tilt beyond which the motors are damped", lo=0.05, hi=1.5)
    stale_s: float = option(3 * CONTROL_PERIOD_S, "s: lowstate older than this -> damping (3 control periods)",
                            lo=0.002, hi=1.0)
    policy_timeout_s: float = option(0.1, "no policy target for this long -> HOLD", lo=0.01, hi=5.0)
    damping_kd: float = option(8.0, "kd of the damping phase (kp 0)", lo=0.0, hi=20.0)
    gain_set: str = option("stiff", "gains of stand-up and hold (robot table gain set)")
    rt_priority: str = option("auto", RT_PRIORITY_HELP.format(thread="lowcmd"), dynamic=True)
    cpus: list[int] = option([], "pin the bridge process to these CPUs (empty: no pinning)")
    stats_out: Path | None = option(None, "write link / latency / CPU figures (JSON) at exit")


class HwBridgeNode(Node):
    def __init__(self) -> None:
        super().__init__("g1_hw_bridge")
        a = self.args = declare_options(self, HwBridgeOptions)
        self.safety = SafetyStateMachine(SafetyConfig(stale_s=a.stale_s,
                                                      max_tilt_rad=a.max_tilt_rad, damping_kd=a.damping_kd,
                                                      stand_up_s=a.stand_up_s, gain_set=a.gain_set,
                                                      policy_timeout_s=a.policy_timeout_s))
        self.lock = threading.RLock()
        self.lockstep = a.mode == "lockstep"
        self.state_every_ms = max(1, round(a.control_period * 1e3))
        # lowstate and lowcmd travel as serialized bytes (raw subscription, bytes published): decoding a LowState into
        # rclpy's message objects cost ~440 us, a fifth of a core at 500 Hz (unitree_lowlevel.cdr)
        self.state_codec, self.cmd_codec = LowStateCodec(), LowCmdCodec()
        self.mode_machine = 0
        self.epoch = 0               # the simulated robot's reset epoch that states must carry (sim_reset)
        self.reset_count = 0
        self.view = None             # the newest accepted LowStateView
        self.last_key: tuple[int, int] | None = None  # (epoch, tick) of the newest lowstate answered
        self._period_index: int | None = None         # control period of the newest /g1/state
        self.waiting_tick: int | None = None          # lockstep: the state whose targets we wait for
        self.last_sent_phase: Phase | None = None
        self.sequence = 0            # JointTargets.sequence of the newest accepted targets
        self._placed_pending: bool | None = None  # a served reset waits for its first state (policy after?)
        self._announced_at = -1      # lowcmds sent when the last announcement was made
        # figures
        self.crc_errors = 0
        self.stale_epoch = 0
        self.lowcmds = 0
        self.lowstates = 0
        self.refused_targets = 0
        self.state_to_lowcmd: list[float] = []  # s: /g1/state published -> first lowcmd carrying its answer
        self.state_to_lowcmd_at: list[float] = []  # monotonic time of each such lowcmd
        self.lowcmd_gaps: list[float] = []      # s between lowcmds (realtime): the command stream's period
        self._last_send: float | None = None
        self.lowstate_gaps: list[float] = []    # s between lowstate arrivals (realtime): the link's jitter
        self._last_arrival: float | None = None
        self._state_wall: dict[int, float] = {}
        self._answer_wall: float | None = None  # publication wall time of the state the pending targets answer
        self._t_start_wall, self._t_start_cpu = time.monotonic(), time.process_time()
        self._stop = threading.Event()

        # the 500 Hz data path on a single-threaded executor of its own (rclpy's multi-threaded one costs
        # milliseconds per callback); services, whose reset waits for the simulated robot's answer, on a second
        # node with a multi-threaded executor, so the data path never waits behind them
        qos = lambda name: TOPICS[name].qos(a.mode)  # noqa: E731
        self.create_subscription(LowState, "lowstate", self.on_lowstate, qos("lowstate"), raw=True)
        self.create_subscription(JointTargets, "/g1/joint_targets", self.on_targets, qos("/g1/joint_targets"))
        # lowcmd is written reliable (keep last 1 in realtime): a reliable writer matches a robot's reader of
        # either reliability, a best-effort one would not match a reliable reader at all
        cmd_qos = qos("lowcmd") if self.lockstep else QoSProfile(
            depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE)
        self.pub_lowcmd = self.create_publisher(LowCmd, "lowcmd/dry_run" if a.dry_run else "lowcmd", cmd_qos)
        self.pub_state = self.create_publisher(type_of("/g1/state"), "/g1/state", qos("/g1/state"))
        self.pub_js = self.create_publisher(type_of("/g1/joint_states"), "/g1/joint_states", qos("/g1/joint_states"))
        self.pub_imu = self.create_publisher(type_of("/g1/imu"), "/g1/imu", qos("/g1/imu"))
        # the robot for RViz / Foxglove: the URDF and the joints' transforms below the pelvis (a robot has no
        # world pose of its own; a simulator publishes world -> pelvis)
        self.pub_tf = self.create_publisher(type_of("/tf"), "/tf", TOPICS["/tf"].qos())
        self.pub_description = self.create_publisher(type_of("/robot_description"), "/robot_description",
                                                     TOPICS["/robot_description"].qos())
        self.pub_description.publish(robot_description_msg())
        if self.lockstep:
            self.create_timer(0.25, self._announce)
        self.service_node = Node("g1_hw_bridge_services")
        services = ReentrantCallbackGroup()
        sn = self.service_node
        self.pub_diag = sn.create_publisher(DiagnosticArray, "/diagnostics", TOPICS["/diagnostics"].qos())
        sn.create_service(SetPhase, "/g1/hw/phase", self.on_phase, callback_group=services)
        sn.create_service(ResetSim, "/g1/reset", self.on_reset, callback_group=services)
        self.sim_reset_client = sn.create_client(ResetSim, "/g1/sim/reset", callback_group=services) \
            if a.sim_reset else None
        sn.create_timer(0.5, self.publish_diagnostics, callback_group=services)
        self.sender = None if self.lockstep else threading.Thread(target=self._send_loop, name="lowcmd", daemon=True)
        self.get_logger().info(
            f"G1 hardware bridge up: mode={a.mode}, lowcmd on every policy target and at {a.lowcmd_rate:.0f} Hz "
            f"otherwise, stale lowstate after {a.stale_s * 1e3:.0f} ms"
            f"{' (DRY RUN: lowcmd/dry_run, nothing is sent to the robot)' if a.dry_run else ''}, "
            f"phase {self.safety.phase.name}, /g1/reset {'-> /g1/sim/reset' if a.sim_reset else 'refused (real robot)'}")

    # ------------------------------------------------------------------ clock
    def _now(self) -> float:
        """The safety machine's clock: the wall clock on a robot, the robot's own clock in lockstep."""
        if self.lockstep:
            return self.view.t if self.view is not None else 0.0
        return time.monotonic()

    # ------------------------------------------------------------------ inputs
    def on_lowstate(self, raw: bytes) -> None:
        with self.lock:
            try:
                v, crc_ok = self.state_codec.decode(raw)
            except ValueError as e:  # not a LowState's bytes: refused like a wrong CRC
                v, crc_ok = None, False
                self.get_logger().error(f"lowstate refused: {e}")
            if not crc_ok:
                self.crc_errors += 1
                if self.crc_errors in (1, 10, 100) or self.crc_errors % 1000 == 0:
                    self.get_logger().error(f"lowstate with a wrong CRC refused ({self.crc_errors} so far)")
                return
            now = time.monotonic()
            if not self.lockstep:
                if self._last_arrival is not None and len(self.lowstate_gaps) < 1_000_000:
                    self.lowstate_gaps.append(now - self._last_arrival)
                self._last_arrival = now
            if self.args.sim_reset and v.epoch < self.epoch:
                self.stale_epoch += 1  # a state of the pose a reset replaced, in flight while it happened
                return
            key = (v.epoch, v.tick)
            new = key != self.last_key
            self.last_key = key
            self.lowstates += 1
            self.view, self.mode_machine = v, v.mode_machine
            self._apply_placed()
            before = self.safety.phase
            self.safety.on_state(self._now(), v.q, v.dq, v.tau_est, v.quat_wxyz)
            stopped = before == Phase.POLICY and self.safety.phase == Phase.DAMPING
            # the first state of each control period of the robot's clock goes out on /g1/state (in realtime
            # ticks need not land on multiples of the period)
            period_index = v.tick // self.state_every_ms
            boundary = new and period_index != self._period_index
            if boundary or (stopped and self.lockstep):
                # (a fault mid-period in lockstep: the controller waiting for the next period hears SAFETY_STOP now)
                self._period_index = period_index
                self.publish_state()
            elif self.lockstep and not new and self.waiting_tick == v.tick:
                self.publish_state()  # the simulated robot said it again: so do we (a late controller)
            if not self.lockstep or not new:
                self._phase_changed()
                return
            phase = self.safety.phase
            if phase == Phase.POLICY and boundary:
                self.waiting_tick = v.tick  # the answer to this state moves the world on
            elif phase in (Phase.POLICY, Phase.STAND_UP) or phase != self.last_sent_phase:
                self.send_command()
            self._phase_changed()

    def on_targets(self, msg: JointTargets) -> None:
        arrived = time.perf_counter()
        with self.lock:
            q = np.asarray(msg.positions, dtype=np.float64)
            kp, kd = np.asarray(msg.kp, dtype=np.float64), np.asarray(msg.kd, dtype=np.float64)
            names = list(msg.joint_names)
            if names and names != list(JOINT_NAMES):
                try:
                    ix = [JOINT_NAMES.index(n) for n in names]
                except ValueError as e:
                    ix = None
                    self.get_logger().error(f"joint targets with an unknown joint: {e}")
                if ix is None or len(set(ix)) != NUM_JOINTS or len(q) != NUM_JOINTS:
                    q = np.full(1, np.nan)  # malformed: the machine refuses it (-> damping)
                else:
                    order = np.argsort(ix)
                    q = q[order]
                    kp, kd = (g[order] if len(g) == NUM_JOINTS else g for g in (kp, kd))
            if self.safety.phase != Phase.POLICY:
                return  # only POLICY takes targets; HOLD / STAND_UP / DAMPING ignore them
            if not self.safety.on_targets(self._now(), q, kp, kd):
                self.refused_targets += 1
                self.get_logger().error(f"joint targets (seq {msg.sequence}) refused: {self.safety.reason}")
                if self.lockstep:
                    self.waiting_tick = None
                    self.send_command()   # the damping command, recorded
                    self.publish_state()  # SAFETY_STOP reaches the controller, which is waiting
                self._phase_changed()
                return
            self.sequence = int(msg.sequence)
            stamp_ms = round((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9) * 1e3)
            self._answer_wall = self._state_wall.get(stamp_ms)
            if self._answer_wall is not None and arrived < self._answer_wall:
                self._answer_wall = None
            if self.lockstep and self.waiting_tick is not None and \
                    (stamp_ms == self.waiting_tick or (msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0)):
                self.waiting_tick = None
                self.send_command()
            elif not self.lockstep:
                self.send_command()  # the robot gets the policy's answer now, not at the stream's next tick

    def on_phase(self, req: SetPhase.Request, res: SetPhase.Response) -> SetPhase.Response:
        with self.lock:
            try:
                phase = Phase(int(req.phase))
            except ValueError:
                res.success, res.message, res.phase = False, f"unknown phase {req.phase}", int(self.safety.phase)
                return res
            ok, why = self.safety.request(phase, self._now())
            res.success, res.message, res.phase = ok, why, int(self.safety.phase)
            self.get_logger().info(f"phase request {phase.name}: {why}")
            if ok and self.lockstep and self.view is not None:
                # the lockstep world moves only with commands: start the new phase's stream
                self.waiting_tick = self.view.tick if phase == Phase.POLICY else None
                if phase != Phase.POLICY:
                    self.send_command()
                else:
                    self.publish_state()
            self._phase_changed()
            return res

    def on_reset(self, req: ResetSim.Request, res: ResetSim.Response) -> ResetSim.Response:
        if self.sim_reset_client is None:
            res.success = False
            res.message = ("reset refused: a real G1 cannot be placed by a service; stand it up (/g1/hw/phase "
                           "STAND_UP, then POLICY) and send the trial with reset_to_start false")
            return res
        if not self.sim_reset_client.wait_for_service(timeout_sec=10.0):
            res.success, res.message = False, "reset refused: /g1/sim/reset (the simulated robot) is not available"
            return res
        done = threading.Event()
        fut = self.sim_reset_client.call_async(req)
        fut.add_done_callback(lambda _f: done.set())
        if not done.wait(30.0) or fut.result() is None:
            res.success, res.message = False, "reset refused: /g1/sim/reset did not answer"
            return res
        r = fut.result()
        if not r.success:
            res.success, res.message = False, r.message
            return res
        with self.lock:
            # from now on only states of the new pose count (the simulated robot marks them with its epoch)
            self.epoch = int(r.reset_count)
            self.reset_count += 1
            self.last_key = None
            self._period_index = None
            self.waiting_tick = None
            self._state_wall.clear()
            self.view = None  # nothing is commanded until the placed pose has been measured
            self._placed_pending = self.args.policy_on_reset
            res.success, res.reset_count = True, self.reset_count
            res.message = f"{r.message} (through the hardware path)"
        return res

    # ------------------------------------------------------------------ outputs
    def send_command(self) -> None:
        if self.view is None:
            return  # never command a robot we have not heard from (mode_machine unknown)
        cmd = self.safety.command(self._now())
        self.pub_lowcmd.publish(self.cmd_codec.encode(cmd, self.mode_machine))
        self.lowcmds += 1
        if not self.lockstep:
            now = time.perf_counter()
            if self._last_send is not None and len(self.lowcmd_gaps) < 1_000_000:
                self.lowcmd_gaps.append(now - self._last_send)
            self._last_send = now
        self.last_sent_phase = self.safety.phase
        if self._answer_wall is not None:
            self.state_to_lowcmd.append(time.perf_counter() - self._answer_wall)
            self.state_to_lowcmd_at.append(time.monotonic())
            self._answer_wall = None

    def publish_state(self) -> None:
        v = self.view
        if v is None:
            return
        phase = self.safety.phase
        status = STATUS_OK if phase == Phase.POLICY else STATUS_HOLD if phase in (Phase.HOLD, Phase.STAND_UP) \
            else STATUS_SAFETY_STOP
        msg, js, imu = state_messages(v.t, v.q, v.dq, v.tau_est, v.quat_wxyz, v.gyro, v.acc, status=status,
                                      status_text=f"{phase.name}: {self.safety.reason}", sim_step=v.tick,
                                      last_target_sequence=self.sequence, reset_count=self.reset_count)
        self._state_wall[v.tick] = time.perf_counter()
        if len(self._state_wall) > 64:
            for k in sorted(self._state_wall)[:-32]:
                del self._state_wall[k]
        self.pub_state.publish(msg)
        self.pub_js.publish(js)
        self.pub_imu.publish(imu)
        self.pub_tf.publish(tf_message(v.t, v.q))

    def _announce(self) -> None:
        """Lockstep: while the world stands still (no command for a while), say the state again, so a late
        joiner (a recorder, a controller) gets it and can start the loop."""
        with self.lock:
            if self.lowcmds == self._announced_at:
                self.publish_state()
            self._announced_at = self.lowcmds

    def _phase_changed(self) -> None:
        if self.safety.phase != getattr(self, "_diag_phase", None):
            self._diag_phase = self.safety.phase
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        """The machine's phase and the link's figures; built and published under the lock, so two threads
        (the 2 Hz timer, a phase change) can never publish an older phase after a newer one."""
        with self.lock:
            phase, reason = self.safety.phase, self.safety.reason
            age = (time.monotonic() - self.safety.state_t) if (self.safety.state_t is not None and not self.lockstep) \
                else float("nan")
            values = {"phase": phase.name, "reason": reason, "faults": str(len(self.safety.faults)),
                      "last_fault": self.safety.faults[-1][1] if self.safety.faults else "",
                      "lowstate_age_ms": f"{age * 1e3:.1f}", "crc_errors": str(self.crc_errors),
                      "lowcmds": str(self.lowcmds), "lowstates": str(self.lowstates),
                      "refused_targets": str(self.refused_targets), "dry_run": str(self.args.dry_run).lower(),
                      "mode": self.args.mode}
            level = DiagnosticStatus.OK if phase in (Phase.POLICY, Phase.HOLD, Phase.STAND_UP) \
                else DiagnosticStatus.ERROR if reason.startswith("fault") else DiagnosticStatus.WARN
            st = DiagnosticStatus(name="g1_hw_bridge: safety", hardware_id="unitree_g1", level=level,
                                  message=f"{phase.name}: {reason}",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
            arr = DiagnosticArray(status=[st])
            arr.header.stamp = self.get_clock().now().to_msg()
            self.pub_diag.publish(arr)

    # ------------------------------------------------------------------ realtime stream
    def _send_loop(self) -> None:
        """The command stream's floor: a lowcmd whenever none went out for a period (stand-up, hold, damping, a late
        policy); in POLICY the policy's targets are sent as they arrive (``on_targets``)."""
        self.get_logger().info(f"lowcmd thread: {raise_thread_priority(parse_priority(str(self.args.rt_priority)))}")
        period = 1.0 / self.args.lowcmd_rate
        due = time.perf_counter()
        while not self._stop.is_set():
            due += period
            delay = due - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
            elif delay < -10 * period:
                due = time.perf_counter()  # a stall: carry on from now, never a burst of stale commands
            with self.lock:
                self._apply_placed()
                last = self._last_send
                # in POLICY the policy's targets are the clock: fill in only for one that is a quarter period late
                wait = 1.25 * period if self.safety.phase == Phase.POLICY else 0.9 * period
                if last is None or time.perf_counter() - last >= wait:
                    self.send_command()
                else:
                    due = last + wait - period  # wake when the newest command is `wait` old (due += period above)
                self._phase_changed()

    def _apply_placed(self) -> None:
        """After a served reset, the first state of the new pose: HOLD it, or go on to POLICY."""
        if self._placed_pending is not None and self.view is not None:
            policy, self._placed_pending = self._placed_pending, None
            self.safety.placed(self._now(), self.view.q, policy=policy)

    def start(self) -> None:
        if self.sender is not None:
            self.sender.start()

    def stop(self) -> dict:
        self._stop.set()
        if self.sender is not None and self.sender.is_alive():
            self.sender.join(timeout=2.0)
        wall = time.monotonic() - self._t_start_wall
        return {"mode": self.args.mode, "dry_run": self.args.dry_run, "wall_s": wall,
                "cpu_share": (time.process_time() - self._t_start_cpu) / max(wall, 1e-9),
                "lowcmds": self.lowcmds, "lowstates": self.lowstates, "crc_errors": self.crc_errors,
                "refused_targets": self.refused_targets, "stale_epoch_states": self.stale_epoch,
                "phase": self.safety.phase.name, "faults": [f"{t:.3f}: {w}" for t, w in self.safety.faults],
                "state_to_lowcmd": percentiles_ms(self.state_to_lowcmd),
                "state_to_lowcmd_samples": [[round(t, 4), round(1e3 * d, 3)]
                                            for t, d in zip(self.state_to_lowcmd_at, self.state_to_lowcmd)],
                "lowcmd_period": percentiles_ms(self.lowcmd_gaps), "lowcmd_rate_hz": self.args.lowcmd_rate,
                "stale_s": self.args.stale_s,
                # a command stream gap beyond 1.5 periods: a command the robot did not get in time
                "missed_lowcmds": int(np.sum(np.asarray(self.lowcmd_gaps) > 1.5 / self.args.lowcmd_rate)),
                "lowstate_gap": percentiles_ms(self.lowstate_gaps)}


def type_of(topic: str):
    return TOPICS[topic].msg_class()


def main(argv: list[str] | None = None) -> int:
    def build(_args) -> Spin:
        node = HwBridgeNode()
        notes, setup = ([], None) if node.lockstep else \
            robot_side_placement(node.args.cpus or None, parse_priority(str(node.args.rt_priority)))
        node.start()

        def on_stop() -> int:
            stats = node.stop()
            node.get_logger().info(f"hardware bridge stopping: {json.dumps(stats)}")
            write_stats(node.args.stats_out, stats)
            return 0
        return Spin([(node, SingleThreadedExecutor()), (node.service_node, MultiThreadedExecutor(num_threads=2))],
                    on_stop=on_stop, notes=notes, thread_setup=(setup, None))
    return run_node("g1_hw_bridge", build, argv)


if __name__ == "__main__":
    raise SystemExit(main())
