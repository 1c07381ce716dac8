"""DAgger: distil the cluster experts into one generalist that needs no expert selection (paper section 4.2).

    python -m training.tracker.distill --experts models/tracker/experts --refs .cache/references \\
        --split models/eval/split.json:train --contents walk walk-turn-left walk-turn-right walk-back walk-left \\
        walk-right --extra-refs .cache/references_stylized --out models/tracker/cd_generalist --iters 300

Each iteration rolls the training env (`training.tracker.env`, the same physics, pushes and randomisation
as PPO) for ``--steps`` control steps. Every environment's reference belongs to one cluster
(`training.tracker.clusters`); that cluster's expert labels every visited observation with its action
(deterministic mean). With probability beta (decaying from ``--beta0``) an environment executes the
expert's action for the whole iteration, otherwise the student's: the student learns on the states its
own mistakes lead to, which is the point of DAgger over behaviour cloning. Labelled samples go into an
aggregated buffer (the most recent ``--buffer`` samples) and the student regresses the expert actions
(MSE on the action mean). Resumable from ``<out>/checkpoint.pt``; writes ``policy.pt`` (the deployable
policy with its contract), ``curves.csv`` and ``curves.png``.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from training import distributed
from training.tracker.clusters import CONTENT_CLUSTERS, GENERATED, cluster_for_experts
from training.tracker.env import EnvConfig, TrackingEnv
from training.tracker.train import plot_panels, training_references, truncate_curves
from tracker_node.policy import PolicyConfig, TrackerPolicy, load_policy, save_policy, warm_start
from tracker_node.reference import ReferenceBank


def load_experts(folder: Path | None, overrides: list[str] = ()) -> dict[str, TrackerPolicy]:
    """``<folder>/<cluster>/policy.pt`` for each cluster that has one, then each ``cluster=path/policy.pt`` of
    ``overrides`` (a cluster whose expert lives elsewhere, e.g. one trained without the anchor observation)."""
    paths = {p.parent.name: p for p in sorted(folder.glob("*/policy.pt"))} if folder is not None else {}
    for o in overrides:
        name, sep, path = o.partition("=")
        if not sep or not name or not path:
            raise ValueError(f"--expert {o!r}: expected <cluster>=<path to policy.pt>")
        paths[name] = Path(path)
    if not paths:
        raise FileNotFoundError(f"no expert policies under {folder} (expected <cluster>/policy.pt)")
    named = {n for n in paths if n.removesuffix(GENERATED) in CONTENT_CLUSTERS}
    if named and set(paths) - named:
        # one scheme per expert set (`cluster_for_experts`): a stray folder would switch it to the motion clusters
        raise ValueError(f"experts {sorted(named)} are content clusters but {sorted(set(paths) - named)} are not: "
                         f"name each expert with --expert CLUSTER=POLICY instead of the folder")
    experts = {}
    for name, p in paths.items():
        if not p.is_file():
            raise FileNotFoundError(f"expert {name}: {p} does not exist")
        experts[name], _ = load_policy(p)
    return experts


def student_config(experts: dict[str, TrackerPolicy]) -> PolicyConfig:
    """The student observes what the richest expert observes (the anchor block when any expert has it). Every
    expert's observation must be a prefix of the student's (the anchor block is the layout's last part), so an
    expert without the anchor reads the student's observation minus that block."""
    cfgs = [e.cfg for e in experts.values()]
    cfg = next((c for c in cfgs if c.anchor), cfgs[0])
    for name, e in experts.items():
        if replace(e.cfg, anchor=cfg.anchor) != cfg:
            raise ValueError(f"expert {name}: its observation layout differs from the others' beyond the anchor block")
    return cfg


def plot(csv_path: Path, png: Path) -> None:
    plot_panels(csv_path, png, [("action MSE to experts", ["loss"]), ("episode length [steps]", ["episode_len"]),
                                ("beta (expert executes)", ["beta"])])


def distill(refs, experts: dict[str, TrackerPolicy], out: Path, iters: int, num_envs: int = 192, steps: int = 24,
            init: Path | None = None, beta0: float = 0.5, beta_decay: float = 0.99, buffer: int = 60000,
            batch: int = 1024, updates: int = 8, lr: float = 1e-4, seed: int = 0, save_every: int = 10,
            log=print, estimator: str = "kinematic", adaptive_refs: float = 0.0) -> dict:
    d = distributed.init("cpu")  # under torchrun: each rank its own environments, gradients averaged
    if not d.is_main:
        log = lambda *_a, **_k: None  # noqa: E731 - rank 0 alone logs and writes
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)
    torch.set_num_threads(1)
    clusters = [cluster_for_experts(r, experts) for r in refs]
    keep = [i for i, c in enumerate(clusters) if c in experts]
    if len(keep) < len(refs):
        log(f"[distill] {len(refs) - len(keep)} references of clusters without an expert left out")
    refs, clusters = [refs[i] for i in keep], [clusters[i] for i in keep]
    names = sorted(experts)
    ref_cluster = np.array([names.index(c) for c in clusters])
    pcfg = student_config(experts)
    expert_dims = {c: experts[c].cfg.obs_dim for c in names}
    bank = ReferenceBank(refs)
    env = TrackingEnv(bank, EnvConfig(num_envs=num_envs, nthread=1, seed=seed + 1000 * d.rank, policy=pcfg,
                                      estimator=estimator, adaptive_refs=adaptive_refs))
    student = TrackerPolicy(pcfg)
    opt = torch.optim.Adam(student.parameters(), lr=lr)
    rng = np.random.default_rng([seed, d.rank] if d.enabled else seed)
    it0, samples = 0, 0
    ck_path = out / "checkpoint.pt"
    if ck_path.is_file():
        ck = torch.load(ck_path, weights_only=True)
        student.load_state_dict(ck["policy"])
        opt.load_state_dict(ck["optimizer"])
        it0, samples = int(ck["iteration"]), int(ck["samples"])
        if d.is_main:
            truncate_curves(out / "curves.csv", it0)
        log(f"[distill] resumed from {ck_path} at iteration {it0}")
    elif init is not None:
        blob = torch.load(init, weights_only=True)
        # a warm start without the anchor block: its inputs start at zero weight, normalised from data
        old_dim = warm_start(student, blob["policy"] if "policy" in blob else blob["state_dict"], env.observe)
        if old_dim is not None:
            log(f"[distill] warm start grew its inputs {old_dim} -> {pcfg.obs_dim}")
        log(f"[distill] student warm start from {init}")
    distributed.broadcast_module(student)
    if d.is_main:
        (out / "config.json").write_text(json.dumps({"ranks": d.world,
        "experts": {c: int((ref_cluster == names.index(c)).sum()) for c in names}, "references": bank.names,
        "anchor": pcfg.anchor, "num_envs": num_envs, "steps": steps, "init": str(init) if init else None, "beta0": beta0,
        "beta_decay": beta_decay, "buffer": buffer, "batch": batch, "updates": updates, "lr": lr, "seed": seed,
        "estimator": estimator, "adaptive_refs": adaptive_refs},
            indent=2))
    obs_dim = pcfg.obs_dim
    buf_obs = np.zeros((buffer, obs_dim), np.float32)
    buf_act = np.zeros((buffer, 29), np.float32)
    filled, head = 0, 0
    csv_path = out / "curves.csv"
    new = not csv_path.is_file()
    fh = open(csv_path if d.is_main else os.devnull, "a", newline="")
    writer = csv.DictWriter(fh, fieldnames=["iteration", "samples", "beta", "loss", "episode_len", "terminated",
                                            "episodes", "steps_per_s"])
    if new and d.is_main:
        writer.writeheader()
    obs = env.observe()
    last: dict = {}
    for it in range(it0, it0 + iters):
        t0 = time.monotonic()
        beta = beta0 * beta_decay ** it
        use_expert = rng.random(env.n) < beta
        lens, n_term = [], 0
        for _ in range(steps):
            o = torch.as_tensor(obs)
            if d.enabled:  # the normaliser sees every rank's states: equal on all ranks
                student.norm.update_from_moments(*distributed.global_moments(o))
            else:
                student.norm.update(o)
            with torch.no_grad():
                a_s = student.actor_mean(o).numpy()
                a_e = np.empty_like(a_s)
                cl = ref_cluster[env.ref_idx]
                for k, c in enumerate(names):
                    ids = np.where(cl == k)[0]
                    if len(ids):
                        a_e[ids] = experts[c].actor_mean(o[ids, :expert_dims[c]]).numpy()
            idx = (head + np.arange(env.n)) % buffer
            buf_obs[idx], buf_act[idx] = obs, a_e
            head = (head + env.n) % buffer
            filled = min(buffer, filled + env.n)
            act = np.where(use_expert[:, None], a_e, a_s)
            obs, _, _, _, info = env.step(act)
            lens += info["episode_len"].tolist()
            n_term += int(info["terminated"].sum())
        t1 = time.monotonic()
        samples += steps * env.n * d.world
        losses = []
        for _ in range(updates):
            ix = rng.integers(0, filled, batch)
            pred = student.actor_mean(torch.as_tensor(buf_obs[ix]))
            loss = torch.mean((pred - torch.as_tensor(buf_act[ix])) ** 2)
            opt.zero_grad()
            loss.backward()
            distributed.average_gradients(student)
            torch.nn.utils.clip_grad_norm_(student.parameters(), 1.0)
            opt.step()
            losses.append(distributed.mean_scalar(loss.item()))
        row = {"iteration": it + 1, "samples": samples, "beta": beta, "loss": float(np.mean(losses)),
               "episode_len": float(np.mean(lens)) if lens else float("nan"), "terminated": n_term,
               "episodes": len(lens), "steps_per_s": steps * env.n / (t1 - t0)}
        writer.writerow(row)
        fh.flush()
        last = row
        log(f"[distill] it {it + 1}/{it0 + iters} samples {samples / 1e6:.2f}M beta {beta:.3f} loss {row['loss']:.4f} "
            f"ep_len {row['episode_len']:.0f} term {n_term} sps {row['steps_per_s']:.0f}")
        if d.is_main and ((it + 1) % save_every == 0 or it + 1 == it0 + iters):
            torch.save({"policy": student.state_dict(), "optimizer": opt.state_dict(), "iteration": it + 1,
                        "samples": samples}, ck_path)
            save_policy(out / "policy.pt", student, extra={"iteration": it + 1, "samples": samples,
                                                           "distilled_from": names, "references": bank.names})
            plot(csv_path, out / "curves.png")
    fh.close()
    return last


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.tracker.distill", description=__doc__.splitlines()[0])
    ap.add_argument("--experts", type=Path, default=None, help="folder with <cluster>/policy.pt")
    ap.add_argument("--expert", action="append", default=[], metavar="CLUSTER=POLICY",
                    help="one cluster's expert from elsewhere (repeatable; overrides --experts' one); CLUSTER:generated "
                         "names an expert for that content cluster's generated references only")
    ap.add_argument("--refs", type=Path, nargs="+", required=True)
    ap.add_argument("--split", default=None)
    ap.add_argument("--contents", nargs="*", default=None)
    ap.add_argument("--extra-refs", type=Path, nargs="*", default=[])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--init", type=Path, default=None, help="student warm start (checkpoint.pt / policy.pt)")
    ap.add_argument("--iters", type=int, default=300)
    ap.add_argument("--num-envs", type=int, default=192)
    ap.add_argument("--steps", type=int, default=24)
    ap.add_argument("--beta0", type=float, default=0.5)
    ap.add_argument("--beta-decay", type=float, default=0.99)
    ap.add_argument("--buffer", type=int, default=60000)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save-every", type=int, default=10)
    ap.add_argument("--estimator", default="kinematic",
                    help="the anchor's pose estimate in the training environment: kinematic (leg odometry alone), "
                         "learned (the deployed slip correction, as the robot runs it) or a velocity model's path")
    ap.add_argument("--adaptive-refs", type=float, default=0.0,
                    help="share of episode starts whose reference is drawn by its failure rate under the rollouts "
                         "(BeyondMimic's adaptive sampling, over references; the rest uniform)")
    a = ap.parse_args(argv)
    if not 0.0 <= a.adaptive_refs <= 1.0:
        ap.error(f"--adaptive-refs {a.adaptive_refs} must be in [0, 1]")
    refs, skipped = training_references(a.refs, a.extra_refs, split=a.split, contents=a.contents)
    for s in skipped:
        print(f"[distill] skipping infeasible reference {s}")
    if not refs:
        print("[distill] no references", file=sys.stderr)
        return 2
    if a.experts is None and not a.expert:
        ap.error("give --experts FOLDER and/or --expert CLUSTER=POLICY")
    try:
        experts = load_experts(a.experts, a.expert)
    except (OSError, ValueError) as e:
        print(f"[distill] {e}", file=sys.stderr)
        return 2
    print(f"[distill] {len(refs)} references, experts {sorted(experts)}")
    last = distill(refs, experts, a.out, a.iters, a.num_envs, a.steps, a.init, a.beta0, a.beta_decay, a.buffer,
                   lr=a.lr, seed=a.seed, save_every=a.save_every, estimator=a.estimator,
                   adaptive_refs=a.adaptive_refs)
    print(json.dumps(last))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
