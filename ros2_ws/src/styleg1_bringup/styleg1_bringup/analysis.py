"""Look at a recorded trial: base height, tilt, foot contacts and joint tracking over simulated time.

    python -m styleg1_bringup.analysis runs/<trial>/bag --report-dir runs/<trial>/report

``--report-dir`` writes what the main job writes for its own bag (summary.json with the tracker's outcome and
FSF / A_pos / J_pos of the recorded reference and of the executed motion, trial.png, g1.mp4), from the bag
alone: one implementation (:func:`bag_report`) serves the demo and any bag recorded later.
"""
from __future__ import annotations

import argparse
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco: videos render offscreen

from styleg1_bringup.bag import read_bag  # noqa: E402
from styleg1_common.path import path_following  # noqa: E402  (the trial report's path figures)
from styleg1_bringup.jsonio import finite_json, write_json  # noqa: E402


def trial_series(bag_dir: Path) -> dict[str, np.ndarray]:
    bag = read_bag(bag_dir, ["/g1/ground_truth", "/g1/contacts", "/g1/state", "/g1/joint_targets"])
    gt, fc, st = bag["/g1/ground_truth"], bag["/g1/contacts"], bag["/g1/state"]
    qx, qy = gt["pose.pose.orientation.x"], gt["pose.pose.orientation.y"]
    tilt = np.degrees(np.arccos(np.clip(1 - 2 * (qx**2 + qy**2), -1, 1)))
    out = {
        "t": gt.stamp, "base_z": gt["pose.pose.position.z"], "tilt_deg": tilt,
        "t_contacts": fc.stamp, "left": fc["left"].astype(float), "right": fc["right"].astype(float),
        "t_state": st.stamp, "status": st["status"],
    }
    ts = read_bag(bag_dir, ["/tracker/status"]).get("/tracker/status")
    if ts is not None and len(ts):
        out["t_tracker"], out["tracking_error"], out["tracker_mode"] = ts.stamp, ts["tracking_error"], ts["mode"]
    tg = bag["/g1/joint_targets"]
    if len(tg) and len(st):
        # target vs measured joint positions at the state that answered each command (lockstep)
        out["joint_rms_error"] = _joint_error(st, tg)
    return out


def _joint_error(st, tg) -> np.ndarray:
    pos = st["joint_positions"]
    seq = st["last_target_sequence"]
    targets = {int(s): np.asarray(p) for s, p in zip(tg["sequence"], tg["positions"])}
    err = np.full(len(st), np.nan)
    for i, s in enumerate(seq):
        p = targets.get(int(s))
        if p is not None and p.shape == pos[i].shape:
            err[i] = math.sqrt(float(np.mean((pos[i] - p) ** 2)))
    return err


def plot_trial(bag_dir: Path, png: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = trial_series(bag_dir)
    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    ax[0].plot(s["t"], s["base_z"], label="pelvis height [m]")
    ax[0].set_ylabel("height [m]")
    ax0b = ax[0].twinx()
    ax0b.plot(s["t"], s["tilt_deg"], color="tab:orange", alpha=0.7, label="tilt [deg]")
    ax0b.set_ylabel("tilt [deg]")
    ax[0].set_title(f"G1 trial {Path(bag_dir).parent.name}")
    ax[1].step(s["t_contacts"], s["left"] + 1.1, where="post", label="left foot")
    ax[1].step(s["t_contacts"], s["right"], where="post", label="right foot")
    ax[1].set_yticks([0, 1, 1.1, 2.1], ["R off", "R on", "L off", "L on"])
    ax[1].set_ylabel("contact")
    if "joint_rms_error" in s:
        ax[2].plot(s["t_state"], s["joint_rms_error"], label="RMS(q - q_target)")
    if "tracking_error" in s:
        ax[2].plot(s["t_tracker"], s["tracking_error"], color="tab:green", label="tracker: running mean tracking error (normalised)")
    ax[2].step(s["t_state"], s["status"] * 0.01, where="post", color="tab:red", alpha=0.6,
               label="status x0.01 (1 hold, 2 fall, 3 diverged)")
    ax[2].set_ylabel("rad")
    ax[2].set_xlabel("simulated time [s]")
    for a in ax:
        a.legend(loc="upper right", fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return png


def summarize(bag_dir: Path) -> dict:
    s = trial_series(bag_dir)
    return {
        "sim_time_s": float(np.nanmax(s["t"])) if s["t"].size else 0.0,
        "base_z_min_m": float(s["base_z"].min()) if s["t"].size else math.nan,
        "base_z_max_m": float(s["base_z"].max()) if s["t"].size else math.nan,
        "max_tilt_deg": float(s["tilt_deg"].max()) if s["t"].size else math.nan,
        "fall_flagged": bool((s["status"] == 2).any()),
        "diverged_flagged": bool((s["status"] == 3).any()),
        "double_support_fraction": float(np.mean(s["left"] * s["right"])) if s["left"].size else math.nan,
        "joint_rms_error_mean_rad": float(np.nanmean(s["joint_rms_error"])) if "joint_rms_error" in s else math.nan,
    }


def recorded_reference(bag_dir: Path):
    """The last /reference in the bag as (G1Reference, end-effector names), or None.

    The bag row goes through the one message converter (``styleg1_ros.messages``), so a reference reads the
    same from a bag as from the wire."""
    from types import SimpleNamespace

    from styleg1_ros.messages import reference_from_msg

    r = read_bag(bag_dir, ["/reference"]).get("/reference")
    if r is None or not len(r):
        return None
    msg = SimpleNamespace(**{k: v[-1] for k, v in r.fields.items()})
    try:
        ref = reference_from_msg(msg)
    except ValueError:
        return None
    return ref, list(msg.end_effector_names)


def tracker_outcome(bag_dir: Path) -> dict:
    """What the tracker reported on /tracker/status: final mode and message, mean and final tracking error."""
    ts = read_bag(bag_dir, ["/tracker/status"]).get("/tracker/status")
    if ts is None or not len(ts):
        return {}
    mode = np.asarray(ts["mode"])
    err = np.asarray(ts["tracking_error"], dtype=np.float64)
    names = {0: "idle", 1: "tracking", 2: "hold", 3: "stopped"}
    tracking = mode == 1
    return {"final_mode": names.get(int(mode[-1]), str(int(mode[-1]))), "final_message": str(ts["message"][-1]),
            "tracking_error_final": float(err[-1]),
            "tracking_error_mean": float(err[tracking].mean()) if tracking.any() else math.nan,
            "hold_messages": int((mode == 2).sum()), "status_messages": len(ts)}


def bag_report(bag_dir: Path, out_dir: Path, video: bool = True) -> dict:
    """report.json + trial.png (+ g1.mp4) of a recorded trial, from its bag alone (the demo uses this too)."""
    from g1_robot import FOOT_BODIES

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rep: dict = {"bag": str(bag_dir), "robot": summarize(bag_dir), "tracker": tracker_outcome(bag_dir)}
    got = recorded_reference(bag_dir)
    if got is not None:
        ref, ee = got
        rep["reference_id"] = ref.reference_id
        if all(b in ee for b in FOOT_BODIES):
            feet = ref.end_effector_positions[:, [ee.index(b) for b in FOOT_BODIES]]
            rep["reference_metrics"] = motion_metrics(ref.joint_positions, feet, ref.fps)
    window = trial_window(bag_dir)
    m = executed_motion(bag_dir, window_ns=window)
    if m.num_frames > 3:
        rep["executed_metrics"] = motion_metrics(m.joint_positions, foot_positions(m), m.fps)
        if got is not None:
            rep["path"] = path_following(ref.root_position, m.root_position)
        est = estimate_error(bag_dir, m, window)
        if est is not None:
            rep["estimate"] = est
        rep["plot"] = str(plot_trial(bag_dir, out_dir / "trial.png"))
        if video:
            try:
                rep["video"] = str(render_video(bag_dir, m, out_dir / "g1.mp4", ref=got[0] if got else None))
            except Exception as e:  # noqa: BLE001 - a missing GL/ffmpeg must not lose the report
                rep["video"] = f"not rendered: {e}"
    try:
        rep["style"] = style_figures(bag_dir, got[0] if got else None, m if m.num_frames > 3 else None)
    except Exception as e:  # noqa: BLE001 - a judge that cannot run must not lose the report
        rep["style"] = {"reason": f"not computed: {type(e).__name__}: {e}"}
    write_json(out_dir / "report.json", rep)
    return rep


def _labels(name: str) -> dict:
    """A library id as it is, a data-set clip (path or name) by its labels, any other BVH by its stem."""
    from human_motion.labels import LabelError, parse_clip_name, unify_style

    stem = Path(str(name)).stem if str(name).lower().endswith(".bvh") or "/" in str(name) else str(name)
    try:
        dataset, content, raw, _ = parse_clip_name(stem)
        return {"content": content, "style": unify_style(raw, dataset)}
    except LabelError:
        return {"content": stem, "style": stem}


def style_figures(bag_dir: Path, ref=None, m: "ExecutedMotion | None" = None) -> dict:
    """What the judges (``styleg1_common.paths.JUDGES``) read in the trial's motion at each stage: the generated
    human motion (/style_gen/motion's features), its G1 reference and the executed motion (both mapped back to the
    judges' skeleton, ``retarget_node.to_skeleton``): the style and content each judge names, its probability, and
    whether it is the requested style (the exemplar's) and content. Motions shorter than 2 s are not judged (the
    judges read 3 s windows)."""
    from human_motion import eval_nets as E
    from retarget_node.to_skeleton import reference_features, skeleton_features
    from styleg1_common.paths import JUDGES, repo_root

    hm = read_bag(bag_dir, ["/style_gen/motion"]).get("/style_gen/motion")
    if hm is None or not len(hm):
        return {"reason": "no /style_gen/motion in the bag: nothing says which style was asked for"}
    content, style = str(hm["content"][-1]), str(hm["style"][-1])
    want_c, want_s = _labels(content)["content"], _labels(style)["style"]
    stages: dict[str, np.ndarray] = {}
    dim = int(hm["feature_dim"][-1])
    feats = np.asarray(hm["features"][-1], dtype=np.float32)
    if dim and feats.size:
        stages["generated"] = feats.reshape(-1, dim)
    if ref is not None:
        stages["reference"] = reference_features(ref)
    if m is not None:
        stages["executed"] = skeleton_features(m.root_position, m.root_orientation, m.joint_positions, m.fps)
    out: dict = {"content": content, "style": style, "content_label": want_c, "style_label": want_s,
                 "rule": "top-1 of the judge's mean window logits (as SRA / CRA count)", "judges": {}}
    judges = [(j, repo_root() / j) for j in JUDGES]
    for name, path in judges:
        if not path.is_file():
            out["judges"][name] = {"reason": f"{path}: no judge checkpoint"}
            continue
        net, ck = E.load_eval_net(path)
        out["judges"][name] = {k: (E.judge_motion(net, ck, f, want_s, want_c) if len(f) >= 40 else
                                   {"frames": int(len(f)), "reason": "shorter than 2 s: not judged"})
                               for k, f in stages.items()}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="styleg1_bringup.analysis", description=__doc__.splitlines()[0])
    ap.add_argument("bag", type=Path)
    ap.add_argument("--report-dir", type=Path, default=None, help="write report.json, trial.png and g1.mp4 here")
    ap.add_argument("--no-video", action="store_true")
    ap.add_argument("--png", type=Path, default=None)
    ap.add_argument("--video", type=Path, default=None, help="MP4/GIF of the executed motion")
    args = ap.parse_args(argv)
    if args.report_dir:
        print(finite_json(bag_report(args.bag, args.report_dir, not args.no_video)))
        return 0
    summary = summarize(args.bag)
    m = executed_motion(args.bag)
    if m.num_frames > 3:
        summary["executed"] = motion_metrics(m.joint_positions, foot_positions(m), m.fps)
    print(json.dumps(summary, indent=2))
    if args.png:
        print(f"plot: {plot_trial(args.bag, args.png)}")
    if args.video:
        got = recorded_reference(args.bag)
        print(f"video: {render_video(args.bag, m, args.video, ref=got[0] if got else None)}")
    return 0


# ---------------------------------------------------------------------------------------------------
# Executed motion: base pose + joints from the bag, feet by forward kinematics, metrics, video.
# ---------------------------------------------------------------------------------------------------
@dataclass
class ExecutedMotion:
    """The robot's motion as recorded (one row per unique simulation stamp)."""

    t: np.ndarray                  # (T,) s
    root_position: np.ndarray      # (T,3)
    root_orientation: np.ndarray   # (T,4) x y z w
    joint_positions: np.ndarray    # (T,29)
    joint_names: tuple[str, ...]

    @property
    def num_frames(self) -> int:
        return int(self.t.size)

    @property
    def fps(self) -> float:
        return float(1.0 / np.median(np.diff(self.t))) if self.t.size > 1 else 50.0


def trial_window(bag_dir: Path) -> tuple[int, int] | None:
    """Receive times (ns) of the last trial's robot states in a bag.

    The bridge's clock restarts at every reset (and a realtime bridge runs before the trial), so a bag's stamps
    repeat: the trial is found as the last run of TRACKING statuses (their stamps s_lo..s_hi), then the
    stretch of /g1/state without a clock restart whose stamps cover s_lo..s_hi and whose receive times meet the
    statuses' (different topics arrive with different delays, so receive times alone are not enough)."""
    bag = read_bag(bag_dir, ["/tracker/status", "/g1/state"])
    st, rs = bag.get("/tracker/status"), bag.get("/g1/state")
    if st is None or not len(st) or rs is None or not len(rs):
        return None
    tracking = np.flatnonzero(st["mode"] == 1)
    if not tracking.size:
        return None
    last = first = tracking[-1]
    while first > 0 and st["mode"][first - 1] in (1, 2) and st.stamp[first - 1] <= st.stamp[first] + 1e-9:
        first -= 1
    s_lo, s_hi = float(st.stamp[first]), float(st.stamp[last])
    r_lo, r_hi = int(st.t_ns[first]), int(st.t_ns[last])
    order = np.argsort(rs.t_ns, kind="stable")
    t_ns, stamp = rs.t_ns[order], rs.stamp[order]
    # a new clock segment where the stamp goes back or the bridge's reset count changes (an idle lockstep
    # bridge re-announces its pre-reset state at stamp 0, the same stamp as the reset state's)
    rc = np.asarray(rs.fields.get("reset_count", np.zeros(len(rs))), dtype=np.int64)[order]
    cuts = np.flatnonzero((np.diff(stamp) < -1e-6) | (np.diff(rc) != 0)) + 1
    best = None
    for seg in np.split(np.arange(t_ns.size), cuts):
        inside = seg[(stamp[seg] >= s_lo - 1e-6) & (stamp[seg] <= s_hi + 0.02 + 1e-6)]
        if not inside.size:
            continue
        near = (t_ns[inside[-1]] >= r_lo - 2_000_000_000) and (t_ns[inside[0]] <= r_hi + 2_000_000_000)
        if near:
            best = (int(t_ns[inside[0]]), int(t_ns[inside[-1]]))
    return best


def executed_motion(bag_dir: Path, t_from: float | None = None,
                    window_ns: tuple[int, int] | None = None) -> ExecutedMotion:
    """The executed motion (unique simulation stamps), within ``window_ns`` receive times if given."""
    from g1_robot import JOINT_NAMES

    bag = read_bag(bag_dir, ["/g1/ground_truth", "/g1/state"])
    gt, st = bag["/g1/ground_truth"], bag["/g1/state"]
    if window_ns is not None:
        gt = gt.where((gt.t_ns >= window_ns[0]) & (gt.t_ns <= window_ns[1]))
        st = st.where((st.t_ns >= window_ns[0]) & (st.t_ns <= window_ns[1]))
    ts_gt, i_gt = np.unique(np.round(gt.stamp, 6), return_index=True)
    ts_st, i_st = np.unique(np.round(st.stamp, 6), return_index=True)
    common, a, b = np.intersect1d(ts_gt, ts_st, return_indices=True)
    ig, is_ = i_gt[a], i_st[b]
    if t_from is not None:
        keep = common >= t_from - 1e-9
        common, ig, is_ = common[keep], ig[keep], is_[keep]
    pos = np.stack([gt[f"pose.pose.position.{c}"][ig] for c in "xyz"], -1)
    quat = np.stack([gt[f"pose.pose.orientation.{c}"][ig] for c in "xyzw"], -1)
    return ExecutedMotion(common, pos, quat, np.asarray(st["joint_positions"])[is_], tuple(JOINT_NAMES))


def estimate_error(bag_dir: Path, m: ExecutedMotion, window_ns: tuple[int, int] | None = None) -> dict | None:
    """How far the robot's own pose estimate (``/tracker/odometry``: leg odometry + IMU heading) ended from the
    simulator's truth over the trial (None when the bag has no estimate): the end-point error (m), per metre the
    pelvis travelled, and the largest along the way."""
    bag = read_bag(bag_dir, ["/tracker/odometry"])
    od = bag.get("/tracker/odometry")
    if od is None or not len(od) or m.num_frames < 2:
        return None
    if window_ns is not None:
        od = od.where((od.t_ns >= window_ns[0]) & (od.t_ns <= window_ns[1]))
    ts, i = np.unique(np.round(od.stamp, 6), return_index=True)
    common, a, b = np.intersect1d(ts, np.round(m.t, 6), return_indices=True)
    if common.size < 2:
        return None
    est = np.stack([od[f"pose.pose.position.{c}"][i[a]] for c in "xy"], -1)
    true = m.root_position[b, :2]
    err = np.linalg.norm(est - true, axis=-1)
    travel = float(np.sum(np.linalg.norm(np.diff(true, axis=0), axis=-1)))
    return {"end_error_m": float(err[-1]), "max_error_m": float(err.max()), "travelled_m": travel,
            "end_error_per_m": float(err[-1] / travel) if travel > 1e-6 else float("nan"), "samples": int(common.size)}


def foot_positions(m: ExecutedMotion) -> np.ndarray:
    """(T,2,3) world positions of the G1 foot sites by MuJoCo forward kinematics."""
    import mujoco

    from g1_robot import FOOT_SITES, JOINT_NAMES
    from g1_robot.model import ModelConfig, build_model

    model = build_model(ModelConfig(visual_meshes=False))
    data = mujoco.MjData(model)
    qadr = np.array([model.joint(j).qposadr[0] for j in JOINT_NAMES])
    sites = [model.site(s).id for s in FOOT_SITES]
    out = np.zeros((m.num_frames, 2, 3))
    for k in range(m.num_frames):
        data.qpos[:3] = m.root_position[k]
        x, y, z, w = m.root_orientation[k]
        data.qpos[3:7] = (w, x, y, z)
        data.qpos[qadr] = m.joint_positions[k]
        mujoco.mj_kinematics(model, data)
        out[k] = data.site_xpos[sites]
    return out


def motion_metrics(joint_positions: np.ndarray, feet: np.ndarray, fps: float) -> dict:
    """FSF / A_pos / J_pos (paper eq. 9-13) of a robot trajectory: feet (T,2,3) z-up, joints (T,29)."""
    from human_motion import metrics

    return {"fsf_m_per_frame": float(metrics.fsf(feet, fps, "z", foot_indices=None)),
            "a_pos": float(metrics.a_pos(joint_positions, fps)), "j_pos": float(metrics.j_pos(joint_positions, fps)),
            "fps": fps}


def render_video(bag_dir: Path, m: ExecutedMotion, out: Path, ref=None, fps_out: float = 25.0, width: int = 1280,
                 height: int = 720, workers: int = 2) -> Path:
    """MP4 of the executed G1 beside its reference ghost (``styleg1_bringup.video``), from the bag alone."""
    from styleg1_bringup.video import VideoJob, render_trial_video

    job = VideoJob(m.t, m.root_position, m.root_orientation, m.joint_positions, width=width, height=height,
                   fps=fps_out, title=_video_title(bag_dir))
    st = read_bag(bag_dir, ["/tracker/status"]).get("/tracker/status")
    if st is not None and len(st):
        # the status answering each state: the reference frame the tracker followed, and its error then
        stamps = np.round(st.stamp, 6)
        pos = np.searchsorted(stamps, np.round(m.t, 6), side="right") - 1
        ok = pos >= 0
        pos = np.clip(pos, 0, len(stamps) - 1)
        job.error = np.where(ok, np.asarray(st["tracking_error"], dtype=np.float64)[pos], np.nan)
        if ref is not None:
            from g1_robot import JOINT_NAMES

            frame = np.clip(np.asarray(st["frame"], dtype=np.int64)[pos], 0, ref.num_frames - 1)
            cols = [list(ref.joint_names).index(n) for n in JOINT_NAMES]
            job.ghost_root_pos = ref.root_position[frame]
            job.ghost_root_quat_xyzw = ref.root_orientation[frame]
            job.ghost_joints = ref.joint_positions[frame][:, cols]
    return render_trial_video(job, Path(out), m.fps, workers=workers)


def _video_title(bag_dir: Path) -> str:
    """Content, style, lambda and seed of the motion the trial executed (from /style_gen/motion)."""
    hm = read_bag(bag_dir, ["/style_gen/motion"]).get("/style_gen/motion")
    if hm is None or not len(hm):
        return "StyleG1"

    def short(v) -> str:
        return Path(str(v)).stem if "/" in str(v) else str(v)

    g = float(hm["style_intensity"][-1])
    return (f"StyleG1   content {short(hm['content'][-1])}   style {short(hm['style'][-1])}"
            + (f"   lambda {g:.2f}" if math.isfinite(g) else "") + f"   seed {int(hm['seed'][-1])}")


if __name__ == "__main__":
    raise SystemExit(main())
