"""How far the robot's leg-odometry estimate goes against how far the pelvis really went, per content.

    python -m training.experiments.odometry_scale --policy models/tracker/anchor_generalist/policy.pt \\
        --refs .cache/references --split models/eval/split.json:train --rollouts 2 [--out runs/odometry_scale.json]

Each rollout is the evaluation's (``tracker_node.offline.run_rollout``: the node's controller at 1 kHz, the bridge's
randomisation and pushes) with the anchor fed the simulator's true pelvis pose (``--pose truth`` of
``training.tracker.evaluate``), so that the motion is where the reference goes, while the leg-odometry estimate
(``tracker_node.estimator.LegOdometry``) runs beside it on the same sensed state. Per rollout, over the planar path:
the **scale** = the estimate's displacement over the true displacement (1: no lag; the projection of the estimate's
displacement on the true one), the **heading error** of the estimate's displacement (deg) and the estimate's
end-point error per metre travelled. Medians per content cluster; rollouts whose pelvis travels under 0.5 m are
left out. ``--interval-stance`` and ``--no-flight`` measure two variants of the estimator (``LegOdometry``'s
``interval_stance``: the stance point is the one low at both ends of each control period; the estimate without its
accelerometer flight phases).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def measure(policy: Path, files: list[Path], rollouts: int, seed: int = 0, flight: bool = True,
            **estimator) -> list[dict]:
    from g1_robot.reference import G1Reference
    from g1_sim_bridge.randomization import RandomizationRanges
    from g1_sim_bridge.sim import G1Sim, SimConfig
    from tracker_node.controller import TrackingController
    from tracker_node.estimator import LegOdometry
    from tracker_node.offline import RolloutConfig, run_rollout
    from training.tracker.clusters import content_cluster

    sim = G1Sim(SimConfig(), RandomizationRanges())
    ctl = TrackingController.from_checkpoint(policy)
    out = []
    for i, f in enumerate(files):
        ref = G1Reference.load(f)
        for k in range(rollouts):
            shadow = LegOdometry(1, control_dt=ctl.cfg.control_dt, **estimator)
            trace: list[tuple[np.ndarray, np.ndarray]] = []
            step = ctl.step

            def tapped(t, quat, gyro, q, dq, status=0, acc=None, _step=step):
                if not trace:
                    shadow.reset([0], ctl.odometry.start_pose[:, :3], ctl.odometry.start_pose[:, 3])
                shadow.update(ctl.kinematics.points_in_base(q)[None], np.asarray(quat)[None],
                              acc=None if acc is None or not flight else np.asarray(acc, dtype=np.float64)[None])
                trace.append((shadow.xy[0].copy(), sim.data.qpos[0:2].copy()))
                return _step(t, quat, gyro, q, dq, status, acc=acc)

            ctl.step = tapped
            try:
                r = run_rollout(sim, ctl, ref, seed=seed + 1000 * i + k, cfg=RolloutConfig(pose="truth"))
            finally:
                ctl.step = step
            est = np.array([e for e, _ in trace])
            true = np.array([t for _, t in trace])
            d_true, d_est = true[-1] - true[0], est[-1] - est[0]
            dist = float(np.linalg.norm(d_true))
            if dist < 0.5:
                continue
            u = d_true / dist
            ang = float(np.degrees(np.arctan2(u[0] * d_est[1] - u[1] * d_est[0], u @ d_est)))
            out.append({"reference": ref.reference_id, "cluster": content_cluster(ref), "success": r["success"],
                        "true_m": dist, "scale": float(u @ d_est / dist), "heading_error_deg": ang,
                        "end_error_per_m": float(np.linalg.norm(est[-1] - true[-1]) / dist)})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.experiments.odometry_scale", description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, required=True)
    ap.add_argument("--refs", type=Path, required=True)
    ap.add_argument("--split", default="models/eval/split.json:train")
    ap.add_argument("--contents", nargs="*", default=None)
    ap.add_argument("--rollouts", type=int, default=2)
    ap.add_argument("--max-refs", type=int, default=0)
    ap.add_argument("--interval-stance", action="store_true",
                    help="the estimator variant whose stance point is the one low at both ends of each period")
    ap.add_argument("--no-flight", action="store_true", help="the estimator without its accelerometer flight phases")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    import torch

    from g1_robot.reference import G1Reference
    from training.tracker.train import clip_content

    torch.set_num_threads(1)
    sp, _, name = a.split.rpartition(":")
    allowed = set(json.loads(Path(sp).read_text())["splits"][name])
    files = [f for f in sorted(a.refs.rglob("*.npz")) if f.stem in allowed and G1Reference.stored_feasibility(f)[0]]
    if a.contents:
        files = [f for f in files if clip_content(f.stem) in a.contents]
    if a.max_refs:
        files = files[:a.max_refs]
    if not files:
        print("[odometry_scale] no references", file=sys.stderr)
        return 2
    rows = measure(a.policy, files, a.rollouts, flight=not a.no_flight, interval_stance=a.interval_stance)
    summary = {}
    for c in sorted({r["cluster"] for r in rows}):
        rs = [r for r in rows if r["cluster"] == c]
        summary[c] = {"rollouts": len(rs), **{f"{k}_median": float(np.median([r[k] for r in rs]))
                                              for k in ("scale", "heading_error_deg", "end_error_per_m", "true_m")},
                      "scale_iqr": [float(np.percentile([r["scale"] for r in rs], q)) for q in (25, 75)]}
        s = summary[c]
        print(f"[odometry_scale] {c}: {len(rs)} rollouts, scale median {s['scale_median']:.3f} (IQR "
              f"{s['scale_iqr'][0]:.3f}-{s['scale_iqr'][1]:.3f}), heading of the estimate {s['heading_error_deg_median']:+.1f} deg, "
              f"end error {s['end_error_per_m_median']:.3f} m per m (true travel median {s['true_m_median']:.1f} m)")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"policy": str(a.policy), "summary": summary, "rollouts": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
