"""Hold the G1 in a fixed pose: answers every new /g1/state with the same JointTargets.

In lockstep mode this is what drives the bridge (one command per state, so 50 commands per simulated
second); in realtime mode it publishes at 50 Hz from a timer. Used to check that the robot stands, to
bring it to a pose by hand, and by the integration tests and benchmarks.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from style_msgs.msg import JointTargets, RobotState

from g1_robot import JOINT_NAMES, robot_table
from styleg1_bringup.realtime import exit_if_shutdown_hangs
from styleg1_bringup.interfaces import READY_LINE, TOPICS


class PoseCommander(Node):
    def __init__(self, args: argparse.Namespace):
        super().__init__("pose_commander")
        self.args = args
        self.pose = robot_table().default_pose.tolist()
        self.seq = 0
        self.last_step = -1
        self.pub = self.create_publisher(JointTargets, "/g1/joint_targets", TOPICS["/g1/joint_targets"].qos(args.mode))
        if args.mode == "lockstep":
            self.create_subscription(RobotState, "/g1/state", self.on_state, TOPICS["/g1/state"].qos(args.mode))
        else:
            self.create_timer(args.period, lambda: self.listeners_ready() and self.send())

    def listeners_ready(self) -> bool:
        """Send nothing until the bridge and every other listener (e.g. a recorder) have matched."""
        return self.pub.get_subscription_count() >= self.args.wait_subscribers

    def on_state(self, msg: RobotState) -> None:
        if not self.listeners_ready():
            return  # the bridge re-announces its state until the first command, so nothing is lost
        if msg.sim_step == self.last_step:
            return  # a re-announced state: answered already
        self.last_step = msg.sim_step
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if self.args.max_sim_time > 0 and t >= self.args.max_sim_time - 1e-4:
            return
        self.send(msg.header.stamp)

    def send(self, stamp=None) -> None:
        self.seq += 1
        m = JointTargets()
        if stamp is not None:
            m.header.stamp = stamp
        m.sequence = self.seq
        m.joint_names = list(JOINT_NAMES)
        m.positions = self.pose
        self.pub.publish(m)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="pose_commander", description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--period", type=float, default=0.02)
    ap.add_argument("--wait-subscribers", type=int, default=1,
                    help="start commanding once /g1/joint_targets has this many subscribers")
    ap.add_argument("--max-sim-time", type=float, default=0.0, help="lockstep: stop commanding at this sim time (s)")
    args = ap.parse_args(rclpy.utilities.remove_ros_args(sys.argv[1:] if argv is None else argv))
    rclpy.init()
    node = PoseCommander(args)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(f"{READY_LINE} pose_commander pid={os.getpid()}", flush=True)
    while not stop.is_set() and rclpy.ok():
        ex.spin_once(timeout_sec=0.05)
    exit_if_shutdown_hangs()  # stopping from here on: never linger past the deadline
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
