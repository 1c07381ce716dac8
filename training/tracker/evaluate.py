"""Offline tracker evaluation: N seeded rollouts per reference on the bridge core at 1 kHz PD.

    python -m training.tracker.evaluate --policy models/tracker/policy.pt --refs .cache/references \\
        --split models/eval/split.json:test --contents walk walk-turn-left walk-turn-right --rollouts 4

Each rollout uses the deployed controller (`tracker_node.controller`, the node's own code) against
`G1Sim` with capsule feet at 1 kHz, a seeded domain-randomisation draw and velocity pushes every 1-3 s.
Success = the reference ran to its end with no fall, no divergence and no safety stop. Per content it also reports
the path (``styleg1_common.path``, medians over the rollouts whose reference travels at least 0.5 m: displacement
ratio, the share of rollouts within +-10 % of the reference's displacement, |heading error|, end-point error per
metre of travel) and the error of the robot's own position estimate (``tracker_node.estimator``) at the end. ``--policy`` may
also be a folder of cluster experts (``<cluster>/policy.pt``, paper table 3's SE-only): each reference is then
tracked by the expert of its cluster (`training.tracker.clusters`), i.e. with oracle expert selection. Prints
`sim_success_rate` and `tracking_error` and writes a JSON with every rollout.

``--without`` takes parts of the perturbation away (pushes, all randomisation, or one group of it) and
``--training-physics`` swaps in the training model (200 Hz, box feet), to measure what limits success:

    python -m training.tracker.evaluate ... --without latency sensor-noise

``--pose truth`` feeds an anchor-observing policy the simulator's true pelvis pose instead of the robot's
leg-odometry estimate (what a motion-capture or external odometry source gives a G1): the path figures then measure
the policy alone, and their difference from ``--pose estimate`` what the estimator costs. ``--estimator`` picks the
estimate: ``learned`` (default, as deployed: leg odometry with the learned slip correction,
``tracker_node.estimator.VelocityModel``), ``kinematic`` (leg odometry alone) or a velocity model's path.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from styleg1_common.path import summarise as summarise_path
from tracker_node.offline import RolloutConfig, run_rollout


EvalConfig = RolloutConfig  # the rollout's perturbations (tracker_node.offline), under the name the flags use


_WORKER: dict = {}


# what `--without` removes from the bridge's randomisation table
_DROPS: dict[str, dict] = {
    "latency": {"latency_s": (0.0, 0.0)},
    "sensor-noise": {"joint_pos_noise": 0.0, "joint_vel_noise": 0.0, "gyro_noise": 0.0, "acc_noise": 0.0,
                     "orientation_noise": 0.0},
    "joint-friction": {"joint_friction": (0.0, 0.0)},
    "mass": {"mass_scale": (1.0, 1.0), "inertia_scale": (1.0, 1.0)},
    "motor-strength": {"motor_strength": (1.0, 1.0)},
    "foot-friction": {"foot_friction": (0.6, 0.6)},
}
WITHOUT_CHOICES = ("pushes", "randomization", *_DROPS)


def conditions(without: list[str] | tuple[str, ...] = (), training_physics: bool = False, pose: str = "estimate"):
    """(EvalConfig, SimConfig, RandomizationRanges) for an evaluation with parts of the perturbation removed."""
    from g1_robot.model import ModelConfig
    from g1_sim_bridge.randomization import RandomizationRanges
    from g1_sim_bridge.sim import SimConfig

    bad = [w for w in without if w not in WITHOUT_CHOICES]
    if bad:
        raise ValueError(f"unknown --without {bad}; choose from {WITHOUT_CHOICES}")
    cfg = EvalConfig(push_velocity=0.0 if "pushes" in without else EvalConfig.push_velocity,
                     randomize="randomization" not in without, pose=pose)
    ranges = RandomizationRanges()
    for w in without:
        ranges = replace(ranges, **_DROPS.get(w, {}))
    model = ModelConfig(timestep=0.005, foot="box", visual_meshes=False) if training_physics else ModelConfig()
    return cfg, SimConfig(model=model), ranges


def _init_worker(policy_path: str | None, sim_cfg=None, ranges=None, estimator: str = "learned") -> None:
    import torch

    from g1_sim_bridge.randomization import RandomizationRanges
    from g1_sim_bridge.sim import G1Sim, SimConfig
    from tracker_node.controller import TrackingController

    torch.set_num_threads(1)
    _WORKER["sim"] = G1Sim(sim_cfg or SimConfig(), ranges or RandomizationRanges())
    if policy_path and Path(policy_path).is_dir():
        _WORKER["experts"] = {p.parent.name: TrackingController.from_checkpoint(p, estimator)
                              for p in sorted(Path(policy_path).glob("*/policy.pt"))}
        if not _WORKER["experts"]:
            raise FileNotFoundError(f"{policy_path}: no <cluster>/policy.pt")
    else:
        _WORKER.pop("experts", None)
        _WORKER["controller"] = TrackingController.from_checkpoint(Path(policy_path) if policy_path else None,
                                                                   estimator)


# a cluster without an expert (the data has no circle walks) is tracked by the nearest one
_FALLBACK = {"circle": "turning", "turning": "straight", "upper_body": "straight", "straight": "turning",
             "run": "walk", "gesture": "walk", "walk": "run"}


def controller_for(ref):
    if "experts" not in _WORKER:
        return _WORKER["controller"]
    from training.tracker.clusters import cluster_for_experts

    ex = _WORKER["experts"]
    c = cluster_for_experts(ref, ex)
    for _ in range(len(_FALLBACK)):
        if c in ex:
            return ex[c]
        c = _FALLBACK[c]
    return next(iter(ex.values()))


def rollout(ref_path: str, seed: int, cfg: EvalConfig = EvalConfig()) -> dict:
    from g1_robot.reference import G1Reference

    ref = G1Reference.load(Path(ref_path))
    return run_rollout(_WORKER["sim"], controller_for(ref), ref, seed, cfg)


def _run(args) -> dict:
    return rollout(*args)


def policy_fingerprint(policy: Path | None) -> str:
    """Content hash of a policy file (or of every expert in a folder), so cached scores know what they measured."""
    import hashlib

    if policy is None:
        return "pd-playback"
    policy = Path(policy)
    files = sorted(policy.glob("*/policy.pt")) if policy.is_dir() else [policy]
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() if not policy.is_dir() else str(f.relative_to(policy)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def per_content(results: list[dict]) -> dict[str, dict]:
    """Success, tracking error and counts per content label (and per content cluster) of the rollouts."""
    from training.tracker.clusters import CONTENT_TO_CLUSTER, content_label

    groups: dict[str, list[dict]] = {}
    for r in results:
        c = content_label(r["reference"]) or "unlabelled"
        groups.setdefault(c, []).append(r)
    out = {}
    for c, rs in sorted(groups.items()):
        out[c] = {"cluster": CONTENT_TO_CLUSTER.get(c, ""), "rollouts": len(rs),
                  "references": len({r["reference"] for r in rs}),
                  "success_rate": float(np.mean([r["success"] for r in rs])),
                  "tracking_error": float(np.mean([r["tracking_error"] for r in rs])),
                  "path": summarise_path([r.get("path", {}) for r in rs]),
                  "estimate_error_m_median": float(np.median([r.get("estimate_error_m", np.nan) for r in rs]))}
    return out


def overall_path(results: list[dict]) -> dict:
    """The path medians over every travelling rollout."""
    return summarise_path([r.get("path", {}) for r in results])


def content_table(per: dict[str, dict]) -> str:
    """The per-content rows as a markdown table, worst first."""
    lines = ["| content | cluster | references | rollouts | success | tracking error | displacement ratio | within "
             "±10 % | heading error | end-point error per m | estimate error |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def f(x, fmt):
        return "–" if x is None or not np.isfinite(x) else format(x, fmt)

    for c, v in sorted(per.items(), key=lambda kv: kv[1]["success_rate"]):
        p = v.get("path", {})
        lines.append(f"| {c} | {v['cluster']} | {v['references']} | {v['rollouts']} | {100 * v['success_rate']:.1f} % "
                     f"| {v['tracking_error']:.4f} | {f(p.get('displacement_ratio_median'), '.2f')} "
                     f"| {f(100 * p.get('within_10pct', np.nan), '.0f')} % | {f(p.get('heading_error_deg_median'), '.1f')}° "
                     f"| {f(p.get('end_point_error_per_m_median'), '.2f')} m "
                     f"| {f(v.get('estimate_error_m_median'), '.2f')} m |")
    return "\n".join(lines)


def evaluate(policy: Path | None, refs: list[Path], rollouts: int, workers: int = 2, seed: int = 0,
             without: list[str] | tuple[str, ...] = (), training_physics: bool = False, pose: str = "estimate",
             estimator: str = "learned") -> dict:
    cfg, sim_cfg, ranges = conditions(without, training_physics, pose)
    jobs = [(str(r), seed + 1000 * i + k, cfg) for i, r in enumerate(refs) for k in range(rollouts)]
    t0 = time.monotonic()
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init_worker,
                  initargs=(str(policy) if policy else None, sim_cfg, ranges, str(estimator))) as pool:
        results = []
        for i, r in enumerate(pool.imap_unordered(_run, jobs, chunksize=2)):
            results.append(r)
            if (i + 1) % max(1, len(jobs) // 20) == 0 or i + 1 == len(jobs):
                sr = np.mean([x["success"] for x in results])
                print(f"[evaluate] {i + 1}/{len(jobs)} rollouts, success so far {sr:.3f}", flush=True)
    sr = float(np.mean([r["success"] for r in results])) if results else float("nan")
    err = float(np.mean([r["tracking_error"] for r in results])) if results else float("nan")
    reasons: dict[str, int] = {}
    for r in results:
        reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    return {"sim_success_rate": sr, "tracking_error": err, "rollouts": len(results), "references": len(refs),
            "reasons": reasons, "per_content": per_content(results), "path": overall_path(results), "wall_s": time.monotonic() - t0, "policy": str(policy) if policy else "pd-playback",
            "policy_sha": policy_fingerprint(policy), "without": list(without),
            "training_physics": training_physics, "pose": pose, "estimator": str(estimator), "results": results}


def select_references(refs: list[Path], split: str | None = None, contents: list[str] | None = None,
                      max_refs: int = 0) -> list[Path]:
    """The feasible reference files under ``refs`` (folders or files), in ``split`` ("split.json:name") and of
    ``contents`` when given, the first ``max_refs`` (0: all)."""
    from g1_robot.reference import G1Reference
    from training.tracker.train import clip_content

    files: list[Path] = []
    for p in refs:
        files += sorted(Path(p).rglob("*.npz")) if Path(p).is_dir() else [Path(p)]
    if split:
        sp, _, name = split.rpartition(":")
        allowed = set(json.loads(Path(sp).read_text())["splits"][name])
        files = [f for f in files if f.stem in allowed]
    if contents:
        files = [f for f in files if clip_content(f.stem) in contents]
    files = [f for f in files if G1Reference.stored_feasibility(f)[0]]
    return files[:max_refs] if max_refs else files


def main(argv: list[str] | None = None) -> int:

    ap = argparse.ArgumentParser(prog="training.tracker.evaluate", description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, default=None, help="checkpoint; omit for the PD-playback baseline")
    ap.add_argument("--refs", type=Path, nargs="+", required=True)
    ap.add_argument("--split", default=None)
    ap.add_argument("--contents", nargs="*", default=None)
    ap.add_argument("--rollouts", type=int, default=4, help="rollouts per reference")
    ap.add_argument("--max-refs", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--without", nargs="*", default=[], choices=WITHOUT_CHOICES,
                    help="remove pushes, all randomisation, or one randomisation group (diagnosis)")
    ap.add_argument("--training-physics", action="store_true", help="200 Hz box-foot training model instead of 1 kHz")
    ap.add_argument("--pose", choices=("estimate", "truth"), default="estimate",
                    help="the anchor's pose: the robot's leg-odometry estimate, or the simulator's truth (as motion "
                         "capture would give it; diagnosis of what the estimator costs)")
    ap.add_argument("--estimator", default="learned",
                    help="the state estimate: learned (leg odometry with the deployed velocity model), kinematic "
                         "(leg odometry alone) or a velocity model's path")
    args = ap.parse_args(argv)
    files = select_references(args.refs, args.split, args.contents, args.max_refs)
    if not files:
        print("[evaluate] no references")
        return 2
    out = evaluate(args.policy, files, args.rollouts, args.workers, without=args.without,
                   training_physics=args.training_physics, pose=args.pose, estimator=args.estimator)
    print(f"sim_success_rate: {out['sim_success_rate']:.4f} ({out['rollouts']} rollouts on {out['references']} references)")
    print(f"tracking_error: {out['tracking_error']:.4f} (mean normalised joint deviation)")
    print(f"reasons: {out['reasons']}")
    p = out["path"]
    print(f"path ({p['travelling']} travelling rollouts): displacement ratio median {p['displacement_ratio_median']:.3f}, "
          f"within +-10 % {100 * p['within_10pct']:.0f} %, |heading error| median {p['heading_error_deg_median']:.1f} deg, "
          f"end-point error per m median {p['end_point_error_per_m_median']:.3f}")
    print(content_table(out["per_content"]))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
