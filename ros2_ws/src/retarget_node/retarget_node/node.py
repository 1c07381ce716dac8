"""ROS 2 retarget node: the /retarget/retarget service and the /reference topic (transient local).

- service /retarget/retarget (style_msgs/srv/RetargetMotion): HumanMotion in, RobotReference out (with its
  feasibility report); publish=true also publishes it on /reference. With ``splice_onto`` (the id of a reference
  this node produced; it keeps the last 16) the result is that reference up to ``splice_frame``, cross-faded into
  the new motion (``splice.py``): how a live style change continues the reference the robot is executing.
- with ``-p retarget_topic:=true`` it also subscribes /style_gen/motion (HumanMotion): every motion that arrives
  there is retargeted and published on /reference (a topic-only pipeline). Off by default: the main job retargets
  each trial once, through the service, and a second data path would publish every trial's reference twice.
- bad input (wrong skeleton or joint names, NaN, too few frames, wrong array sizes) -> success=false and a
  message saying what is wrong; on the topic path it is logged. The node keeps serving either way.
Infeasible references are still returned/published, with feasibility.feasible=false and the reasons.
"""
from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from style_msgs.msg import HumanMotion, RobotReference
from style_msgs.srv import RetargetMotion

from styleg1_ros.interfaces import SERVICES, TOPICS
from styleg1_ros.params import declare_options, option
from styleg1_ros.run import Spin, run_node

from styleg1_ros.messages import reference_to_msg

from .convert import human_motion_to_joints
from .config import RetargetConfig, RetargetError
from .core import retarget
from .feasibility import FeasibilityChecker
from .splice import SpliceError, splice_references, splice_report
from .robot_model import g1_kinematics

SERVICE = "/retarget/retarget"
assert SERVICE in SERVICES


@dataclass
class RetargetOptions:
    """The node's ROS parameters (``--ros-args -p name:=value``)."""

    retarget_topic: bool = option(False, "also retarget every motion published on /style_gen/motion and publish it on "
                                  "/reference (off: references are made on request, /retarget/retarget, once per trial)")


class RetargetNode(Node):
    KEEP_REFERENCES = 16  # references a splice can still name

    def __init__(self):
        super().__init__("retarget_node")
        self.opts = declare_options(self, RetargetOptions)
        self.cfg = RetargetConfig()
        self.kin = g1_kinematics()
        self.checker = FeasibilityChecker()
        self.lock = threading.Lock()  # one retarget at a time (the model data are shared)
        self.pub = self.create_publisher(RobotReference, "/reference", TOPICS["/reference"].qos())
        self.create_service(RetargetMotion, SERVICE, self.on_request)
        if self.opts.retarget_topic:
            self.create_subscription(HumanMotion, "/style_gen/motion", self.on_motion,
                                     TOPICS["/style_gen/motion"].qos())
        self.made: OrderedDict[str, object] = OrderedDict()  # reference id -> G1Reference, newest last
        self.served = 0
        self.failed = 0
        self.published = 0
        self.get_logger().info(f"retarget node up: service {SERVICE}, publishes /reference (transient local)"
                               + (", retargets what arrives on /style_gen/motion" if self.opts.retarget_topic else ""))

    def _retarget(self, motion: HumanMotion, splice_onto: str = "", splice_frame: int = 0,
                  blend_frames: int = 0) -> tuple[RobotReference, float, str]:
        t0 = time.perf_counter()
        joints, fps = human_motion_to_joints(motion)
        note = ""
        with self.lock:
            if splice_onto and splice_onto not in self.made:
                raise RetargetError(f"splice_onto {splice_onto!r} is not a reference this node produced (it keeps the "
                                    f"last {self.KEEP_REFERENCES})")
            ref_id = f"ref-{motion.motion_id or 'anonymous'}"
            ref = retarget(joints, fps, self.cfg, kin=self.kin, feasibility_checker=self.checker,
                           check_feasibility=not splice_onto, reference_id=ref_id,
                           source_motion_id=str(motion.motion_id))
            if splice_onto:
                old = self.made[splice_onto]
                try:
                    new = splice_references(old, ref, int(splice_frame), int(blend_frames), self.kin, ref_id)
                except SpliceError as e:
                    raise RetargetError(f"cannot splice onto {splice_onto!r}: {e}") from e
                rep = splice_report(old, ref, new, int(splice_frame), new.info["splice"]["blend_frames"])
                new.feasibility = self.checker.check(new)
                ref = new
                note = (f"; spliced onto {splice_onto} at frame {rep.frame} ({rep.frame / ref.fps:.2f} s): largest "
                        f"joint step around the splice {rep.max_splice_step_rad:.3f} rad, the running reference's own "
                        f"{rep.max_reference_step_rad:.3f} rad")
            self.made[ref.reference_id] = ref
            self.made.move_to_end(ref.reference_id)
            while len(self.made) > self.KEEP_REFERENCES:
                self.made.popitem(last=False)
        msg = reference_to_msg(ref, RobotReference, stamp=self.get_clock().now().to_msg())
        return msg, time.perf_counter() - t0, note

    def _publish(self, msg: RobotReference) -> None:
        self.pub.publish(msg)
        self.published += 1

    def on_request(self, req: RetargetMotion.Request, res: RetargetMotion.Response) -> RetargetMotion.Response:
        try:
            msg, dt, note = self._retarget(req.motion, str(req.splice_onto), int(req.splice_frame),
                                           int(req.blend_frames))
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
                       + ("feasible" if f.feasible else "INFEASIBLE: " + "; ".join(f.reasons)) + note)
        if req.publish:
            self._publish(msg)
            res.message += "; published on /reference"
        self.served += 1
        self.get_logger().info(res.message)
        return res

    def on_motion(self, motion: HumanMotion) -> None:
        try:
            msg, dt, _ = self._retarget(motion)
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
