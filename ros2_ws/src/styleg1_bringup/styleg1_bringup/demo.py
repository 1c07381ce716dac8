"""The main job: stylized motion -> G1 reference -> tracked on the simulated G1 -> rosbag2 + report.

    python -m styleg1_bringup.demo [--content CLIP_OR_BVH] [--style ID_OR_BVH] [--guidance 0.5] [--seed 0]
                                   [--realtime] [--out runs/demo-...]

Five nodes run as separate processes over DDS (loopback): style_gen_node, retarget_node, tracker_node,
g1_sim_bridge (lockstep by default) and the trial recorder. The run folder gets the bag, a plot, an MP4 of
the G1 and summary.json (success, tracking error, FSF / A_pos / J_pos of the reference and of the executed
motion, the time of every stage). A stage that cannot do its part says so in the summary and on the
console: without a trained generator the content motion goes to the robot unstylized; without a trained
tracking policy the tracker plays the reference back through PD. Nothing is passed off as what it is not.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from styleg1_bringup.graph import Graph, python_module
from styleg1_bringup.interfaces import BRIDGE_TOPICS, TOPICS
from styleg1_bringup.recorder import MATCHED_LINE

DEFAULT_CONTENT = "dataset-2_walk_normal_004"   # a held-out (test split) walk
DEFAULT_STYLE = "proud"


def data_root() -> Path:
    return Path(os.environ.get("STYLEG1_DATA", Path(__file__).resolve().parents[4].parent / "shared" / "data"))


def resolve_clip(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix.lower() == ".bvh":
        if not p.is_file():
            raise FileNotFoundError(f"content BVH {p} not found")
        return p
    hits = sorted((data_root() / "bandai_namco_motion" / "dataset").rglob(f"{name_or_path}.bvh"))
    if not hits:
        raise FileNotFoundError(f"no clip named {name_or_path!r} under {data_root()} (set STYLEG1_DATA)")
    return hits[0]


def run(args: argparse.Namespace) -> dict:
    from style_msgs.action import TrackReference
    from style_msgs.srv import GenerateMotion, RetargetMotion

    from retarget_node.convert import joints_to_human_motion
    from retarget_node.core import load_bvh_rep103
    from styleg1_bringup.client import GraphClient

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=False)
    timings: dict[str, float] = {}
    stages: dict[str, str] = {}
    t_all = time.monotonic()
    clip = resolve_clip(args.content)
    mode = "realtime" if args.realtime else "lockstep"
    summary: dict = {"content": str(clip), "style": args.style, "guidance_scale": args.guidance, "seed": args.seed,
                     "clock_mode": mode}
    with Graph(out / "logs") as graph:
        t = time.monotonic()
        graph.start(python_module("trial_recorder", "styleg1_bringup.recorder", "--out", out / "bag",
                                  "--wait-publishers", *BRIDGE_TOPICS))
        graph.start(python_module("g1_sim_bridge", "g1_sim_bridge.node", "--mode", mode, "--stats-out",
                                  out / "bridge_stats.json"))
        graph.start(python_module("style_gen_node", "style_gen_node.node"), wait_ready=120)
        graph.start(python_module("retarget_node", "retarget_node.node"), wait_ready=120)
        graph.start(python_module("tracker_node", "tracker_node.node"), wait_ready=120)
        if not graph.nodes["trial_recorder"].wait_for(MATCHED_LINE, 60):
            raise RuntimeError("the recorder received nothing from the bridge")
        timings["start_graph_s"] = time.monotonic() - t
        with GraphClient("styleg1_demo") as client:
            # 1. generate
            t = time.monotonic()
            req = GenerateMotion.Request(content=str(clip), style=args.style, guidance_scale=float(args.guidance),
                                         seed=int(args.seed), steps=int(args.steps), duration_s=0.0)
            gen = client.call(GenerateMotion, "/style_gen/generate", req, timeout=300)
            timings["generate_s"] = time.monotonic() - t
            if gen.success:
                motion = gen.motion
                stages["generate"] = f"ok: {gen.message}"
            else:
                joints, fps = load_bvh_rep103(clip)
                motion = joints_to_human_motion(joints, fps, motion_id=f"content:{clip.stem}", content=clip.stem,
                                                style="(unstylized)")
                stages["generate"] = f"NOT AVAILABLE ({gen.message}); the content motion is used unstylized"
            print(f"[demo] generate: {stages['generate']}", flush=True)
            # 2. retarget
            t = time.monotonic()
            ret = client.call(RetargetMotion, "/retarget/retarget", RetargetMotion.Request(motion=motion, publish=True),
                              timeout=300)
            timings["retarget_s"] = time.monotonic() - t
            if not ret.success:
                raise RuntimeError(f"retargeting failed: {ret.message}")
            ref = ret.reference
            stages["retarget"] = (f"ok: {ref.num_frames} frames at {ref.fps:.0f} Hz, feasible={ref.feasibility.feasible}"
                                  + (f" ({'; '.join(ref.feasibility.reasons)})" if not ref.feasibility.feasible else ""))
            print(f"[demo] retarget: {stages['retarget']}", flush=True)
            # 3. track
            t = time.monotonic()
            res = client.run_action(TrackReference, "/tracker/track",
                                    TrackReference.Goal(reference=ref, start_frame=0, reset_to_start=True),
                                    timeout=900)
            timings["track_s"] = time.monotonic() - t
            tracker_log = "\n".join(graph.nodes["tracker_node"].lines)
            controller = "PD playback (no trained policy shipped)" if "PD playback" in tracker_log else "policy"
            stages["track"] = f"{'success' if res.success else 'FAILED'}: {res.reason} ({controller})"
            print(f"[demo] track: {stages['track']}", flush=True)
            time.sleep(0.3)
        codes = graph.stop(order=["tracker_node", "g1_sim_bridge", "retarget_node", "style_gen_node", "trial_recorder"])
    summary.update({"stages": stages, "success": bool(res.success), "reason": res.reason,
                    "tracking_error": float(res.tracking_error), "tracked_s": float(res.duration_s),
                    "exit_codes": codes})
    # 4. report
    t = time.monotonic()
    from styleg1_bringup.analysis import executed_motion, foot_positions, motion_metrics, plot_trial, render_video
    from tracker_node.node import reference_from_msg

    r = reference_from_msg(ref)
    ee_names = list(ref.end_effector_names)
    from g1_robot import FOOT_BODIES

    feet_ref = r.end_effector_positions[:, [ee_names.index(b) for b in FOOT_BODIES]] if all(
        b in ee_names for b in FOOT_BODIES) else None
    if feet_ref is not None:
        summary["reference_metrics"] = motion_metrics(r.joint_positions, feet_ref, r.fps)
    bridge_stats = json.loads((out / "bridge_stats.json").read_text()) if (out / "bridge_stats.json").is_file() else {}
    m = executed_motion(out / "bag")
    if m.num_frames > 3:
        summary["executed_metrics"] = motion_metrics(m.joint_positions, foot_positions(m), m.fps)
        plot_trial(out / "bag", out / "trial.png")
        if not args.no_video:
            try:
                render_video(m, out / "g1.mp4")
                summary["video"] = str(out / "g1.mp4")
            except Exception as e:  # noqa: BLE001 - a missing GL/ffmpeg must not lose the trial
                summary["video"] = f"not rendered: {e}"
    timings["report_s"] = time.monotonic() - t
    timings["total_s"] = time.monotonic() - t_all
    summary["timings"] = timings
    summary["bridge"] = {k: bridge_stats.get(k) for k in ("mode", "sim_time_s", "commands", "rejected")}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="styleg1_bringup.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--content", default=DEFAULT_CONTENT, help="clip name in the data set, or a BVH path")
    ap.add_argument("--style", default=DEFAULT_STYLE, help="style id from the library, or a BVH exemplar path")
    ap.add_argument("--guidance", type=float, default=0.5, help="classifier-free guidance scale lambda")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=50, help="DDIM steps")
    ap.add_argument("--realtime", action="store_true", help="bridge paced to the wall clock instead of lockstep")
    ap.add_argument("--no-video", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    args.out = args.out or Path("runs") / f"demo-{time.strftime('%Y%m%d-%H%M%S')}"
    print(f"[demo] ROS domain {os.environ.get('ROS_DOMAIN_ID')}, run folder {args.out}", flush=True)
    summary = run(args)
    print(json.dumps({k: summary[k] for k in ("stages", "success", "reason", "tracking_error", "timings")
                      if k in summary}, indent=2))
    for k in ("reference_metrics", "executed_metrics"):
        if k in summary:
            print(f"{k}: " + ", ".join(f"{n} {v:.4g}" for n, v in summary[k].items()))
    print(f"[demo] run folder: {args.out} (bag/, trial.png, g1.mp4, summary.json, logs/)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
