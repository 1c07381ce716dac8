"""style_gen_node: the generate service ``/style_gen/generate`` and the ``/style_gen/motion`` topic.

    python -m style_gen_node.node [--model-dir models/generator] [--allowed-root DIR ...]

Requests (style_msgs/srv/GenerateMotion) name content and style by library id or by a BVH path under
an allowed root (default: the shared data root and the repository). The handling core is
:class:`style_gen_node.service.GeneratorService`; every bad request gets ``success=false`` and a message,
and the node keeps serving. Requests are served one at a time by a single-threaded executor; the
service's request queue (QoS depth ``--queue-depth``, reliable) holds the ones waiting, so concurrent
requests are queued, not dropped. Without trained checkpoints every request is answered
``success=false`` with "generator not trained: run ...". Prints ``STYLEG1_READY style_gen_node pid=...``
once it serves.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import uuid
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from style_msgs.msg import HumanMotion
from style_msgs.srv import GenerateMotion

from styleg1_bringup.realtime import exit_if_shutdown_hangs
from styleg1_bringup.interfaces import READY_LINE, TOPICS

from .motion.dataset import data_root, repo_root
from .motion.skeleton import SMPL22_JOINT_NAMES
from .service import GeneratorService, Request, Result, ServiceConfig


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description="StyleG1 generator node")
    p.add_argument("--model-dir", type=Path, default=None, help="checkpoints (default models/generator)")
    p.add_argument("--denoiser", default="denoiser.pt", help="denoiser checkpoint file in --model-dir")
    p.add_argument("--allowed-root", type=Path, action="append", default=None,
                   help="directory BVH paths may come from (repeatable; default: shared data root and repo)")
    p.add_argument("--max-guidance", type=float, default=5.0)
    p.add_argument("--max-steps", type=int, default=1000)
    p.add_argument("--queue-depth", type=int, default=100, help="requests held while one is generated")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    return p.parse_args(argv)


def to_msg(res: Result, stamp) -> HumanMotion:
    m = HumanMotion()
    m.header.stamp = stamp
    m.header.frame_id = "world"
    m.motion_id = f"gen-{uuid.uuid4().hex[:12]}"
    m.content, m.style = res.content, res.style
    m.guidance_scale, m.seed = float(res.guidance_scale), int(res.seed)
    m.fps, m.num_frames = float(res.fps), res.num_frames
    m.joint_names = list(SMPL22_JOINT_NAMES)
    m.positions = res.positions.reshape(-1).tolist()
    m.features = res.features.reshape(-1).tolist()
    m.feature_dim = int(res.features.shape[1])
    return m


class StyleGenNode(Node):
    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__("style_gen_node")
        roots = args.allowed_root or [data_root(), repo_root()]
        cfg = ServiceConfig(allowed_roots=roots, max_guidance=args.max_guidance, max_steps=args.max_steps)
        self.core = GeneratorService.from_model_dir(args.model_dir, cfg, args.denoiser)
        spec = TOPICS["/style_gen/motion"]
        self.pub = self.create_publisher(HumanMotion, spec.name, spec.qos())
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=args.queue_depth,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self.create_service(GenerateMotion, "/style_gen/generate", self.on_generate, qos_profile=qos)
        self.served = 0
        log = self.get_logger()
        if self.core.not_trained:
            log.error(self.core.not_trained)
        else:
            log.info(f"generator loaded: {self.core.bundle.info}; allowed roots {[str(r) for r in self.core.roots]}")

    def on_generate(self, req: GenerateMotion.Request, res: GenerateMotion.Response) -> GenerateMotion.Response:
        r = self.core.handle(Request(req.content, req.style, float(req.guidance_scale), int(req.seed),
                                     int(req.steps), float(req.duration_s)))
        self.served += 1
        res.success, res.message, res.generation_time_s = r.success, r.message, float(r.generation_time_s)
        if r.success:
            res.motion = to_msg(r, self.get_clock().now().to_msg())
            self.pub.publish(res.motion)
            self.get_logger().info(f"request {self.served}: {r.message} in {r.generation_time_s:.3f} s")
        else:
            self.get_logger().error(f"request {self.served} refused: {r.message}")
        return res


def main(argv: list[str] | None = None) -> int:
    args = parse_args(rclpy.utilities.remove_ros_args(sys.argv[1:] if argv is None else argv))
    import torch

    torch.set_num_threads(max(1, args.threads))
    rclpy.init()
    node = StyleGenNode(args)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(f"{READY_LINE} style_gen_node pid={os.getpid()}", flush=True)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    exit_if_shutdown_hangs()  # stopping from here on: never linger past the deadline
    executor.remove_node(node)
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
