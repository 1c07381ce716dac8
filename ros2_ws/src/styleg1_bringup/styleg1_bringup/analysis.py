"""Look at a recorded trial: base height, tilt, foot contacts and joint tracking over simulated time.

    python -m styleg1_bringup.analysis runs/<trial>/bag --png runs/<trial>/trial.png
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from styleg1_bringup.bag import read_bag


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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="styleg1_bringup.analysis", description=__doc__.splitlines()[0])
    ap.add_argument("bag", type=Path)
    ap.add_argument("--png", type=Path, default=None)
    args = ap.parse_args(argv)
    print(json.dumps(summarize(args.bag), indent=2))
    if args.png:
        print(f"plot: {plot_trial(args.bag, args.png)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
