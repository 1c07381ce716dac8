"""A simulated G1 that speaks Unitree's low-level interface: the MuJoCo core behind ``lowcmd`` / ``lowstate``.

It stands where a real robot stands in the graph, so the hardware bridge (``g1_hw_bridge``) is exercised end to
end without one: each motor runs the driver's PD law from its ``LowCmd`` entry, tau = kp (q* - q) + kd (dq* - dq)
+ tau_ff, clipped to the effort limit (MuJoCo position actuators with the command's gains, at ``pd_rate``);
``mode 0`` is a motor without torque; a command whose CRC does not match is ignored, as the robot ignores it.
Between commands each motor holds the last ``LowCmd``'s targets and gains at the physics rate, as the G1's drivers
do, so the command rate (the hardware bridge's: once per control period) is measured as it would act on a robot;
no command for ``command_timeout_s`` holds the last pose with damping (``G1Sim``'s stale hold: a lost link in the
simulation, not a rule of the robot's). ``lowstate`` carries the joint encoders (table joint i in motor slot ``UNITREE_MOTOR_INDEX``), the
pelvis IMU, the millisecond ``tick`` since the last reset and, in ``reserve[0]``, the reset epoch.

What only a simulator has is on topics of its own, as on the direct bridge: ``/g1/ground_truth``,
``/g1/contacts`` and ``/clock`` every control period of simulated time, ``/g1/sim/reset`` (the ResetSim service;
the hardware bridge forwards ``/g1/reset`` to it) and ``/g1/perturb``.

Clock modes: lockstep (each ``lowcmd`` advances one ``lowstate`` period, 2 ms, and the new state goes out: the
hardware bridge in lockstep then makes a trial as repeatable as on the direct bridge), or realtime (physics
paced to the wall clock, ``lowstate`` at 500 Hz whether or not commands come, like the robot).
"""
from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from style_msgs.srv import Perturb, ResetSim
from unitree_hg.msg import LowCmd, LowState

from g1_robot import CONTROL_PERIOD_S
from g1_robot.model import ModelConfig
from g1_sim_bridge.node import apply_perturb, apply_reset
from g1_sim_bridge.pacing import PhysicsThread, WallClockAnchor
from g1_sim_bridge.sim import G1Sim, InvalidPose, InvalidTargets, SimConfig
from styleg1_common.geometry import rpy_from_wxyz
from styleg1_ros.interfaces import CLOCK_MODES, TOPICS
from styleg1_ros.messages import ground_truth_messages, tf_message, to_stamp
from styleg1_ros.params import declare_options, option
from styleg1_ros.realtime import (RT_PRIORITY_HELP, parse_priority, percentiles_ms, raise_thread_priority,
                                   robot_side_placement, write_stats)
from styleg1_ros.run import Spin, run_node
from unitree_lowlevel.cdr import LowCmdCodec, LowStateCodec

MODE_MACHINE = 5  # the machine type a simulated G1 reports; the bridge echoes whatever the robot sends


@dataclass
class UnitreeSimOptions:
    """The simulated robot's ROS parameters."""

    mode: str = option("lockstep", "clock mode", choices=CLOCK_MODES)
    pd_rate: float = option(1000.0, "PD / physics rate, Hz", lo=100.0, hi=10000.0)
    lowstate_rate: float = option(500.0, "Hz: lowstate stream (realtime) / the time one lowcmd advances (lockstep)",
                                  lo=50.0, hi=2000.0)
    truth_period: float = option(CONTROL_PERIOD_S, "s of simulated time between ground-truth publications",
                                 lo=0.002, hi=1.0)
    gain_set: str = option("stiff", "gains of the initial hold (robot table gain set)")
    command_timeout_s: float = option(0.25, "s without a lowcmd before the simulated motors hold with damping (the "
                                      "commands' targets are held until then)", lo=0.004, hi=10.0)
    randomize_seed: int = option(-1, ">= 0: domain randomisation draw", lo=-1, hi=2**31 - 1)
    rt_priority: str = option("auto", RT_PRIORITY_HELP.format(thread="physics"), dynamic=True)
    stats_out: Path | None = option(None, "write the link figures (JSON) at exit")


class UnitreeSimNode(Node):
    def __init__(self) -> None:
        super().__init__("unitree_sim")
        a = self.args = declare_options(self, UnitreeSimOptions)
        self.lock = threading.RLock()
        self.sim = G1Sim(SimConfig(model=ModelConfig(timestep=1.0 / a.pd_rate, gain_set=a.gain_set),
                                   control_period=1.0 / a.lowstate_rate,
                                   stale_periods=max(1, round(a.command_timeout_s * a.lowstate_rate))))
        self.clock = WallClockAnchor(self.sim.dt)  # realtime: the sim step tied to a wall time (pacing.py)
        if a.randomize_seed >= 0:
            self.sim.randomize(a.randomize_seed)
        self.steps_per_state = max(1, round(1.0 / (a.lowstate_rate * self.sim.dt)))
        self.truth_every = max(1, round(a.truth_period / self.sim.dt))
        qos = lambda name: TOPICS[name].qos(a.mode)  # noqa: E731
        self.pub_lowstate = self.create_publisher(LowState, "lowstate", qos("lowstate"))
        # serialized bytes both ways (unitree_lowlevel.cdr): no message objects at 500 Hz
        self.state_codec, self.cmd_codec = LowStateCodec(), LowCmdCodec()
        self.create_subscription(LowCmd, "lowcmd", self.on_lowcmd, qos("lowcmd"), raw=True)
        self.pub_gt = self.create_publisher(TOPICS["/g1/ground_truth"].msg_class(), "/g1/ground_truth",
                                            qos("/g1/ground_truth"))
        self.pub_contacts = self.create_publisher(TOPICS["/g1/contacts"].msg_class(), "/g1/contacts",
                                                  qos("/g1/contacts"))
        self.pub_clock = self.create_publisher(Clock, "/clock", qos("/clock"))
        self.pub_tf = self.create_publisher(TOPICS["/tf"].msg_class(), "/tf", qos("/tf"))
        self.create_service(ResetSim, "/g1/sim/reset", self.on_reset)
        self.create_service(Perturb, "/g1/perturb", self.on_perturb)
        self.epoch = 0
        self.commands = 0
        self.commands_since_reset = 0
        self._announced_at = -1
        self.pub_gaps: list[float] = []  # s between lowstate publications (realtime)
        self._last_pub: float | None = None
        self.crc_errors = 0
        self.refused = 0
        self.lowstates = 0
        self.physics = PhysicsThread(self._paced, realtime=a.mode == "realtime")
        self._stop = self.physics.stop_event
        if a.mode == "lockstep":
            self.create_timer(0.25, self._announce)
            self.publish_state()
        self.get_logger().info(f"simulated G1 behind lowcmd / lowstate up: mode={a.mode}, PD {a.pd_rate:.0f} Hz, "
                               f"lowstate {a.lowstate_rate:.0f} Hz")

    # ------------------------------------------------------------------ inputs
    def on_lowcmd(self, raw: bytes) -> None:
        with self.lock:
            try:
                cmd, crc_ok = self.cmd_codec.decode(raw)
            except ValueError:
                crc_ok = False
            if not crc_ok:
                self.crc_errors += 1  # the robot ignores a command it cannot verify
                return
            try:
                self.sim.set_targets(cmd.q, cmd.dq, cmd.kp, cmd.kd, tau=cmd.tau)
            except InvalidTargets as e:
                self.refused += 1
                self.get_logger().error(f"lowcmd refused: {e}")
                return
            self.commands += 1
            self.commands_since_reset += 1
            if self.args.mode == "lockstep":
                self._step(self.steps_per_state)

    def on_reset(self, req: ResetSim.Request, res: ResetSim.Response) -> ResetSim.Response:
        with self.lock:
            try:
                res.message = apply_reset(self.sim, req)
            except (InvalidPose, ValueError) as e:
                res.success, res.message = False, f"reset refused: {e}"
                self.get_logger().error(res.message)
                return res
            self.epoch += 1
            self.commands_since_reset = 0
            self.clock.anchor(time.perf_counter(), self.sim.step_count)
            res.success, res.reset_count = True, self.epoch
            self.get_logger().info(f"{res.message} (epoch {self.epoch})")
            self.publish_state()
            self.publish_truth()
            return res

    def on_perturb(self, req: Perturb.Request, res: Perturb.Response) -> Perturb.Response:
        with self.lock:
            return apply_perturb(self.sim, req, res, self.get_logger())

    # ------------------------------------------------------------------ outputs
    def _step(self, n: int) -> None:
        """n physics steps, with the truth topics at every truth period passed and the lowstate after."""
        while n > 0:
            k = min(n, self.truth_every - self.sim.step_count % self.truth_every)
            before = self.sim.step_count
            self.sim.step(k)
            n -= k
            if self.sim.step_count < before:  # the simulator reset itself (blow-up)
                for ev in self.sim.drain_events():
                    self.get_logger().warning(ev)
                break
            if self.sim.step_count % self.truth_every == 0:
                self.publish_truth()
        for ev in self.sim.drain_events():
            self.get_logger().info(ev) if ev.startswith("OK") else self.get_logger().warning(ev)
        self.publish_state()

    def publish_state(self) -> None:
        st = self.sim.state()
        tick = int(round(st.sim_time * 1e3))
        self.pub_lowstate.publish(self.state_codec.encode(
            tick, st.joint_pos, st.joint_vel, st.joint_effort, st.imu_quat_wxyz, st.imu_gyro, st.imu_acc,
            rpy=rpy_from_wxyz(st.imu_quat_wxyz), epoch=self.epoch, mode_machine=MODE_MACHINE))
        self.lowstates += 1
        if self.args.mode == "realtime":
            now = time.perf_counter()
            if self._last_pub is not None and len(self.pub_gaps) < 1_000_000:
                self.pub_gaps.append(now - self._last_pub)
            self._last_pub = now

    def publish_truth(self) -> None:
        gt = self.sim.ground_truth()
        od, fc = ground_truth_messages(gt.sim_time, gt.base_pos, gt.base_quat_wxyz, *gt.twist_body, gt.foot_contact,
                                       gt.foot_force)
        self.pub_gt.publish(od)
        self.pub_contacts.publish(fc)
        self.pub_tf.publish(tf_message(gt.sim_time, base_pos=gt.base_pos, base_quat_wxyz=gt.base_quat_wxyz))
        self.pub_clock.publish(Clock(clock=to_stamp(gt.sim_time)))

    def _announce(self) -> None:
        """Lockstep: while the world stands still (no command since the last call), say the state and the truth
        again, so a late joiner (the bridge, a recorder) gets them; a repeated state moves nothing."""
        with self.lock:
            if self.commands == self._announced_at:
                self.publish_state()
                self.publish_truth()
            self._announced_at = self.commands

    # ------------------------------------------------------------------ realtime
    def _paced(self) -> None:
        """Wake at every lowstate period of the wall clock, step the physics up to it, publish."""
        self.get_logger().info(f"physics thread: {raise_thread_priority(parse_priority(str(self.args.rt_priority)))}")
        with self.lock:
            self.clock.anchor(time.perf_counter(), self.sim.step_count)
        while not self._stop.is_set():
            with self.lock:
                wake = self.clock.wall_of(self.clock.next_multiple(self.sim.step_count, self.steps_per_state))
            delay = wake - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
            with self.lock:
                now = time.perf_counter()
                behind = self.clock.stalled(now, self.sim.step_count)
                if behind:
                    self.get_logger().warning(f"physics fell {behind * 1e3:.0f} ms behind the wall clock: "
                                              f"re-anchoring")
                    self.clock.anchor(now, self.sim.step_count)
                    continue
                due = self.clock.due(now)
                if due > self.sim.step_count:
                    self._step(due - self.sim.step_count)

    def start(self) -> None:
        self.physics.start()

    def stop(self) -> dict:
        _, cpu_share = self.physics.stop()
        return {"mode": self.args.mode, "sim_time_s": self.sim.sim_time, "lowcmds": self.commands,
                "lowstates": self.lowstates, "crc_errors": self.crc_errors, "refused": self.refused,
                "resets": self.epoch, "cpu_share": cpu_share,
                "lowstate_gap": percentiles_ms(self.pub_gaps)}


def main(argv: list[str] | None = None) -> int:
    def build(_args) -> Spin:
        node = UnitreeSimNode()
        notes, setup = robot_side_placement(None, parse_priority(str(node.args.rt_priority))) \
            if node.args.mode == "realtime" else ([], None)
        node.start()

        def on_stop() -> int:
            stats = node.stop()
            node.get_logger().info(f"simulated robot stopping: {json.dumps(stats)}")
            write_stats(node.args.stats_out, stats)
            return 0
        return Spin([(node, SingleThreadedExecutor())], on_stop=on_stop, notes=notes, thread_setup=(setup,))
    return run_node("unitree_sim", build, argv)


if __name__ == "__main__":
    raise SystemExit(main())
