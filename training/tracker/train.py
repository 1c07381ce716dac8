"""Train a G1 tracking expert (or a generalist on all references) with PPO; resumable.

    python -m training.tracker.train --refs .cache/references --out runs/tracker/straight --iters 2000

Every `--save-every` iterations the run folder gets `checkpoint.pt` (policy, optimiser, normaliser,
sampler state, iteration) and `policy.pt` (the deployable policy with its contract); `curves.csv` grows
one row per iteration and `curves.png` is redrawn. Re-running the same command resumes from
`checkpoint.pt`, so training accumulates across runs.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from training import distributed
from training.tracker.env import EnvConfig, TrackingEnv
from training.tracker.ppo import PPO, PPOConfig
from tracker_node.policy import PolicyConfig, TrackerPolicy, save_policy, warm_start
from training.tracker.rewards import RewardWeights, Term
from g1_robot.reference import G1Reference
from tracker_node.reference import ReferenceBank


def clip_content(stem: str) -> str:
    """Content label from a Bandai-Namco file stem: dataset-{1|2}_{content}_{style}_{take}."""
    parts = stem.split("_")
    return parts[1] if len(parts) >= 4 else ""


def load_references(paths: list[Path], names: list[str] | None = None, skip_infeasible: bool = True,
                    split: str | None = None, contents: list[str] | None = None, clusters: list[str] | None = None
                    ) -> tuple[list[G1Reference], list[str]]:
    """References from .npz files/folders, optionally restricted to a split (`split.json:train`) and to
    content labels; infeasible ones (the retargeter's verdict) are skipped and reported."""
    files: list[Path] = []
    for p in paths:
        files += sorted(Path(p).rglob("*.npz")) if Path(p).is_dir() else [Path(p)]
    allowed = None
    if split:
        split_path, _, split_name = split.rpartition(":")
        allowed = set(json.loads(Path(split_path).read_text())["splits"][split_name])
    refs, skipped = [], []
    for f in files:
        if names and not any(n in f.stem for n in names):
            continue
        if allowed is not None and f.stem not in allowed:
            continue
        if contents and clip_content(f.stem) not in contents:
            continue
        ok, reasons = G1Reference.stored_feasibility(f)
        if skip_infeasible and not ok:
            skipped.append(f"{f.stem}: {'; '.join(reasons)}")
            continue
        ref = G1Reference.load(f)
        if clusters:
            from training.tracker.clusters import assign_cluster

            if assign_cluster(ref) not in clusters:
                continue
        refs.append(ref)
    return refs, skipped


def training_references(refs: list[Path], extra: list[Path], names: list[str] | None = None, split: str | None = None,
                        contents: list[str] | None = None, clusters: list[str] | None = None
                        ) -> tuple[list[G1Reference], list[str]]:
    """A run's references: ``refs`` restricted to the split, names, contents and clusters, plus the ``extra``
    folders (generated references: no split of their own) restricted to the same contents and clusters, so an
    expert of one content cluster sees only that cluster's generated clips too."""
    out, skipped = load_references(refs, names, split=split, contents=contents, clusters=clusters)
    if extra:
        more, sk = load_references(extra, contents=contents, clusters=clusters)
        print(f"[tracker] + {len(more)} references from {[str(p) for p in extra]}")
        out, skipped = out + more, skipped + sk
    return out, skipped


def truncate_curves(csv_path: Path, iteration: int) -> int:
    """Drop the rows after ``iteration`` (the checkpoint a run resumes from): a run ended between two saves
    logged iterations it will run again. Returns how many rows were dropped."""
    if not csv_path.is_file():
        return 0
    with open(csv_path, newline="") as fh:  # the csv module's \r\n line ends stay as they are
        lines = fh.read().splitlines(keepends=True)
    if not lines:
        return 0
    keep = [lines[0]] + [ln for ln in lines[1:] if ln.strip() and int(float(ln.split(",", 1)[0])) <= iteration]
    if len(keep) < len(lines):
        with open(csv_path, "w", newline="") as fh:
            fh.write("".join(keep))
    return len(lines) - len(keep)


def device_default() -> str:
    return "cuda" if torch.cuda.is_available() else "cpu"


def plot_panels(csv_path: Path, png: Path, panels: list[tuple[str, list[str]]]) -> None:
    """One panel per (title, csv columns) against samples; a legend where a panel has several columns."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(open(csv_path)))
    if not rows:
        return
    x = [float(r["samples"]) / 1e6 for r in rows]
    fig, ax = plt.subplots(1, len(panels), figsize=(4.3 * len(panels), 3.5))
    for a, (title, keys) in zip(np.atleast_1d(ax), panels):
        for k in keys:
            a.plot(x, [float(r[k]) for r in rows], label=k.removeprefix("r_"))
        if len(keys) > 1:
            a.legend(fontsize=7)
        a.set_title(title)
        a.set_xlabel("samples [M]")
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def plot_curves(csv_path: Path, png: Path) -> None:
    plot_panels(csv_path, png, [("mean step reward", ["reward"]), ("episode length [steps]", ["episode_len"]),
                                ("reward terms (exp kernels)", ["r_joint_pos", "r_root_pose", "r_end_effector",
                                                                "r_root_vel"])])


def train(refs: list[G1Reference], out: Path, iters: int, num_envs: int = 256, nthread: int = 2,
          seed: int = 0, save_every: int = 10, policy_cfg: PolicyConfig = PolicyConfig(),
          ppo_cfg: PPOConfig = PPOConfig(), env_overrides: dict | None = None, device: str | None = None,
          log=print, reset_std: float | None = None, init: Path | None = None, critic_warmup: int = 0,
          anchor_weights: tuple[float, float] | None = None, refit_every: int = 0,
          anchor_scales: tuple[float, float] | None = None, alive_weight: float | None = None) -> dict:
    """PPO on ``refs`` into ``out`` (resumed from its checkpoint.pt); ``critic_warmup``: the run's first iterations
    train the value function alone (at lr 1e-3), for a warm start whose critic does not know the policy (a DAgger
    student's critic was never trained: PPO on its advantages degraded the policy's tracking); ``anchor_weights``:
    the anchor position and heading terms' weights (``RewardWeights.anchored``) for an anchor-observing policy,
    ``anchor_scales`` their kernels' scales; ``alive_weight``: the weight of the term paid for every step not
    terminated (what a fall costs beside the tracking terms it ends; default the table's 0.03, scaled with the others);
    ``refit_every``: every that many iterations the env's velocity model is re-fitted to the policy's current gait
    (`velocity_estimator.OnlineRefit`), kept as ``estimator.pt`` in ``out`` and resumed from there."""
    d = distributed.init(device or device_default())
    device = distributed.device_for(device or device_default())
    main_rank = d.is_main
    if not main_rank:
        log = lambda *_a, **_k: None  # noqa: E731 - rank 0 alone logs and writes
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)  # the same initial policy on every rank (broadcast below makes sure)
    torch.set_num_threads(1)
    bank = ReferenceBank(refs)
    # each rank its own environments: a seed of its own (rank 0 = the single-process run)
    env_cfg = EnvConfig(num_envs=num_envs, nthread=nthread, seed=seed + 1000 * d.rank, policy=policy_cfg)
    if policy_cfg.anchor:  # the path is rewarded where it is observed
        env_cfg = replace(env_cfg, rewards=RewardWeights.anchored(*(anchor_weights or (0.12, 0.08)),
                                                                  *(anchor_scales or (None, None))))
    if alive_weight is not None:
        env_cfg = replace(env_cfg, rewards=replace(env_cfg.rewards, alive=Term(alive_weight, 0.0)))
    env_cfg = replace(env_cfg, **(env_overrides or {}))
    refit = None
    if refit_every > 0:
        if not policy_cfg.anchor or env_cfg.estimator == "kinematic":
            raise ValueError("re-fitting the estimate needs an anchor-observing policy and a velocity model "
                             "(--anchor --estimator learned | PATH)")
        from styleg1_common.paths import deployed_velocity_estimator
        from training.tracker.velocity_estimator import OnlineRefit

        start = out / "estimator.pt" if (out / "estimator.pt").is_file() else \
            (deployed_velocity_estimator() if env_cfg.estimator == "learned" else Path(env_cfg.estimator))
        refit = OnlineRefit(start, seed=seed + 1000 * d.rank)
        env_cfg = replace(env_cfg, estimator=str(start))
        log(f"[tracker] the velocity model re-fitted every {refit_every} iterations, from {start}")
    env = TrackingEnv(bank, env_cfg)
    env.refit = refit
    policy = TrackerPolicy(policy_cfg)
    ppo = PPO(policy, ppo_cfg, device=device)
    start_iter, samples = 0, 0
    ck_path = out / "checkpoint.pt"
    if ck_path.is_file():
        ck = torch.load(ck_path, map_location=device, weights_only=True)
        policy.load_state_dict(ck["policy"])
        ppo.opt.load_state_dict(ck["optimizer"])
        ppo.lr = float(ck["lr"])
        start_iter, samples = int(ck["iteration"]), int(ck["samples"])
        for i, fc in enumerate(ck.get("fail_counts", [])):
            if i < len(env.fail_counts) and len(fc) == len(env.fail_counts[i]):
                env.fail_counts[i] = np.asarray(fc, dtype=np.float64)
        if len(ck.get("ref_failure", [])) == len(env.ref_failure):
            env.ref_failure[:] = ck["ref_failure"]
        dropped = truncate_curves(out / "curves.csv", start_iter) if main_rank else 0
        log(f"[tracker] resumed from {ck_path} at iteration {start_iter} ({samples / 1e6:.2f} M samples)"
            + (f"; {dropped} curve rows after it dropped" if dropped else ""))
    elif init is not None:
        # warm start (an expert or a variant fine-tuned from another run's policy): weights, normaliser and
        # that run's adaptive learning rate; iterations and samples count from zero in this run
        blob = torch.load(init, map_location=device, weights_only=True)
        # new inputs (the anchor block): zero weights, so the policy starts as the one it came from; their
        # normalisation from the first observations
        old_dim = warm_start(policy, blob["policy"] if "policy" in blob else blob["state_dict"], env.observe)
        if old_dim is not None:
            log(f"[tracker] warm start grew its inputs {old_dim} -> {policy_cfg.obs_dim}")
        ppo.lr = float(blob.get("lr", 1e-4))
        for g in ppo.opt.param_groups:
            g["lr"] = ppo.lr
        log(f"[tracker] warm start from {init} (its iteration {blob.get('iteration', '?')}), lr {ppo.lr:.1e}")
    if reset_std is not None:
        # exploration noise (action units); with a small std the KL-adaptive step in the mean is tiny too
        with torch.no_grad():
            policy.log_std.fill_(math.log(reset_std))
        log(f"[tracker] action std reset to {reset_std}")
    distributed.broadcast_module(policy)
    torch.manual_seed(seed + 1000 * d.rank)  # exploration noise of its own on each rank
    if main_rank:
        (out / "config.json").write_text(json.dumps({
            "references": bank.names, "num_envs": num_envs, "seed": seed, "policy": asdict(policy_cfg),
            "ppo": asdict(ppo_cfg), "env": {k: v for k, v in asdict(env_cfg).items() if k != "policy"},
            "init": str(init) if init else None, "ranks": d.world, "num_envs_global": num_envs * d.world},
            indent=2, default=str))
    csv_path = out / "curves.csv"
    writer = None
    obs = env.observe()
    t_start = time.monotonic()
    last = {}
    for it in range(start_iter, start_iter + iters):
        t0 = time.monotonic()
        batch, obs, stats = ppo.collect(env, obs)
        t1 = time.monotonic()
        warm = it < critic_warmup
        if warm:
            for g in ppo.opt.param_groups:
                g["lr"] = 1e-3
        upd = ppo.update(batch, actor=not warm)
        if warm:
            for g in ppo.opt.param_groups:
                g["lr"] = ppo.lr
            upd["lr"] = ppo.lr
        if refit is not None and (it + 1) % refit_every == 0:
            r = refit.fit()
            if r is not None:
                distributed.broadcast_module(refit.net)  # every rank runs rank 0's re-fit (its data, its weights)
                env.odometry.velocity = refit.model()
                log(f"[tracker] estimate re-fitted on {r['ticks']} ticks: held-out scale {r['scale_before']:.3f} -> "
                    f"{r['scale_after']:.3f}, projection {r['projection_before']:.3f} -> {r['projection_after']:.3f}, "
                    f"MSE {r['heldout_mse_before']:.4f} -> {r['heldout_mse_after']:.4f}")
        t2 = time.monotonic()
        n = batch["obs"].shape[0] * d.world  # the global batch
        samples += n
        stats = {k: distributed.mean_scalar(v) if isinstance(v, float) else v for k, v in stats.items()}
        row = {"iteration": it + 1, "samples": samples, "collect_steps_per_s": n / (t1 - t0),
               "update_s": t2 - t1, **stats, **upd}
        if not main_rank:
            last = row
            continue
        if writer is None:
            new = not csv_path.is_file()
            fh = open(csv_path, "a", newline="")
            writer = csv.DictWriter(fh, fieldnames=list(row))
            if new:
                writer.writeheader()
        writer.writerow(row)
        fh.flush()
        last = row
        log(f"[tracker] it {it + 1}/{start_iter + iters} samples {samples / 1e6:.2f}M reward {stats['reward']:.3f} "
            f"ep_len {stats['episode_len']:.0f} term {stats['terminated']} sps {row['collect_steps_per_s']:.0f} "
            f"kl {upd['kl']:.4f} lr {upd['lr']:.1e} std {upd['action_std']:.2f}")
        if (it + 1) % save_every == 0 or it + 1 == start_iter + iters:
            torch.save({"policy": policy.state_dict(), "optimizer": ppo.opt.state_dict(), "lr": ppo.lr,
                        "iteration": it + 1, "samples": samples,
                        "fail_counts": [fc.tolist() for fc in env.fail_counts],
                        "ref_failure": env.ref_failure.tolist()}, ck_path)
            save_policy(out / "policy.pt", policy, extra={"iteration": it + 1, "samples": samples,
                                                          "references": bank.names})
            if refit is not None:
                refit.save(out / "estimator.pt", iteration=it + 1)
            plot_curves(csv_path, out / "curves.png")
    if writer is not None:
        fh.close()
    last["wall_s"] = time.monotonic() - t_start
    return last


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.tracker.train", description=__doc__.splitlines()[0])
    ap.add_argument("--refs", type=Path, nargs="+", required=True, help="reference .npz files or folders")
    ap.add_argument("--names", nargs="*", default=None, help="only references whose file name contains one of these")
    ap.add_argument("--split", default=None, help="SPLIT_JSON:NAME, e.g. models/eval/split.json:train")
    ap.add_argument("--contents", nargs="*", default=None, help="only these content labels (e.g. walk walk-turn-left)")
    ap.add_argument("--content-cluster", default=None,
                    help="only the contents of this content cluster (walk run gesture: training.tracker.clusters)")
    ap.add_argument("--clusters", nargs="*", default=None,
                    help="only references of these content clusters (straight turning circle upper_body): an expert")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--iters", type=int, default=100)
    ap.add_argument("--num-envs", type=int, default=256)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save-every", type=int, default=10)
    ap.add_argument("--no-preview", action="store_true", help="ablation: current reference frame only")
    ap.add_argument("--anchor", action="store_true",
                    help="observe the anchor (path and heading) error from the leg-odometry estimate and reward the "
                         "true path (tracker_node.policy, training.tracker.rewards.RewardWeights.anchored)")
    ap.add_argument("--anchor-weights", type=float, nargs=2, default=None, metavar=("POS", "HEADING"),
                    help="with --anchor: the anchor position and heading reward weights (default 0.12 0.08; the "
                         "paper's terms are scaled so that all weights sum to 1)")
    ap.add_argument("--anchor-scales", type=float, nargs=2, default=None, metavar=("POS", "HEADING"),
                    help="with --anchor: the anchor terms' kernel scales, exp(-scale * error) with the error in m^2 / "
                         "rad^2 (default 4 4: std 0.5 m / 0.5 rad; BeyondMimic's 0.3 m is 11)")
    ap.add_argument("--anchor-termination", type=float, default=0.0, metavar="M",
                    help="end an episode when the true pelvis is more than M metres (horizontal) from the "
                         "reference's (0: off)")
    ap.add_argument("--estimator", default="kinematic",
                    help="with --anchor: the pose estimate the anchor observation comes from in the training environment: "
                         "kinematic (leg odometry alone), learned (the deployed slip correction, as the robot runs it) or "
                         "a velocity model's path")
    ap.add_argument("--adaptive-refs", type=float, default=0.0, metavar="SHARE",
                    help="share of episode starts whose reference is drawn by its failure rate (moving average over "
                         "its episodes), the rest uniform over references (0: uniform; EnvConfig.adaptive_refs)")
    ap.add_argument("--refit-estimator", type=int, default=0, metavar="EVERY",
                    help="with --anchor and a velocity-model --estimator: re-fit that model to the policy's current "
                         "gait every EVERY iterations on the env's own true velocities "
                         "(velocity_estimator.OnlineRefit; kept as OUT/estimator.pt; 0: off)")
    ap.add_argument("--device", default=None)
    ap.add_argument("--reset-std", type=float, default=None, help="set the policy's action std (e.g. on resume)")
    ap.add_argument("--critic-warmup", type=int, default=0,
                    help="the run's first N iterations train the value function alone (a warm start from a DAgger "
                         "student, whose critic was never trained)")
    ap.add_argument("--init", type=Path, default=None,
                    help="warm start from another run's checkpoint.pt / policy.pt when --out has no checkpoint")
    ap.add_argument("--extra-refs", type=Path, nargs="*", default=[],
                    help="more reference folders (no split filter; --contents / --content-cluster / --clusters apply), "
                         "e.g. generated stylized references")
    ap.add_argument("--alive-weight", type=float, default=None, metavar="W",
                    help="weight of the reward paid for every step not terminated (the table's 0.03 by default, "
                         "scaled with the other terms under --anchor): raised, a fall costs more against the "
                         "tracking terms it ends")
    args = ap.parse_args(argv)
    if args.alive_weight is not None and not 0.0 <= args.alive_weight <= 1.0:
        ap.error(f"--alive-weight {args.alive_weight}: between 0 and 1")
    if args.anchor_scales and (not args.anchor or min(args.anchor_scales) <= 0):
        ap.error(f"--anchor-scales {args.anchor_scales}: positive, with --anchor")
    if args.anchor_weights and not args.anchor:
        ap.error("--anchor-weights needs --anchor (the anchor terms reward an anchor-observing policy)")
    if args.anchor_weights and (min(args.anchor_weights) < 0 or sum(args.anchor_weights) >= 1):
        ap.error(f"--anchor-weights {args.anchor_weights}: non-negative, summing to less than 1")
    if args.anchor_termination < 0:
        ap.error(f"--anchor-termination {args.anchor_termination}: a distance in metres, 0 for off")
    if args.refit_estimator < 0 or (args.refit_estimator and (not args.anchor or args.estimator == "kinematic")):
        ap.error(f"--refit-estimator {args.refit_estimator}: a number of iterations, with --anchor and a velocity "
                 "model --estimator (learned or a path)")
    if not 0.0 <= args.adaptive_refs <= 1.0:
        ap.error(f"--adaptive-refs {args.adaptive_refs}: a share between 0 and 1")
    if args.content_cluster:
        from training.tracker.clusters import CONTENT_CLUSTERS

        if args.content_cluster not in CONTENT_CLUSTERS:
            ap.error(f"--content-cluster {args.content_cluster!r}: one of {sorted(CONTENT_CLUSTERS)}")
        args.contents = [*(args.contents or []), *CONTENT_CLUSTERS[args.content_cluster]]
    refs, skipped = training_references(args.refs, args.extra_refs, args.names, args.split, args.contents,
                                        args.clusters)
    for s in skipped:
        print(f"[tracker] skipping infeasible reference {s}")
    if not refs:
        print("[tracker] no references found", file=sys.stderr)
        return 2
    print(f"[tracker] {len(refs)} references, {sum(r.duration for r in refs):.0f} s in total")
    last = train(refs, args.out, args.iters, args.num_envs, args.threads, args.seed, args.save_every,
                 PolicyConfig(use_preview=not args.no_preview, anchor=args.anchor), device=args.device, reset_std=args.reset_std,
                 init=args.init, critic_warmup=args.critic_warmup, anchor_weights=args.anchor_weights,
                 refit_every=args.refit_estimator, anchor_scales=args.anchor_scales, alive_weight=args.alive_weight,
                 env_overrides={"anchor_error": args.anchor_termination, "estimator": args.estimator,
                                "adaptive_refs": args.adaptive_refs})
    print(json.dumps({k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in last.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
