"""The main job: stylized motion -> G1 reference -> tracked on the simulated G1 -> rosbag2 + report.

    python -m styleg1_bringup.demo [--content walk|CLIP|file.bvh] [--style proud|file.bvh] [--intensity 0.5]
                                   [--seed 0] [--duration 0] [--realtime] [--robot sim|unitree-sim] [--no-video]
                                   [--style-parts upper|lower] [--auto-intensity] [--change-at T:LAMBDA[:STYLE]]
                                   [--out runs/demo-...]

Five nodes run as separate processes over DDS (loopback): style_gen_node, retarget_node, tracker_node,
g1_sim_bridge (lockstep by default) and the trial recorder. ``--robot unitree-sim`` puts the real robot's path in
the bridge's place: g1_hw_bridge in front of g1_sim_bridge.unitree_sim, a simulated G1 behind Unitree's lowcmd /
lowstate (six processes). The run folder gets the bag, a plot, an MP4 of
the G1 and summary.json (success, tracking error, FSF / A_pos / J_pos of the reference and of the executed
motion, the time of every stage). Content and style are library ids of the shipped generator (``walk``,
``proud``; no data set needed), clip names of the data set, or BVH paths (from any folder: the generator is told
to allow the folders of the files named). A stage that cannot do its part
says so: without a trained generator a BVH content is sent to the robot unstylized, and every stage that
fails (a node died, a request was refused) ends the trial as failed with the reason.

:class:`MainJob` keeps the graph up across trials; the fault tests kill and restart its nodes between and
during trials.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from styleg1_common.paths import data_root

from styleg1_bringup.graph import Graph, NodeSpec, python_module
from styleg1_bringup.jsonio import write_json
from styleg1_ros.params import ros_params
from styleg1_ros.interfaces import BRIDGE_TOPICS
from styleg1_bringup.recorder import LINKED_LINE, MATCHED_LINE

DEFAULT_CONTENT = "walk"
DEFAULT_STYLE = "proud"
# the robot behind /g1/*: the simulated bridge, or the hardware bridge in front of the simulated robot that
# speaks Unitree's lowcmd / lowstate (the path a real G1 takes, proven sim-to-sim)
ROBOT_NODES = {"sim": ("g1_sim_bridge",), "unitree-sim": ("unitree_sim", "g1_hw_bridge")}
# stopped in this order: the hardware bridge before the robot it commands (a robot that stops first is a stale link)
ROBOT_STOP_ORDER = {"sim": ("g1_sim_bridge",), "unitree-sim": ("g1_hw_bridge", "unitree_sim")}
GRAPH_NODES = ("style_gen_node", "retarget_node", "tracker_node")
NODES = ("trial_recorder", *ROBOT_NODES["sim"], *GRAPH_NODES)


def nodes_for(robot: str) -> tuple[str, ...]:
    if robot not in ROBOT_NODES:
        raise ValueError(f"unknown robot {robot!r}; expected one of {sorted(ROBOT_NODES)}")
    return ("trial_recorder", *ROBOT_NODES[robot], *GRAPH_NODES)


# what the other nodes publish during a trial: the recorder must have matched them before it starts
TRIAL_TOPICS = ("/style_gen/motion", "/reference", "/tracker/status", "/g1/joint_targets")


# the processes each stage cannot do without (the recorder is needed throughout: no bag, no trial)
def needs(robot: str) -> dict[str, tuple[str, ...]]:
    return {"generate": ("style_gen_node",), "retarget": ("retarget_node",),
            "track": (*ROBOT_NODES[robot], "tracker_node")}


def resolve_motion(name_or_path: str) -> str:
    """A BVH path or a data-set clip name -> BVH path; anything else is passed on as a library id."""
    p = Path(name_or_path)
    if p.suffix.lower() == ".bvh":
        return str(p.resolve())
    root = data_root() / "bandai_namco_motion" / "dataset"
    hits = sorted(root.rglob(f"{name_or_path}.bvh")) if root.is_dir() and "/" not in name_or_path else []
    return str(hits[0]) if hits else name_or_path


@dataclass
class TrialOutcome:
    success: bool
    reason: str
    stages: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    tracking_error: float = float("nan")
    tracked_s: float = 0.0
    reference: object | None = None  # style_msgs/RobotReference sent to the tracker
    track_window: tuple[float, float] | None = None  # monotonic clock: the tracking stage's start and end
    chosen_intensity: float = float("nan")  # the lambda generated at (auto_intensity: the one chosen)
    changes: list = field(default_factory=list)  # --change-at: each live change asked and its answer


class MainJob:
    """The five-process graph of the main job, kept up across trials."""

    def __init__(self, out: Path, realtime: bool = False, node_args: dict[str, list[str]] | None = None,
                 robot: str = "sim"):
        self.out = Path(out)
        self.mode = "realtime" if realtime else "lockstep"
        self.robot = robot
        self.nodes = nodes_for(robot)
        self.needs = needs(robot)
        self.node_args = node_args or {}
        self.graph = Graph(self.out / "logs")
        self.client = None
        self.bags: list[Path] = []
        self.stage = "idle"  # the stage of the running trial (the fault tests kill nodes by it)

    # ------------------------------------------------------------------ processes
    def spec(self, name: str, bag: Path | None = None) -> NodeSpec:
        extra = self.node_args.get(name, [])
        if name == "trial_recorder":
            return python_module(name, "styleg1_bringup.recorder", "--out", bag, "--mode", self.mode,
                                 "--wait-publishers", *BRIDGE_TOPICS, "--wait-linked", *TRIAL_TOPICS, *extra)
        if name == "g1_sim_bridge":
            return python_module(name, "g1_sim_bridge.node",
                                 *ros_params(mode=self.mode, stats_out=self.out / "bridge_stats.json"), *extra)
        if name == "unitree_sim":
            return python_module(name, "g1_sim_bridge.unitree_sim",
                                 *ros_params(mode=self.mode, stats_out=self.out / "unitree_sim_stats.json"), *extra)
        if name == "g1_hw_bridge":
            return python_module(name, "g1_hw_bridge.node",
                                 *ros_params(mode=self.mode, sim_reset=True, stats_out=self.out / "hw_bridge_stats.json"),
                                 *extra)
        module = {"style_gen_node": "style_gen_node.node", "retarget_node": "retarget_node.node",
                  "tracker_node": "tracker_node.node"}[name]
        if name == "tracker_node":
            return python_module(name, module, *ros_params(mode=self.mode, stats_out=self.out / "tracker_stats.json"),
                                 *extra)
        return python_module(name, module, *extra)

    def _start_recorder(self) -> None:
        bag = self.out / ("bag" if not self.bags else f"bag-{len(self.bags) + 1}")
        self.bags.append(bag)
        self.graph.start(self.spec("trial_recorder", bag))

    def start(self) -> float:
        from styleg1_bringup.client import GraphClient

        t = time.monotonic()
        self._start_recorder()
        for name in self.nodes[1:]:
            self.graph.start(self.spec(name), wait_ready=120)
        if not self.graph.nodes["trial_recorder"].wait_for(MATCHED_LINE, 60):
            raise RuntimeError("the recorder received nothing from the bridge")
        if not self.graph.nodes["trial_recorder"].wait_for(LINKED_LINE, 60):
            # a trial's first messages would be lost (measured: a fast lockstep trial's first 5.6 s of
            # /tracker/status missing from the bag when the tracker's publisher was matched late)
            raise RuntimeError(f"the recorder did not match the publishers of {TRIAL_TOPICS} within 60 s")
        self.client = GraphClient("styleg1_main_job")
        from styleg1_bringup.director import TrialDirector

        # the trials' live changes (/trial/change_style) and auto intensity (/trial/generate), in this process and context
        self.director = TrialDirector(self.client.ctx)
        self.director.wait_ready()
        return time.monotonic() - t

    def restart(self, name: str) -> None:
        """Restart one node (a recorder restarts into a new bag folder); the rest keep running."""
        if name == "trial_recorder":
            from style_msgs.srv import ResetSim

            self.graph.nodes[name].stop()
            self._start_recorder()
            # an idle lockstep bridge is silent; after a reset it re-announces its state until commanded
            self.client.call(ResetSim, "/g1/reset", ResetSim.Request(mode=ResetSim.Request.MODE_DEFAULT), timeout=30,
                             resend_after=2.0)
            if not self.graph.nodes[name].wait_for(MATCHED_LINE, 60):
                raise RuntimeError("the restarted recorder received nothing from the bridge")
            if not self.graph.nodes[name].wait_for(LINKED_LINE, 60):
                raise RuntimeError(f"the restarted recorder did not match the publishers of {TRIAL_TOPICS}")
        else:
            self.graph.nodes[name].stop()
            self.graph.start(self.spec(name), wait_ready=120)
            self._ping(name)

    def _ping(self, name: str) -> None:
        """A refused request answered end to end: the restarted server's replies reach us."""
        from style_msgs.srv import GenerateMotion, ResetSim, RetargetMotion

        if name == "style_gen_node":
            self.client.call(GenerateMotion, "/style_gen/generate", GenerateMotion.Request(), timeout=60, resend_after=2.0)
        elif name == "retarget_node":
            self.client.call(RetargetMotion, "/retarget/retarget", RetargetMotion.Request(), timeout=60, resend_after=2.0)
        elif name == "tracker_node":
            # a goal the restarted server refuses (no frames): the action's request and result channels are
            # matched before the next trial sends its goal (a goal lost to discovery cost the trial 10 s)
            from style_msgs.action import TrackReference
            from style_msgs.msg import RobotReference

            self.client.run_action(TrackReference, "/tracker/track",
                                   TrackReference.Goal(reference=RobotReference(), reset_to_start=False), timeout=60,
                                   resend_after=2.0)
        elif name in ROBOT_NODES[self.robot]:
            self.client.call(ResetSim, "/g1/reset", ResetSim.Request(mode=ResetSim.Request.MODE_DEFAULT), timeout=60,
                             resend_after=2.0)

    def dead(self, needed: tuple[str, ...] | None = None) -> str | None:
        """Why a stage needing ``needed`` (+ the recorder; default: every node) cannot go on, or None."""
        want = set(self.nodes if needed is None else (*needed, "trial_recorder"))
        d = {n: c for n, c in self.graph.dead().items() if n in want}
        return ("node(s) died: " + ", ".join(f"{n} (exit code {c})" for n, c in d.items())) if d else None

    def close(self) -> dict:
        if getattr(self, "director", None) is not None:
            self.director.close()
            self.director = None
        if self.client is not None:
            self.client.close()
            self.client = None
        return self.graph.stop(order=["tracker_node", *ROBOT_STOP_ORDER[self.robot], "retarget_node", "style_gen_node",
                                      "trial_recorder"])

    def __enter__(self) -> "MainJob":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ one trial
    def trial(self, content: str, style: str, guidance: float = 0.5, seed: int = 0, steps: int = 0,
              duration_s: float = 0.0, track_timeout: float = 900.0, style_parts: str = "",
              auto_intensity: bool = False, changes: list[tuple[float, float, str]] | None = None) -> TrialOutcome:
        """generate -> retarget -> track; every failure ends the trial with the stage and the reason."""
        from style_msgs.action import TrackReference
        from style_msgs.srv import GenerateMotion, RetargetMotion

        from styleg1_bringup.client import StageAborted

        o = TrialOutcome(False, "")
        content = resolve_motion(content)
        style = resolve_motion(style)

        stage = "generate"

        def abort() -> str | None:
            return self.dead(self.needs[stage])

        try:
            self.stage = stage
            why = self.dead()
            if why:
                raise StageAborted(why)
            t = time.monotonic()
            req = GenerateMotion.Request(content=content, style=style, style_intensity=float(guidance), seed=int(seed),
                                         steps=int(steps), duration_s=float(duration_s), style_parts=str(style_parts),
                                         auto_intensity=bool(auto_intensity))
            # auto intensity is the trial director's (it retargets and predicts the tracking of each candidate)
            gen = self.client.call(GenerateMotion, "/trial/generate" if auto_intensity else "/style_gen/generate",
                                   req, timeout=600 if auto_intensity else 300, abort=abort,
                                   resend_after=None if auto_intensity else 60.0)
            o.timings["generate_s"] = time.monotonic() - t
            if gen.success:
                motion = gen.motion
                o.chosen_intensity = float(gen.chosen_intensity)
                o.stages["generate"] = f"ok: {gen.message}"
            elif content.lower().endswith(".bvh") and gen.message.startswith("generator not trained"):
                from retarget_node.convert import joints_to_human_motion
                from retarget_node.human_input import load_bvh_rep103

                joints, fps = load_bvh_rep103(content)
                motion = joints_to_human_motion(joints, fps, motion_id=f"content:{Path(content).stem}",
                                                content=Path(content).stem, style="(unstylized)")
                o.stages["generate"] = f"NOT AVAILABLE ({gen.message}); the content motion is used unstylized"
            else:
                o.stages["generate"] = f"refused: {gen.message}"
                o.reason = f"generate refused: {gen.message}"
                return o
            print(f"[demo] generate: {o.stages['generate']}", flush=True)
            stage = self.stage = "retarget"
            t = time.monotonic()
            ret = self.client.call(RetargetMotion, "/retarget/retarget",
                                   RetargetMotion.Request(motion=motion, publish=True), timeout=300, abort=abort,
                                   resend_after=30.0)
            o.timings["retarget_s"] = time.monotonic() - t
            if not ret.success:
                o.stages["retarget"] = f"refused: {ret.message}"
                o.reason = f"retarget refused: {ret.message}"
                return o
            ref = o.reference = ret.reference
            o.stages["retarget"] = (f"ok: {ref.num_frames} frames at {ref.fps:.0f} Hz, feasible={ref.feasibility.feasible}"
                                    + (f" ({'; '.join(ref.feasibility.reasons)})" if not ref.feasibility.feasible else ""))
            print(f"[demo] retarget: {o.stages['retarget']}", flush=True)
            stage = self.stage = "track"
            t = time.monotonic()
            live = self._live_changes(changes or [], float(ref.fps), o)
            try:
                res = self.client.run_action(TrackReference, "/tracker/track",
                                             TrackReference.Goal(reference=ref, start_frame=0, reset_to_start=True),
                                             timeout=track_timeout, abort=abort)
            finally:
                live.set()
            o.track_window = (t, time.monotonic())
            o.timings["track_s"] = o.track_window[1] - t
            tracker_log = "\n".join(self.graph.nodes["tracker_node"].lines)
            controller = "PD playback (no trained policy)" if "PD playback" in tracker_log else "policy"
            o.stages["track"] = f"{'success' if res.success else 'FAILED'}: {res.reason} ({controller})"
            print(f"[demo] track: {o.stages['track']}", flush=True)
            o.success, o.reason = bool(res.success), res.reason
            o.tracking_error, o.tracked_s = float(res.tracking_error), float(res.duration_s)
        except (StageAborted, TimeoutError, RuntimeError) as e:
            o.stages[stage] = f"FAILED: {e}"
            o.success, o.reason = False, f"{stage}: {e}"
            print(f"[demo] {stage}: FAILED: {e}", flush=True)
            return o
        finally:
            self.stage = "idle"
        # a trial whose recording broke is not a trial anyone can check
        rec = self.graph.nodes["trial_recorder"]
        if not rec.alive:
            o.success, o.reason = False, f"trial_recorder died (exit code {rec.returncode}): the recording is incomplete"
        return o


    def _live_changes(self, changes: list[tuple[float, float, str]], fps: float, o: TrialOutcome) -> threading.Event:
        """``--change-at T:lambda[:style]``: each change asked of the trial director when the running reference
        reaches T s (robot clock); a thread of its own while the tracking stage waits. Set the event to stop it."""
        from style_msgs.msg import TrackingStatus
        from style_msgs.srv import ChangeStyle

        done = threading.Event()
        if not changes:
            return done

        def worker() -> None:
            for at_s, lam, style in sorted(changes):
                while not done.is_set():
                    with self.director.lock:
                        st = self.director.status
                    if st is not None and st[1].mode == TrackingStatus.MODE_TRACKING and st[1].frame >= at_s * fps:
                        break
                    done.wait(0.02)
                if done.is_set():
                    o.changes.append({"at_s": at_s, "style_intensity": lam, "style": style, "success": False,
                                      "message": "the trial ended before this change was due"})
                    continue
                r = self.director.on_change(ChangeStyle.Request(style_intensity=float(lam), style=style),
                                            ChangeStyle.Response())
                o.changes.append({"at_s": at_s, "style_intensity": lam, "style": style, "success": bool(r.success),
                                  "message": r.message, "splice_time_s": float(r.splice_time_s) if r.success else None,
                                  "change_time_s": float(r.change_time_s)})
                print(f"[demo] change at {at_s:g} s to lambda {lam:g}{' ' + style if style else ''}: "
                      f"{'ok' if r.success else 'refused'}: {r.message}", flush=True)

        threading.Thread(target=worker, daemon=True, name="live_changes").start()
        return done


class Stopped(Exception):
    """The main job was asked to stop (SIGTERM / SIGINT): its nodes are stopped and the summary written."""


def _raise_stopped(signum, _frame) -> None:
    raise Stopped(f"stopped by {signal.Signals(signum).name}")


def run(args: argparse.Namespace) -> dict:
    """The main job. Whatever happens (a node error, a stage timeout, SIGTERM), the graph is stopped and
    ``summary.json`` says how far it got and why it ended."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=False)
    t_all = time.monotonic()
    summary: dict = {"content": args.content, "style": args.style, "style_intensity": args.guidance, "seed": args.seed,
                     "style_parts": getattr(args, "style_parts", ""),
                     "auto_intensity": bool(getattr(args, "auto_intensity", False)),
                     "robot": getattr(args, "robot", "sim"),
                     "clock_mode": "realtime" if args.realtime else "lockstep", "success": False, "reason": ""}
    timings: dict = {}
    o = TrialOutcome(False, "")
    try:
        with MainJob(out, realtime=args.realtime, node_args=getattr(args, "node_args", None),
                     robot=getattr(args, "robot", "sim")) as job:
            try:
                timings["start_graph_s"] = job.start()
                o = job.trial(args.content, args.style, args.guidance, args.seed, args.steps, args.duration,
                              track_timeout=args.track_timeout, style_parts=getattr(args, "style_parts", ""),
                              auto_intensity=getattr(args, "auto_intensity", False),
                              changes=getattr(args, "change_at", None))
                time.sleep(0.3)  # let the recorder drain what is in flight
            finally:
                summary["exit_codes"] = job.close()
    except (Stopped, KeyboardInterrupt, RuntimeError, TimeoutError) as e:
        o.success, o.reason = False, o.reason or f"main job: {e}"
        print(f"[demo] FAILED: {o.reason}", flush=True)
    timings.update(o.timings)
    summary.update({"stages": o.stages, "success": o.success, "reason": o.reason, "tracking_error": o.tracking_error,
                    "tracked_s": o.tracked_s, "chosen_intensity": o.chosen_intensity})
    if getattr(args, "change_at", None):
        summary["changes"] = o.changes
    t = time.monotonic()
    from styleg1_bringup.analysis import bag_report

    try:
        rep = bag_report(out / "bag", out, video=not args.no_video)
        for k in ("reference_metrics", "executed_metrics", "path", "estimate", "style", "video", "plot", "robot"):
            if k in rep:
                summary[k] = rep[k]
    except Exception as e:  # noqa: BLE001 - a bag that cannot be analysed must not lose the summary
        summary["report_error"] = f"{type(e).__name__}: {e}"
    timings["report_s"] = time.monotonic() - t
    timings["total_s"] = time.monotonic() - t_all
    summary["timings"] = timings
    bridge = out / "bridge_stats.json"
    stats = json.loads(bridge.read_text()) if bridge.is_file() else {}
    summary["bridge"] = {k: stats.get(k) for k in ("mode", "sim_time_s", "commands", "rejected", "cpu_share", "ticks",
                                                   "state_to_command")}
    if o.track_window is not None and stats.get("state_to_command_samples"):
        summary["bridge"]["state_to_command_during_trial"] = window_percentiles(stats["state_to_command_samples"],
                                                                                o.track_window)
    for name in ("hw_bridge", "unitree_sim"):
        f = out / f"{name}_stats.json"
        if f.is_file():
            summary[name] = json.loads(f.read_text())
    if "hw_bridge" in summary and o.track_window is not None:
        # the safety machine's faults while the trial ran (its clock is the monotonic clock in realtime, the robot's
        # own in lockstep): before the trial's reset a damped simulated robot lies down, which a robot in its gantry
        # would not
        hw, (lo, hi) = summary["hw_bridge"], o.track_window
        if hw.get("mode") == "realtime":
            hw["faults_during_trial"] = [f for f in hw.get("faults", []) if lo <= float(f.split(":")[0]) <= hi]
            hw["state_to_lowcmd_during_trial"] = window_percentiles(hw.get("state_to_lowcmd_samples", []), (lo, hi))
    if "hw_bridge" in summary:
        summary["hw_bridge"].pop("state_to_lowcmd_samples", None)  # the bridge's stats file keeps every sample
    tracker = out / "tracker_stats.json"
    tstats = json.loads(tracker.read_text()) if tracker.is_file() else {}
    if tstats.get("trials"):
        summary["tracker_latency"] = tstats["trials"][-1].get("latency")
    write_json(out / "summary.json", summary, reasons={
        "tracking_error": f"no tracking error: the trial did not track ({summary.get('reason') or 'not started'})",
        "chosen_intensity": f"no motion was generated ({summary.get('reason') or 'not started'})"})
    return summary


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="styleg1_bringup.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--content", default=DEFAULT_CONTENT, help="library id, data-set clip name, or BVH path")
    ap.add_argument("--style", default=DEFAULT_STYLE, help="library style id, or a BVH exemplar path")
    ap.add_argument("--intensity", "--guidance", dest="guidance", type=float, default=0.5,
                    help="style intensity lambda (GenerateMotion.style_intensity): 0 the content as it is, 1 the "
                         "exemplar's style; up to the node's max_intensity, 5 (the sampler's guidance weight is 2 "
                         "lambda)")
    ap.add_argument("--style-parts", choices=("", "upper", "lower"), default="",
                    help="style only the upper body (legs, root and path stay the content's) or only the legs")
    ap.add_argument("--auto-intensity", action="store_true",
                    help="the largest lambda up to --intensity whose G1 reference passes the feasibility filter and "
                         "whose predicted tracking success is >= 0.95 (the trial director's /trial/generate)")
    ap.add_argument("--change-at", type=_change_at, action="append", default=[], metavar="T:LAMBDA[:STYLE]",
                    help="while the robot executes the motion, change lambda (and optionally the style) when the "
                         "reference reaches T s, through the trial director's /trial/change_style; repeatable "
                         "(e.g. --change-at 3:1 --change-at 6:0:elderly)")
    ap.add_argument("--list", action="store_true", help="print the library's content and style ids and exit")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=0, help="DDIM schedule length (0: the node's default, 10)")
    ap.add_argument("--duration", type=float, default=0.0, help="seconds of motion (0: the content's length, <= 10 s)")
    ap.add_argument("--realtime", action="store_true", help="bridge paced to the wall clock instead of lockstep")
    ap.add_argument("--robot", choices=sorted(ROBOT_NODES), default="sim",
                    help="sim: the simulated bridge; unitree-sim: the hardware bridge (g1_hw_bridge) in front of a "
                         "simulated G1 speaking Unitree's lowcmd / lowstate, i.e. the real robot's path")
    ap.add_argument("--no-video", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--track-timeout", type=float, default=900.0, help="s of wall time the tracking stage may take")
    ap.add_argument("--params-file", type=Path, default=None,
                    help="ROS 2 parameters YAML given to every node (sections by node name, e.g. tracker_node: "
                         "ros__parameters: stale_periods: 5; see docs/params.example.yaml)")
    args = ap.parse_args(argv)
    if args.list:
        return args
    # the options are checked here, before seconds of graph start-up, against the generator's own limits
    from style_gen_node.service import ServiceConfig

    limits = ServiceConfig()
    if not 0.0 <= args.guidance <= limits.max_intensity:
        ap.error(f"--intensity {args.guidance:g}: lambda must lie in [0, {limits.max_intensity:g}]")
    if not 0 <= args.steps <= limits.max_steps:
        ap.error(f"--steps {args.steps}: 0 (the default, {limits.sampler.steps}) or 1..{limits.max_steps}")
    if not args.duration >= 0.0:
        ap.error(f"--duration {args.duration:g}: 0 (the content's length) or more seconds")
    ids = _library_ids()
    for opt, value, kind in (("--content", args.content, "contents"), ("--style", args.style, "styles")):
        if kind == "styles" and any(c in value for c in "+*"):
            continue  # a blend: the node parses and checks it
        p = Path(resolve_motion(value))
        if p.suffix.lower() == ".bvh":
            if not p.is_file():
                ap.error(f"{opt} {value}: no such BVH file")
        elif ids[kind] and value not in ids[kind]:
            ap.error(f"{opt} {value!r}: not a library id, a data-set clip or a BVH file; library {kind}: "
                     f"{', '.join(ids[kind])} (--list)")
    for at_s, lam, style in args.change_at:
        if not 0.0 <= lam <= limits.max_intensity:
            ap.error(f"--change-at {at_s:g}:{lam:g}: lambda must lie in [0, {limits.max_intensity:g}]")
        if style and not any(c in style for c in "+*") and ids["styles"] and style not in ids["styles"] \
                and Path(resolve_motion(style)).suffix.lower() != ".bvh":
            ap.error(f"--change-at {at_s:g}:{lam:g}:{style}: not a library style or a BVH file (--list)")
    args.out = args.out or Path("runs") / f"demo-{time.strftime('%Y%m%d-%H%M%S')}"
    args.node_args = {}
    if args.params_file is not None:
        if not args.params_file.is_file():
            ap.error(f"--params-file {args.params_file}: no such file")
        file_args = ["--ros-args", "--params-file", str(args.params_file.resolve())]
        args.node_args = {n: list(file_args) for n in nodes_for(args.robot)[1:]}
    if args.change_at and not args.realtime:
        if args.robot != "sim":
            ap.error("--change-at with --robot unitree-sim needs --realtime (its simulated G1 has no paced lockstep)")
        # a live change is planned against the robot's clock: lockstep no faster than the wall clock, as a robot runs
        args.node_args["g1_sim_bridge"] = args.node_args.get("g1_sim_bridge", []) + ros_params(lockstep_speed=1.0)
    # a BVH named on the command line may come from any folder: the generator is told to allow the folders named
    bvh_dirs = sorted({str(Path(resolve_motion(v)).resolve().parent)
                       for v in (args.content, args.style, *(c[2] for c in args.change_at))
                       if v and Path(resolve_motion(v)).suffix.lower() == ".bvh"})
    if bvh_dirs:
        from styleg1_common.paths import repo_root

        roots = [str(data_root()), str(repo_root()), *bvh_dirs]
        args.node_args["style_gen_node"] = args.node_args.get("style_gen_node", []) + ros_params(allowed_root=roots)
    return args


def _change_at(text: str) -> tuple[float, float, str]:
    """``T:LAMBDA[:STYLE]`` -> (T s, lambda, style or "")."""
    parts = text.split(":", 2)
    try:
        at_s, lam = float(parts[0]), float(parts[1])
    except (IndexError, ValueError):
        raise argparse.ArgumentTypeError(f"{text!r}: expected T:LAMBDA[:STYLE], e.g. 3:1 or 6:0:elderly") from None
    if not (math.isfinite(at_s) and at_s > 0.0 and math.isfinite(lam)):
        raise argparse.ArgumentTypeError(f"{text!r}: T must be > 0 s and lambda a finite number")
    return at_s, lam, parts[2] if len(parts) > 2 else ""


def window_percentiles(samples: list, window: tuple[float, float]) -> dict:
    """p50 / p99 / max of the (monotonic time s, latency ms) samples inside ``window`` (the tracking stage): the
    latency while the robot was tracking, not while the graph started or the robot was reset."""
    import numpy as np

    from styleg1_ros.realtime import percentiles_ms

    a = np.asarray(samples, dtype=np.float64).reshape(-1, 2)
    return percentiles_ms(a[(a[:, 0] >= window[0]) & (a[:, 0] <= window[1]), 1] * 1e-3)


def _library_ids() -> dict[str, list[str]]:
    from style_gen_node.library import library_ids

    return library_ids()


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.list:
        ids = _library_ids()
        print("contents: " + ", ".join(ids["contents"]))
        print("styles:   " + ", ".join(ids["styles"]))
        print("(or a data-set clip name such as dataset-2_walk_proud_001, or a BVH path)")
        return 0
    signal.signal(signal.SIGTERM, _raise_stopped)
    signal.signal(signal.SIGINT, _raise_stopped)
    print(f"[demo] ROS domain {os.environ.get('ROS_DOMAIN_ID')}, run folder {args.out}", flush=True)
    summary = run(args)
    print(json.dumps({k: summary[k] for k in ("stages", "success", "reason", "tracking_error", "timings")
                      if k in summary}, indent=2))
    for k in ("reference_metrics", "executed_metrics"):
        if k in summary:
            print(f"{k}: " + ", ".join(f"{n} {v:.4g}" for n, v in summary[k].items()))
    for n, stages in enumerate((summary.get("style") or {}).get("judges", {}).values(), 1):
        said = [f"{k} {v['style_named']} ({100 * v['style_named_p']:.0f} %) {v['content_named']}"
                for k, v in stages.items() if "style_named" in v]
        if said:
            print(f"[demo] judge {n} reads (asked: {summary['style'].get('style_label')}, "
                  f"{summary['style'].get('content_label')}): " + "; ".join(said), flush=True)
    hw = summary.get("hw_bridge") or {}
    faults = hw.get("faults_during_trial", hw.get("faults", []))
    if faults:  # the safety machine's own words, not only inside summary.json
        print("[demo] hardware bridge safety faults: " + "; ".join(map(str, faults)), flush=True)
    made = [n for n in ("bag/", "trial.png", "g1.mp4", "summary.json", "logs/") if (Path(args.out) / n).exists()]
    print(f"[demo] run folder: {args.out} ({', '.join(made)})")
    print(f"[demo] trial {'succeeded' if summary['success'] else 'FAILED: ' + str(summary.get('reason'))}; exit code "
          f"{0 if summary['success'] else 1}", flush=True)
    return 0 if summary["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
