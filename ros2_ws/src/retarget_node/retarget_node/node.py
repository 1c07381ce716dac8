"""ROS 2 retarget node: the /retarget/retarget service and the /reference topic (transient local).

- service /retarget/retarget (style_msgs/srv/RetargetMotion): HumanMotion in, RobotReference out (with its
  feasibility report); publish=true also publishes it on /reference.
- subscribes /style_gen/motion (HumanMotion): every motion that arrives is retargeted and published.
- bad input (wrong skeleton or joint names, NaN, too few frames, wrong array sizes) -> success=false and a
  message saying what is wrong; on the topic path it is logged. The node keeps serving either way.
Infeasible references are still returned/published, with feasibility.feasible=false and the reasons.
"""
from __future__ import annotations

import threading
import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from style_msgs.msg import HumanMotion, RobotReference
from style_msgs.srv import RetargetMotion

from styleg1_ros.interfaces import SERVICES, TOPICS
from styleg1_ros.run import Spin, run_node

from styleg1_ros.messages import reference_to_msg

from .convert import human_motion_to_joints
from .config import RetargetConfig, RetargetError
from .core import retarget
from .feasibility import FeasibilityChecker
from .robot_model import g1_kinematics

SERVICE = "/retarget/retarget"
assert SERVICE in SERVICES


class RetargetNode(Node):
    def __init__(self):
        super().__init__("retarget_node")
        self.cfg = RetargetConfig()
        self.kin = g1_kinematics()
        self.checker = FeasibilityChecker()
        self.lock = threading.Lock()  # one retarget at a time (the model data are shared)
        self.pub = self.create_publisher(RobotReference, "/reference", TOPICS["/reference"].qos())
        self.create_service(RetargetMotion, SERVICE, self.on_request)
        self.create_subscription(HumanMotion, "/style_gen/motion", self.on_motion, TOPICS["/style_gen/motion"].qos())
        self.served = 0
        self.failed = 0
        self.published = 0
        self.get_logger().info(f"retarget node up: service {SERVICE}, publishes /reference (transient local), "
                               f"listens on /style_gen/motion")

    def _retarget(self, motion: HumanMotion) -> tuple[RobotReference, float]:
        t0 = time.perf_counter()
        joints, fps = human_motion_to_joints(motion)
        with self.lock:
            ref = retarget(joints, fps, self.cfg, kin=self.kin, feasibility_checker=self.checker,
                           reference_id=f"ref-{motion.motion_id or 'anonymous'}", source_motion_id=str(motion.motion_id))
        msg = reference_to_msg(ref, RobotReference, stamp=self.get_clock().now().to_msg())
        return msg, time.perf_counter() - t0

    def _publish(self, msg: RobotReference) -> None:
        self.pub.publish(msg)
        self.published += 1

    def on_request(self, req: RetargetMotion.Request, res: RetargetMotion.Response) -> RetargetMotion.Response:
        try:
            msg, dt = self._retarget(req.motion)
        except RetargetError as e:
            self.failed += 1
            res.success, res.message = False, f"cannot retarget motion '{req.motion.motion_id}': {e}"
            self.get_logger().error(res.message)
            return res
        except Exception as e:  # noqa: BLE001 - never take the node down on one request
            self.failed += 1
            res.success, res.message = False, f"retargeting failed: {type(e).__name__}: {e}"
            self.get_logger().error(res.message)
            return res
        res.success = True
        res.reference = msg
        res.retarget_time_s = float(dt)
        f = msg.feasibility
        res.message = (f"retargeted {msg.num_frames} frames at {msg.fps:g} Hz in {dt:.2f} s; "
                       + ("feasible" if f.feasible else "INFEASIBLE: " + "; ".join(f.reasons)))
        if req.publish:
            self._publish(msg)
            res.message += "; published on /reference"
        self.served += 1
        self.get_logger().info(res.message)
        return res

    def on_motion(self, motion: HumanMotion) -> None:
        try:
            msg, dt = self._retarget(motion)
        except Exception as e:  # noqa: BLE001
            self.failed += 1
            self.get_logger().error(f"motion '{motion.motion_id}' from /style_gen/motion not retargeted: {e}")
            return
        self._publish(msg)
        self.served += 1
        self.get_logger().info(f"motion '{motion.motion_id}' retargeted ({msg.num_frames} frames, {dt:.2f} s, "
                               f"feasible={msg.feasibility.feasible}) and published on /reference")


def main(argv=None) -> int:
    node: RetargetNode | None = None

    def build(_args) -> Spin:
        nonlocal node
        node = RetargetNode()

        def on_stop() -> int:
            node.get_logger().info(f"retarget node stopping: served {node.served}, failed {node.failed}, "
                                   f"published {node.published}")
            return 0
        return Spin([(node, SingleThreadedExecutor())], on_stop=on_stop)
    return run_node("retarget_node", build, argv)


if __name__ == "__main__":
    raise SystemExit(main())
