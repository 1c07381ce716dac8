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

``/style_gen/change`` (style_msgs/srv/ChangeStyle) changes lambda (and optionally the style) of the motion the
robot is executing: the node reads the running reference from ``/tracker/status``, plans the splice past the
tracker's committed preview (``live.py``), regenerates the rest of the motion from the same request with the
executed part's latent kept (``GeneratorService.change``), has ``/retarget/retarget`` splice its G1 reference onto
the running one and ``/tracker/update_reference`` swap it in. It lives on a second node with a multi-threaded
executor (its callback waits on the other nodes' services), so generate requests are served as before.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from style_msgs.msg import HumanMotion, TrackingStatus
from style_msgs.srv import ChangeStyle, GenerateMotion, RetargetMotion, UpdateReference

from styleg1_ros.interfaces import TOPICS
from styleg1_ros.params import declare_options, option
from styleg1_ros.run import Spin, run_node

from retarget_node.config import REFERENCE_FPS  # the G1 reference's rate: a splice counts its frames
from styleg1_common.paths import data_root, repo_root
from human_motion.skeleton import SMPL22_JOINT_NAMES
from .live import ClockRate, plan_splice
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
    guidance_gain: float = option(PRODUCT_SAMPLER.guidance_gain, "guidance weight per unit of lambda (2 with the "
                                  "content start, 1 from pure noise)", lo=0.0, hi=10.0)
    foot_lock: bool = option(PRODUCT_SAMPLER.foot_lock, "pin each stance foot where it lands (legs re-solved by "
                             "two-bone IK; FSF 0.0061 -> 0.0001 on validation at unchanged style, "
                             "reports/evaluation/report.md)")
    queue_depth: int = option(100, "requests held while one is generated", lo=1, hi=10000)
    threads: int = option(1, "torch threads", lo=1, hi=256)
    change_timeout: float = option(10.0, "s: a live change waits this long for each of the retarget and tracker "
                                   "services", lo=0.1, hi=600.0)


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
                          foot_lock=args.foot_lock)
        cfg = ServiceConfig(allowed_roots=roots, max_intensity=args.max_intensity, max_steps=args.max_steps,
                            sampler=sampler)
        self.core = GeneratorService.from_model_dir(args.model_dir, cfg, args.denoiser, args.model)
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
        r = self.core.handle(Request(req.content, req.style, float(req.style_intensity), int(req.seed),
                                     int(req.steps), float(req.duration_s), str(req.style_parts),
                                     bool(req.auto_intensity), float(req.min_success)))
        self.served += 1
        res.success, res.message, res.generation_time_s = r.success, r.message, float(r.generation_time_s)
        res.chosen_intensity, res.predicted_success = float(r.style_intensity), float(r.predicted_success)
        res.intensity_trials = list(r.intensity_trials)
        if r.success:
            res.motion = to_msg(r, self.get_clock().now().to_msg())
            self.pub.publish(res.motion)
            self.get_logger().info(f"request {self.served}: {r.message} in {r.generation_time_s:.3f} s")
        else:
            self.get_logger().error(f"request {self.served} refused: {r.message}")
        return res


RETRIES = 2           # a splice the tracker finds too late is planned once more with twice the lead


class LiveChange:
    """The /style_gen/change service on a node of its own (see the module docstring)."""

    def __init__(self, gen: StyleGenNode) -> None:
        self.gen = gen
        self.node = rclpy.create_node("style_gen_live", context=gen.context)
        cb = ReentrantCallbackGroup()
        self.status: tuple[float, TrackingStatus] | None = None  # (wall arrival, message)
        self.rate = ClockRate()
        self.expected_s = 1.0     # wall seconds a change takes (updated from the measured ones)
        self.lock = threading.Lock()
        self.busy = threading.Lock()  # one change at a time
        # status callbacks one at a time, in the order they arrive: on the reentrant group two executor threads could
        # finish them out of order and leave an older TRACKING status as the latest after the trial's final IDLE one
        self.node.create_subscription(TrackingStatus, "/tracker/status", self.on_status,
                                      TOPICS["/tracker/status"].qos(), callback_group=MutuallyExclusiveCallbackGroup())
        self.retarget = self.node.create_client(RetargetMotion, "/retarget/retarget", callback_group=cb)
        self.update = self.node.create_client(UpdateReference, "/tracker/update_reference", callback_group=cb)
        self.node.create_service(ChangeStyle, "/style_gen/change", self.on_change, callback_group=cb)

    def on_status(self, msg: TrackingStatus, info: dict) -> None:
        # the middleware's reception time, not this callback's: a busy executor runs queued callbacks in a burst, and
        # timing the robot clock by the burst overestimated its rate 2.5x (a lead past the end of the motion)
        now = float(info.get("received_timestamp", time.time_ns())) * 1e-9
        with self.lock:
            self.status = (now, msg)
        self.rate.add(now, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    def _call(self, client, request, what: str):
        timeout = self.gen.opts.change_timeout
        if not client.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f"{what} is not available")
        done = threading.Event()
        fut = client.call_async(request)
        fut.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            raise RuntimeError(f"{what} did not answer within {timeout:g} s")
        return fut.result()

    def on_change(self, req: ChangeStyle.Request, res: ChangeStyle.Response) -> ChangeStyle.Response:
        t0 = time.monotonic()
        try:
            if not self.busy.acquire(blocking=False):
                raise ValueError("another change is in progress")
            try:
                self._change(req, res, t0)
            finally:
                self.busy.release()
        except (ValueError, RuntimeError) as e:
            res.success, res.message = False, str(e)
        except Exception as e:  # noqa: BLE001 - the node keeps serving
            res.success, res.message = False, f"internal error: {type(e).__name__}: {e}"
        res.change_time_s = float(time.monotonic() - t0)
        if res.success:  # (one logging call site may not change severity between calls: rclpy refuses)
            self.gen.get_logger().info(f"change: {res.message} ({res.change_time_s:.2f} s)")
        else:
            self.gen.get_logger().error(f"change refused: {res.message} ({res.change_time_s:.2f} s)")
        return res

    def _change(self, req: ChangeStyle.Request, res: ChangeStyle.Response, t0: float) -> None:
        for name in ("blend_s", "lead_s"):
            v = float(getattr(req, name))
            if not (math.isfinite(v) and 0.0 <= v <= 30.0):
                raise ValueError(f"{name} {v} must be finite, in [0, 30] s (0 = default)")
        with self.lock:
            status = self.status
        if status is None or status[1].mode != TrackingStatus.MODE_TRACKING or time.time() - status[0] > 2.0:
            why = "no /tracker/status received" if status is None else \
                f"the tracker's last status is {('idle', 'tracking', 'hold', 'stopped')[min(status[1].mode, 3)]}" \
                + ("" if time.time() - status[0] <= 2.0 else f", {time.time() - status[0]:.1f} s ago")
            raise ValueError(f"no trial is running: nothing to change ({why})")
        ref_id = status[1].reference_id
        motion_id = ref_id[len("ref-"):] if ref_id.startswith("ref-") else ""
        if motion_id not in self.gen.core.generations:
            raise ValueError(f"the running reference {ref_id!r} was not generated by this node (it keeps the last "
                             f"{self.gen.core.KEEP_GENERATIONS} motions it served): nothing to regenerate")
        blend = int(round((float(req.blend_s) or 0.5) * REFERENCE_FPS))
        lead = float(req.lead_s)
        for attempt in range(RETRIES):
            with self.lock:
                wall, st = self.status
            plan = plan_splice(int(st.frame), max(time.time() - wall, 0.0), REFERENCE_FPS, 20.0, self.rate.rate(),
                               self.expected_s, lead)
            frames = self.gen.core.generations[motion_id].frames
            if plan.from_frame >= frames - 2:
                raise ValueError(f"the running trial ends before a change could take over: the robot is at "
                                 f"{st.frame / REFERENCE_FPS:.1f} s of {(frames - 1) / 20.0:.1f} s, and a change takes "
                                 f"effect {plan.splice_frame / REFERENCE_FPS - st.frame / REFERENCE_FPS:.1f} s later "
                                 f"(the 1 s preview + a {plan.lead_s:.1f} s lead)")
            r = self.gen.core.change(ChangeRequest(motion_id, plan.from_frame, float(req.style_intensity),
                                                   str(req.style), blend_frames=int(round(blend / REFERENCE_FPS * 20.0))))
            if not r.success:
                raise ValueError(r.message)
            motion = to_msg(r, self.gen.get_clock().now().to_msg())
            ret = self._call(self.retarget, RetargetMotion.Request(motion=motion, publish=True, splice_onto=ref_id,
                                                                   splice_frame=plan.splice_frame, blend_frames=blend),
                             "/retarget/retarget")
            if not ret.success:
                raise ValueError(f"retarget refused the splice: {ret.message}")
            if not ret.reference.feasibility.feasible:
                raise ValueError("the spliced reference is infeasible for the G1, the robot goes on with the running "
                                 "one: " + "; ".join(ret.reference.feasibility.reasons))
            up = self._call(self.update, UpdateReference.Request(reference=ret.reference,
                                                                 splice_frame=plan.splice_frame),
                            "/tracker/update_reference")
            if up.success:
                break
            if not up.message.startswith("too late") or attempt == RETRIES - 1:
                raise ValueError(f"the tracker refused the new reference: {up.message}")
            lead = 2.0 * plan.lead_s
        took = time.monotonic() - t0
        self.expected_s = 0.5 * self.expected_s + 0.5 * took
        q = np.asarray(ret.reference.joint_positions).reshape(-1, 29)
        at = plan.splice_frame
        from retarget_node.splice import max_step

        lo, hi = max(at - 1, 0), min(at + blend + 1, len(q) - 1)
        res.max_splice_step_rad = max_step(q[lo:hi + 1])
        res.max_reference_step_rad = max(max_step(q[:at]), max_step(q[hi:]))
        res.success = True
        res.motion_id, res.reference_id = r.motion_id, ret.reference.reference_id
        res.splice_frame, res.splice_time_s = int(at), float(at / REFERENCE_FPS)
        res.committed_frame = int(up.committed_frame)
        res.message = (f"{r.message}; {res.reference_id} takes over at frame {at} ({res.splice_time_s:.2f} s; the "
                       f"tracker had committed through frame {up.committed_frame}); largest joint step around the "
                       f"splice {res.max_splice_step_rad:.3f} rad (the reference's own {res.max_reference_step_rad:.3f})")


def main(argv: list[str] | None = None) -> int:
    def build(_args) -> Spin:
        node = StyleGenNode()
        live = LiveChange(node)
        return Spin([(node, SingleThreadedExecutor()), (live.node, MultiThreadedExecutor(num_threads=3))])
    return run_node("style_gen_node", build, argv)


if __name__ == "__main__":
    raise SystemExit(main())
