"""Hold the G1 in a fixed pose: answers every new /g1/state with the same JointTargets.

In lockstep mode this is what drives the bridge (one command per state, so 50 commands per simulated
second); in realtime mode it publishes at 50 Hz from a timer. Used to check that the robot stands, to
bring it to a pose by hand, and by the integration tests and benchmarks.
"""
from __future__ import annotations

from dataclasses import dataclass

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from style_msgs.msg import JointTargets, RobotState

from g1_robot import CONTROL_PERIOD_S, JOINT_NAMES, robot_table
from styleg1_ros.interfaces import CLOCK_MODES, TOPICS
from styleg1_ros.params import declare_options, option
from styleg1_ros.run import Spin, run_node


@dataclass
class PoseOptions:
    mode: str = option("lockstep", "the bridge's clock mode", choices=CLOCK_MODES)
    period: float = option(CONTROL_PERIOD_S, "realtime: command period, s", lo=0.001, hi=1.0)
    wait_subscribers: int = option(1, "start commanding once /g1/joint_targets has this many subscribers", lo=0, hi=100)
    max_sim_time: float = option(0.0, "lockstep: stop commanding at this sim time (s); 0: never", lo=0.0, hi=1e6)


class PoseCommander(Node):
    def __init__(self):
        super().__init__("pose_commander")
        args = self.args = declare_options(self, PoseOptions)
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
    return run_node("pose_commander", lambda _args: Spin([(PoseCommander(), SingleThreadedExecutor())]), argv)


if __name__ == "__main__":
    raise SystemExit(main())
