"""How far the robot's pose estimate is from the truth in the training environment (`training/tracker/env.py`).

    python -m training.tracker.estimate_bias --policy models/tracker/anchor_experts/walk/policy.pt \\
        --contents walk walk-turn-left walk-turn-right --estimator kinematic

Runs ``--envs`` environments of the training physics (200 Hz, box feet, the bridge's randomisation and pushes) with
the policy's mean action for ``--steps`` control ticks over the chosen training-split references, and over every
episode that ends compares the estimate's displacement with the simulated pelvis's since the episode began:

- **scale**: the estimate's displacement over the true one (`styleg1_common.path`'s displacement ratio, the truth
  in the reference's place; median and interquartile range; 1 = no lag), over the episodes whose pelvis travelled
  at least 0.5 m;
- **end-point error per metre**: the distance between the estimate's and the true displacement over the true one;
- **in-place drift**: that distance on the episodes that travelled less than 0.5 m.

The evaluation's physics (1 kHz, capsule feet) has its own figures (`training.tracker.velocity_estimator evaluate`);
the two differ where the training physics slips differently, and an anchor policy learns the bias of the estimate it
is trained on.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from styleg1_common.path import TRAVELLING_M, path_following


def estimate_bias(policy_path: Path, refs: list, estimator: str = "kinematic", envs: int = 64, steps: int = 300,
                  seed: int = 3, travel_m: float = TRAVELLING_M) -> dict:
    import torch

    from training.tracker.env import EnvConfig, TrackingEnv, drive
    from tracker_node.policy import load_policy
    from tracker_node.reference import ReferenceBank

    torch.set_num_threads(1)
    policy, _ = load_policy(Path(policy_path))
    env = TrackingEnv(ReferenceBank(refs), EnvConfig(num_envs=envs, nthread=1, policy=policy.cfg, seed=seed,
                                                     estimator=estimator))
    start_true, start_est = env.sim.qpos[:, :2].copy(), env.odometry.xy.copy()
    true_before, est_before = start_true.copy(), start_est.copy()
    scale, err, drift = [], [], []
    for done in drive(env, policy, steps):  # a done environment is reset inside: its last pose is the one before
        for i in np.where(done)[0]:
            # the path figures of the estimate against the truth (`styleg1_common.path`: the truth as the "reference")
            p = path_following(np.stack([start_true[i], true_before[i]]), np.stack([start_est[i], est_before[i]]))
            if p["reference_displacement_m"] >= travel_m:
                scale.append(p["displacement_ratio"])
                err.append(p["end_point_error_per_m"])
            else:
                drift.append(p["end_point_error_m"])
        start_true[done], start_est[done] = env.sim.qpos[done, :2], env.odometry.xy[done]
        true_before, est_before = env.sim.qpos[:, :2].copy(), env.odometry.xy.copy()

    def q(x, p):
        return float(np.percentile(x, p)) if x else float("nan")

    return {"policy": str(policy_path), "estimator": str(estimator), "references": len(refs),
            "travelling_episodes": len(scale), "scale_median": q(scale, 50), "scale_iqr": [q(scale, 25), q(scale, 75)],
            "end_point_error_per_m_median": q(err, 50), "in_place_episodes": len(drift),
            "in_place_drift_m_median": q(drift, 50)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.tracker.estimate_bias", description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, required=True)
    ap.add_argument("--refs", type=Path, nargs="+", default=[Path(".cache/references")])
    ap.add_argument("--split", default="models/eval/split.json:train")
    ap.add_argument("--contents", nargs="+", required=True, help="content labels, e.g. walk run dash")
    ap.add_argument("--estimator", default="kinematic", help="kinematic, learned or a velocity model's path")
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=3)
    a = ap.parse_args(argv)
    from training.tracker.train import load_references

    refs, _ = load_references(a.refs, split=a.split, contents=a.contents)
    if not refs:
        print(f"[estimate_bias] no feasible references of {a.contents} in {a.refs} ({a.split})", file=sys.stderr)
        return 2
    r = estimate_bias(a.policy, refs, a.estimator, a.envs, a.steps, a.seed)
    print(f"[estimate_bias] {a.estimator}: scale {r['scale_median']:.3f} (IQR {r['scale_iqr'][0]:.3f}-"
          f"{r['scale_iqr'][1]:.3f}) over {r['travelling_episodes']} travelling episodes, end-point error "
          f"{r['end_point_error_per_m_median']:.3f} m per m; in-place drift {r['in_place_drift_m_median']:.3f} m over "
          f"{r['in_place_episodes']}")
    print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
