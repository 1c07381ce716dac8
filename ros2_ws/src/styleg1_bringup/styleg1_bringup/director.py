"""The trial director: what needs more than one node. ``/trial/change_style`` (style_msgs/srv/ChangeStyle) changes
lambda (and optionally the style) of the motion the robot is executing, without a stop; ``/trial/generate``
(style_msgs/srv/GenerateMotion) is the generator's service plus auto intensity: the strongest lambda up to the one
asked whose G1 reference the robot can execute.

Auto intensity: for lambda = 1, 0.75, 0.5, 0.25, 0 of the maximum (``tracker_node.executability.choose_intensity``)
the director asks ``/style_gen/generate`` for a candidate (not published), ``/retarget/retarget`` for its G1
reference (not published), and predicts the tracker's success on it by seeded rollouts of the shipped policy in the
simulator core (``ExecutabilityPredictor``, in the director's process); the first that is feasible and predicted at
least ``min_success`` (0.95) is generated once more, published, and returned with every candidate's verdict.

It lives above the nodes, beside the main job that drives generate -> retarget -> track (``demo.MainJob``, which
starts it with the graph): it reads the running reference from ``/tracker/status``, plans the splice past the
tracker's committed 1 s preview (``live.plan_splice``), asks ``/style_gen/regenerate`` for the rest of the motion at
the new lambda (the executed part's latent kept), has ``/retarget/retarget`` splice its G1 reference onto the running
one and ``/tracker/update_reference`` swap it in; a splice the tracker finds too late is planned once more, with a
lead from the time that attempt really took (and at least twice the first). The generator only generates, the retargeter only retargets, the tracker only tracks.

It runs on a node of its own, in the main job's process and ROS context, with a multi-threaded executor of its own
(its service callback waits on the other nodes' services).
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np

from .live import ClockRate, plan_splice

RETRIES = 2           # a splice the tracker finds too late is planned once more (see _change)
GEN_FPS = 20.0        # the generator's frame rate (human_motion.dataset.FPS)
HOLD_WAIT_S = 1.0     # s a change waits for a running trial whose tracker holds the robot (a stalled state) to track again
SERVICE = "/trial/change_style"
GENERATE = "/trial/generate"
GENERATE_TIMEOUT_S = 300.0  # one generation on a loaded machine (the main job's own bound for /style_gen/generate)


class TrialDirector:
    """The ``/trial/change_style`` and ``/trial/generate`` services on a node of its own (see the module docstring)."""

    def __init__(self, context, change_timeout: float = 30.0, tracker_policy=None, predictor_rollouts: int = 4) -> None:
        import rclpy
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
        from rclpy.executors import MultiThreadedExecutor
        from style_msgs.msg import HumanMotion, TrackingStatus
        from style_msgs.srv import ChangeStyle, GenerateMotion, RegenerateMotion, RetargetMotion, UpdateReference

        from retarget_node.config import REFERENCE_FPS
        from styleg1_ros.interfaces import SERVICES, TOPICS

        assert SERVICE in SERVICES and GENERATE in SERVICES
        self.ref_fps = REFERENCE_FPS
        self.timeout = change_timeout
        self.node = rclpy.create_node("trial_director", context=context)
        cb = ReentrantCallbackGroup()
        self.status = None                # (wall arrival, TrackingStatus)
        self.frames: dict[str, int] = {}  # motion id -> generator frames, from /style_gen/motion
        self.rate = ClockRate()
        self.expected_s = 2.0             # wall s a change takes (measured 1.4-1.6 idle, 2.4-4 on a loaded 2-core machine;
                                          # updated from the measured ones)
        self.lock = threading.Lock()
        self.busy = threading.Lock()      # one change at a time
        self._tracking = TrackingStatus.MODE_TRACKING
        self._hold = TrackingStatus.MODE_HOLD
        # status callbacks one at a time, in the order they arrive: on the reentrant group two executor threads could
        # finish them out of order and leave an older TRACKING status as the latest after the trial's final IDLE one
        self.node.create_subscription(TrackingStatus, "/tracker/status", self.on_status,
                                      TOPICS["/tracker/status"].qos(), callback_group=MutuallyExclusiveCallbackGroup())
        self.node.create_subscription(HumanMotion, "/style_gen/motion", self.on_motion,
                                      TOPICS["/style_gen/motion"].qos(), callback_group=MutuallyExclusiveCallbackGroup())
        self.generate = self.node.create_client(GenerateMotion, "/style_gen/generate", callback_group=cb)
        self.regenerate = self.node.create_client(RegenerateMotion, "/style_gen/regenerate", callback_group=cb)
        self.retarget = self.node.create_client(RetargetMotion, "/retarget/retarget", callback_group=cb)
        self.update = self.node.create_client(UpdateReference, "/tracker/update_reference", callback_group=cb)
        self.node.create_service(ChangeStyle, SERVICE, self.on_change, callback_group=cb)
        self.node.create_service(GenerateMotion, GENERATE, self.on_generate, callback_group=cb)
        self._gen_type = GenerateMotion
        self.tracker_policy, self.predictor_rollouts = tracker_policy, int(predictor_rollouts)
        self._predictor = None
        self.auto_busy = threading.Lock()  # one auto-intensity search at a time (one simulator)
        self._types = (RegenerateMotion, RetargetMotion, UpdateReference, TrackingStatus)
        self.ex = MultiThreadedExecutor(num_threads=3, context=context)
        self.ex.add_node(self.node)
        self._thread = threading.Thread(target=self.ex.spin, daemon=True, name="trial_director")
        self._thread.start()

    def wait_ready(self, timeout: float = 30.0) -> None:
        """Until the four services the director calls are matched (so the first change does not wait for discovery:
        measured 3 s of a first change spent on it)."""
        for client, name in ((self.generate, "/style_gen/generate"), (self.regenerate, "/style_gen/regenerate"),
                             (self.retarget, "/retarget/retarget"), (self.update, "/tracker/update_reference")):
            if not client.wait_for_service(timeout_sec=timeout):
                raise RuntimeError(f"the trial director found no {name} within {timeout:g} s")

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=2.0)
        self.node.destroy_node()

    # ------------------------------------------------------------------ inputs
    def on_status(self, msg, info: dict) -> None:
        # the middleware's reception time, not this callback's: a busy executor runs queued callbacks in a burst, and
        # timing the robot clock by the burst overestimated its rate 2.5x (a lead past the end of the motion)
        now = float(info.get("received_timestamp", time.time_ns())) * 1e-9
        with self.lock:
            self.status = (now, msg)
        self.rate.add(now, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    def on_motion(self, msg) -> None:
        with self.lock:
            self.frames[str(msg.motion_id)] = int(msg.num_frames)
            while len(self.frames) > 64:
                self.frames.pop(next(iter(self.frames)))

    def _call(self, client, request, what: str, timeout: float | None = None):
        timeout = self.timeout if timeout is None else timeout
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise RuntimeError(f"{what} is not available")
        done = threading.Event()
        fut = client.call_async(request)
        fut.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            raise RuntimeError(f"{what} did not answer within {timeout:g} s")
        return fut.result()

    # ------------------------------------------------------------------ /trial/generate
    def on_generate(self, req, res):
        t0 = time.monotonic()
        try:
            self._generate(req, res)
        except (ValueError, RuntimeError) as e:
            res.success, res.message = False, str(e)
        except Exception as e:  # noqa: BLE001 - the director keeps serving
            res.success, res.message = False, f"internal error: {type(e).__name__}: {e}"
        if not res.success:
            res.chosen_intensity = res.predicted_success = math.nan
        res.generation_time_s = float(time.monotonic() - t0)
        if res.success:
            self.node.get_logger().info(f"generate: {res.message} ({res.generation_time_s:.2f} s)")
        else:
            self.node.get_logger().error(f"generate refused: {res.message} ({res.generation_time_s:.2f} s)")
        return res

    def predictor(self):
        """The tracker's success on a reference, predicted by rollouts (loaded at the first auto request)."""
        if self._predictor is None:
            from pathlib import Path

            from g1_sim_bridge.sim import G1Sim
            from styleg1_common.paths import deployed_tracker_policy
            from tracker_node.executability import ExecutabilityPredictor

            policy = Path(self.tracker_policy) if self.tracker_policy else deployed_tracker_policy()
            self._predictor = ExecutabilityPredictor(G1Sim(), policy if policy.is_file() else None,
                                                     self.predictor_rollouts)
        return self._predictor

    def _ask(self, req, lam: float, candidate: bool):
        r = self._gen_type.Request(content=req.content, style=req.style, style_intensity=float(lam), seed=int(req.seed),
                                   steps=int(req.steps), duration_s=float(req.duration_s),
                                   style_parts=str(req.style_parts), candidate=bool(candidate))
        return self._call(self.generate, r, "/style_gen/generate", GENERATE_TIMEOUT_S)

    def _generate(self, req, res) -> None:
        from styleg1_ros.messages import reference_from_msg
        from tracker_node.executability import IntensityConfig, choose_intensity

        _, RetargetMotion, _, _ = self._types
        ms = float(req.min_success)
        if not req.auto_intensity:
            if ms != 0.0:
                raise ValueError("min_success is the auto_intensity bound: set auto_intensity, or leave it 0")
            g = self._ask(req, req.style_intensity, req.candidate)
            res.success, res.message, res.motion = g.success, g.message, g.motion
            res.chosen_intensity, res.predicted_success = g.chosen_intensity, math.nan
            return
        if not (math.isfinite(ms) and 0.0 <= ms <= 1.0):
            raise ValueError(f"min_success {ms} must be in [0, 1] (0 = the default 0.95)")
        lam_max = float(req.style_intensity)
        if not (math.isfinite(lam_max) and lam_max >= 0.0):
            raise ValueError(f"style_intensity {lam_max} (the largest lambda to try) must be a finite number >= 0")

        def make_reference(lam: float):
            g = self._ask(req, lam, True)
            if not g.success:  # a bad request (an unknown style, a path outside the roots): no lambda helps
                raise ValueError(g.message)
            r = self._call(self.retarget, RetargetMotion.Request(motion=g.motion, publish=False),
                           "/retarget/retarget", GENERATE_TIMEOUT_S)
            if not r.success:
                return None, f"the retargeter refused it ({r.message})"
            if not r.reference.feasibility.feasible:
                return None, "infeasible for the G1 (" + "; ".join(r.reference.feasibility.reasons) + ")"
            return reference_from_msg(r.reference), ""

        with self.auto_busy:
            choice = choose_intensity(make_reference, self.predictor(), lam_max,
                                      IntensityConfig(min_success=ms or 0.95, rollouts=self.predictor_rollouts))
        if choice.lam is None:
            raise ValueError(f"auto lambda: no intensity up to {lam_max:g} is executable: " + "; ".join(choice.report()))
        g = self._ask(req, choice.lam, req.candidate)  # the chosen one again (same seed: the same motion), published
        if not g.success:
            raise ValueError(g.message)
        res.success, res.motion = True, g.motion
        res.chosen_intensity, res.predicted_success = float(choice.lam), float(choice.predicted)
        res.intensity_trials = choice.report()
        res.message = (f"{g.message}; auto lambda: {choice.lam:g} chosen (predicted success "
                       f"{100 * choice.predicted:.0f} %, {self.predictor_rollouts} rollouts)")

    # ------------------------------------------------------------------ the service
    def on_change(self, req, res):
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
        except Exception as e:  # noqa: BLE001 - the director keeps serving
            res.success, res.message = False, f"internal error: {type(e).__name__}: {e}"
        res.change_time_s = float(time.monotonic() - t0)
        if res.success:  # (one logging call site may not change severity between calls: rclpy refuses)
            self.node.get_logger().info(f"change: {res.message} ({res.change_time_s:.2f} s)")
        else:
            self.node.get_logger().error(f"change refused: {res.message} ({res.change_time_s:.2f} s)")
        return res

    def _change(self, req, res, t0: float) -> None:
        from retarget_node.splice import max_step

        RegenerateMotion, RetargetMotion, UpdateReference, _ = self._types
        g = float(req.style_intensity)
        if not math.isfinite(g):
            raise ValueError(f"style_intensity {g} must be a finite number")
        for name in ("blend_s", "lead_s"):
            v = float(getattr(req, name))
            if not (math.isfinite(v) and 0.0 <= v <= 30.0):
                raise ValueError(f"{name} {v} must be finite, in [0, 30] s (0 = default)")
        with self.lock:
            status = self.status
        held_until = time.monotonic() + HOLD_WAIT_S
        while status is not None and status[1].mode == self._hold and time.time() - status[0] <= 2.0:
            # a running trial whose state stream stalled: the tracker holds the robot until the state comes back
            if time.monotonic() > held_until:
                raise ValueError(f"the tracker is holding the robot ({status[1].message}) for more than "
                                 f"{HOLD_WAIT_S:g} s: no change until it tracks again")
            time.sleep(0.01)
            with self.lock:
                status = self.status
        if status is None or status[1].mode != self._tracking or time.time() - status[0] > 2.0:
            why = "no /tracker/status received" if status is None else \
                f"the tracker's last status is {('idle', 'tracking', 'hold', 'stopped')[min(status[1].mode, 3)]}" \
                + ("" if time.time() - status[0] <= 2.0 else f", {time.time() - status[0]:.1f} s ago")
            raise ValueError(f"no trial is running: nothing to change ({why})")
        ref_id = status[1].reference_id
        motion_id = ref_id[len("ref-"):] if ref_id.startswith("ref-") else ""
        with self.lock:
            frames = self.frames.get(motion_id)
        if frames is None:
            raise ValueError(f"the running reference {ref_id!r} is not of a motion the generator published on "
                             f"/style_gen/motion while the director listened: nothing to regenerate")
        fps = self.ref_fps
        blend = int(round((float(req.blend_s) or 0.5) * fps))
        lead = float(req.lead_s)
        for attempt in range(RETRIES):
            with self.lock:
                wall, st = self.status
            plan = plan_splice(int(st.frame), max(time.time() - wall, 0.0), fps, GEN_FPS, self.rate.rate(),
                               self.expected_s, lead)
            if plan.from_frame >= frames - 2:
                raise ValueError(f"the running trial ends before a change could take over: the robot is at "
                                 f"{st.frame / fps:.1f} s of {(frames - 1) / GEN_FPS:.1f} s, and a change takes "
                                 f"effect {plan.splice_frame / fps - st.frame / fps:.1f} s later "
                                 f"(the 1 s preview + a {plan.lead_s:.1f} s lead)")
            t_gen = t_attempt = time.monotonic()
            gen = self._call(self.regenerate, RegenerateMotion.Request(
                motion_id=motion_id, from_frame=int(plan.from_frame), style_intensity=g, style=str(req.style),
                blend_frames=int(round(blend / fps * GEN_FPS))), "/style_gen/regenerate")
            if not gen.success:
                raise ValueError(gen.message)
            t_ret = time.monotonic()
            ret = self._call(self.retarget, RetargetMotion.Request(motion=gen.motion, publish=True, splice_onto=ref_id,
                                                                   splice_frame=plan.splice_frame, blend_frames=blend),
                             "/retarget/retarget")
            if not ret.success:
                raise ValueError(f"retarget refused the splice: {ret.message}")
            if not ret.reference.feasibility.feasible:
                raise ValueError("the spliced reference is infeasible for the G1, the robot goes on with the running "
                                 "one: " + "; ".join(ret.reference.feasibility.reasons))
            t_up = time.monotonic()
            up = self._call(self.update, UpdateReference.Request(reference=ret.reference,
                                                                 splice_frame=plan.splice_frame),
                            "/tracker/update_reference")
            self.node.get_logger().info(
                f"change attempt {attempt + 1}: regenerate {t_ret - t_gen:.2f} s, retarget {t_up - t_ret:.2f} s, "
                f"swap {time.monotonic() - t_up:.2f} s: {'taken' if up.success else up.message}")
            if up.success:
                break
            if not up.message.startswith("too late") or attempt == RETRIES - 1:
                raise ValueError(f"the tracker refused the new reference: {up.message}")
            # planned again with what this attempt really took (a loaded machine: 4x the expected time, measured),
            # and at least twice the lead
            took = time.monotonic() - t_attempt
            self.expected_s = max(self.expected_s, took)
            lead = max(2.0 * plan.lead_s, self.rate.rate() * took * 1.5 + 0.1)
        self.expected_s = 0.5 * self.expected_s + 0.5 * (time.monotonic() - t0)
        q = np.asarray(ret.reference.joint_positions).reshape(-1, 29)
        at = plan.splice_frame
        lo, hi = max(at - 1, 0), min(at + blend + 1, len(q) - 1)
        res.max_splice_step_rad = max_step(q[lo:hi + 1])
        res.max_reference_step_rad = max(max_step(q[:at]), max_step(q[hi:]))
        res.success = True
        res.motion_id, res.reference_id = gen.motion.motion_id, ret.reference.reference_id
        res.splice_frame, res.splice_time_s = int(at), float(at / fps)
        res.committed_frame = int(up.committed_frame)
        res.message = (f"{gen.message}; {res.reference_id} takes over at frame {at} ({res.splice_time_s:.2f} s; the "
                       f"tracker had committed through frame {up.committed_frame}); largest joint step around the "
                       f"splice {res.max_splice_step_rad:.3f} rad (the reference's own {res.max_reference_step_rad:.3f})")
