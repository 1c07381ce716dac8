"""style_gen_node: the generate service ``/style_gen/generate`` and the ``/style_gen/motion`` topic.

    python -m style_gen_node.node [--ros-args -p model_dir:=models/generator -p denoiser:=denoiser.pt ...]

Requests (style_msgs/srv/GenerateMotion) name content and style by library id or by a BVH path under
an allowed root (default: the shared data root and the repository). The handling core is
:class:`style_gen_node.service.GeneratorService`; every bad request gets ``success=false`` and a message,
and the node keeps serving. Requests are served one at a time by a single-threaded executor; the
service's request queue (QoS depth parameter ``queue_depth``, reliable) holds the ones waiting, so concurrent
requests are queued, not dropped. Without trained checkpoints every request is answered
``success=false`` with "generator not trained: run ...". Prints ``STYLEG1_READY style_gen_node pid=...``
once it serves.

``/style_gen/regenerate`` (style_msgs/srv/RegenerateMotion) regenerates the rest of a motion the node served, from one
of its frames on, at another lambda (and optionally another style), the executed part's latent kept
(``GeneratorService.change``): the motion of a live change, which the trial director (``styleg1_bringup.director``)
plans, retargets and hands to the tracker. The node only generates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from style_msgs.msg import HumanMotion
from style_msgs.srv import GenerateMotion, RegenerateMotion

from styleg1_ros.interfaces import TOPICS
from styleg1_ros.params import declare_options, option
from styleg1_ros.run import Spin, run_node

from styleg1_common.paths import data_root, repo_root
from human_motion.skeleton import SMPL22_JOINT_NAMES
from .pipeline import PRODUCT_SAMPLER, Sampler
from .service import MODELS, ChangeRequest, GeneratorService, Request, Result, ServiceConfig


@dataclass
class GenOptions:
    """The node's ROS parameters (``--ros-args -p name:=value`` or ``--params-file``)."""

    model_dir: Path | None = option(None, "checkpoint folder (default: models/generator)")
    model: str = option("proposed", "which generator serves: proposed (the denoiser file below), or a baseline of the "
                        "paper's table 2 to compare live: mcm_ldm, motion_puzzle, motion_diffuse (labels only)",
                        choices=MODELS)
    denoiser: str = option("denoiser.pt", "denoiser checkpoint file in model_dir (e.g. denoiser_mcm_ldm.pt)")
    allowed_root: list[str] = option([], "folders BVH paths may come from (default: shared data root and repo)")
    max_intensity: float = option(5.0, "largest style intensity lambda a request may ask for", lo=0.0, hi=50.0)
    max_steps: int = option(1000, "most sampling steps a request may ask for", lo=1, hi=1000)
    default_steps: int = option(PRODUCT_SAMPLER.steps, "DDIM schedule length of a request that asks for 0 (10 from "
                                "the content at 0.75 runs 8 steps: as good as 20, reports/evaluation/report.md)",
                                lo=1, hi=1000)
    sampler_start: float = option(PRODUCT_SAMPLER.start, "start from the content's latent noised to this fraction of "
                                  "the schedule (0: pure noise, the paper's sampler)", lo=0.0, hi=0.99)
    guidance_gain: float = option(PRODUCT_SAMPLER.guidance_gain, "guidance weight per unit of lambda (2.25 with "
                                  "the content start, 1 from pure noise)", lo=0.0, hi=10.0)
    foot_lock: bool = option(PRODUCT_SAMPLER.foot_lock, "pin each stance foot where it lands (legs re-solved by "
                             "two-bone IK; FSF 0.0061 -> 0.0001 on validation at unchanged style, "
                             "reports/evaluation/report.md)")
    start_ramp: float = option(PRODUCT_SAMPLER.ramp, "below this lambda the start comes down linearly to 0.05 at "
                               "lambda 0, the content as it is (0: the same start at every lambda)", lo=0.0, hi=5.0)
    rigid_skeleton: bool = option(PRODUCT_SAMPLER.rigid, "hold every bone at one length (the motion's own median; "
                                  "bone-length variation 6-7 mm -> 0 at unchanged style, reports/evaluation/report.md)")
    smoothing: float = option(PRODUCT_SAMPLER.smooth, "Gaussian low-pass of the pose over this many frames (sigma) "
                              "before the rigid skeleton; jerk at lambda 1 1.49x -> 1.11x real at unchanged style "
                              "(0: off; reports/evaluation/report.md)", lo=0.0, hi=5.0)
    queue_depth: int = option(100, "requests held while one is generated", lo=1, hi=10000)
    threads: int = option(1, "torch threads", lo=1, hi=256)


def to_msg(res: Result, stamp) -> HumanMotion:
    m = HumanMotion()
    m.header.stamp = stamp
    m.header.frame_id = "world"
    m.motion_id = res.motion_id
    m.content, m.style = res.content, res.style
    m.style_intensity, m.seed = float(res.style_intensity), int(res.seed)
    m.fps, m.num_frames = float(res.fps), res.num_frames
    m.joint_names = list(SMPL22_JOINT_NAMES)
    m.positions = res.positions.reshape(-1).tolist()
    m.features = res.features.reshape(-1).tolist()
    m.feature_dim = int(res.features.shape[1])
    return m


class StyleGenNode(Node):
    def __init__(self) -> None:
        super().__init__("style_gen_node")
        args = self.opts = declare_options(self, GenOptions)
        import torch

        torch.set_num_threads(args.threads)
        roots = [Path(r) for r in args.allowed_root] or [data_root(), repo_root()]
        sampler = Sampler(steps=args.default_steps, start=args.sampler_start, guidance_gain=args.guidance_gain,
                          foot_lock=args.foot_lock, rigid=args.rigid_skeleton,
                          ramp=args.start_ramp, smooth=args.smoothing)
        cfg = ServiceConfig(allowed_roots=roots, max_intensity=args.max_intensity, max_steps=args.max_steps,
                            sampler=sampler)
        self.core = GeneratorService.from_model_dir(args.model_dir, cfg, args.denoiser, args.model)
        spec = TOPICS["/style_gen/motion"]
        self.pub = self.create_publisher(HumanMotion, spec.name, spec.qos())
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=args.queue_depth,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self.create_service(GenerateMotion, "/style_gen/generate", self.on_generate, qos_profile=qos)
        self.create_service(RegenerateMotion, "/style_gen/regenerate", self.on_regenerate, qos_profile=qos)
        self.served = 0
        log = self.get_logger()
        if self.core.not_trained:
            log.error(self.core.not_trained)
        else:
            log.info(f"generator loaded: {self.core.bundle.info}; allowed roots {[str(r) for r in self.core.roots]}")

    def on_generate(self, req: GenerateMotion.Request, res: GenerateMotion.Response) -> GenerateMotion.Response:
        self.served += 1
        if req.auto_intensity or req.min_success:
            # choosing lambda by what the robot can execute needs the retargeter and the tracker: the trial director's
            res.success, res.chosen_intensity, res.predicted_success = False, math.nan, math.nan
            res.message = ("auto_intensity is answered by the trial director (/trial/generate, styleg1_bringup."
                           "director): the generator only generates; call /style_gen/generate without it")
            self.get_logger().error(f"request {self.served} refused: {res.message}")
            return res
        r = self.core.handle(Request(req.content, req.style, float(req.style_intensity), int(req.seed),
                                     int(req.steps), float(req.duration_s), str(req.style_parts)))
        res.success, res.message, res.generation_time_s = r.success, r.message, float(r.generation_time_s)
        res.chosen_intensity, res.predicted_success = float(r.style_intensity), math.nan
        if r.success:
            res.motion = to_msg(r, self.get_clock().now().to_msg())
            if not req.candidate:
                self.pub.publish(res.motion)
            self.get_logger().info(f"request {self.served}: {r.message} in {r.generation_time_s:.3f} s"
                                   + (" (a candidate: not published)" if req.candidate else ""))
        else:
            self.get_logger().error(f"request {self.served} refused: {r.message}")
        return res

    def on_regenerate(self, req: RegenerateMotion.Request, res: RegenerateMotion.Response
                      ) -> RegenerateMotion.Response:
        r = self.core.change(ChangeRequest(str(req.motion_id), int(req.from_frame), float(req.style_intensity),
                                           str(req.style), blend_frames=int(req.blend_frames)))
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
    def build(_args) -> Spin:
        return Spin([(StyleGenNode(), SingleThreadedExecutor())])
    return run_node("style_gen_node", build, argv)


if __name__ == "__main__":
    raise SystemExit(main())
