"""The state estimate's learned slip correction (`tracker_node.estimator.VelocityModel`): collect, train, evaluate.

    python -m training.tracker.velocity_estimator collect --split models/eval/split.json:train --rollouts 2 \\
        --out runs/velocity/train.npz
    python -m training.tracker.velocity_estimator collect --split models/eval/split.json:val --out runs/velocity/val.npz
    python -m training.tracker.velocity_estimator train --data runs/velocity/train.npz --val runs/velocity/val.npz \\
        --out models/tracker/velocity_estimator/velocity.pt
    python -m training.tracker.velocity_estimator evaluate --model models/tracker/velocity_estimator/velocity.pt \\
        --data runs/velocity/test.npz

**collect** runs the evaluation's rollouts (`tracker_node.offline.run_rollout`: 1 kHz capsule-foot physics, the
bridge's randomisation and pushes) of a tracking policy with its anchor fed the simulator's true pose, so that the
robot goes where the references go, and stores per control tick what the controller sensed (noise included) and where
the pelvis truly was; every content, the gestures too (standing still is what the estimate must not turn into a walk;
``--clusters`` picks content clusters). ``collect --physics training --expert walk=P --expert run=P ...`` records
the training environment instead (`training.tracker.env`, 200 Hz, box feet: each content cluster's expert on its
references, its anchor from ``--estimator`` as it trains, `EpisodeRecorder`), for a model the experts' PPO observes its
anchor through (``make velocity-estimator-training-physics``). **train** turns each rollout into the velocity model's inputs
with the estimator's own code (`LegOdometry` with ``keep_features``: `velocity_features`, windows of ``--history``
ticks as the running estimator fills them) and regresses the true planar pelvis velocity in the IMU heading frame
(MSE, AdamW, cosine learning rate); the checkpoint kept is the one with the lowest validation loss. **evaluate** integrates the model's
velocity over each recorded rollout (open loop, from the true start pose, as the running estimator does) and prints
per content cluster, against the kinematic leg odometry on the same ticks: the **scale** (the estimate's displacement
over the true one, `styleg1_common.path`'s displacement ratio; 1 = no lag), the share of rollouts with the scale within
+-5 %, the \\|heading\\| of the estimate's displacement against the true one and the estimate's end-point error per
metre travelled (medians; rollouts travelling under 0.5 m left out), and over the rollouts that stay in place (the
gestures) the **in-place drift**, the distance between the estimate's and the true end point. The closed-loop
figures (the policy steering by the estimate) come from ``training.tracker.evaluate --estimator``.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

SENSED = ("time", "quat_wxyz", "gyro", "q", "dq", "acc", "root_pos", "root_quat_wxyz")

_W: dict = {}


def _init(policy: str) -> None:
    import torch

    from g1_sim_bridge.randomization import RandomizationRanges
    from g1_sim_bridge.sim import G1Sim, SimConfig
    from tracker_node.controller import TrackingController

    torch.set_num_threads(1)
    _W["sim"] = G1Sim(SimConfig(), RandomizationRanges())
    _W["ctl"] = TrackingController.from_checkpoint(Path(policy), "kinematic")


def _collect_one(job) -> dict | None:
    from g1_robot.reference import G1Reference
    from tracker_node.offline import RolloutConfig, run_rollout
    from training.tracker.clusters import content_cluster

    path, seed, clusters = job
    ref = G1Reference.load(Path(path))
    cluster = content_cluster(ref)
    if clusters and cluster not in clusters:
        return None
    r = run_rollout(_W["sim"], _W["ctl"], ref, seed, RolloutConfig(pose="truth"), sensed=True)
    return {"reference": ref.reference_id, "cluster": cluster, "success": r["success"], **r["sensed"]}


def collect(policy: Path, files: list[Path], rollouts: int, out: Path, workers: int = 1, seed: int = 0,
            clusters: tuple[str, ...] = ()) -> int:
    jobs = [(str(f), seed + 1000 * i + k, tuple(clusters)) for i, f in enumerate(files) for k in range(rollouts)]
    rows: list[dict] = []
    t0 = time.monotonic()
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init, initargs=(str(policy),)) as pool:
        for i, r in enumerate(pool.imap(_collect_one, jobs)):
            if r is not None:
                rows.append(r)
            if (i + 1) % max(1, len(jobs) // 20) == 0 or i + 1 == len(jobs):
                print(f"[velocity_estimator] collect {i + 1}/{len(jobs)} rollouts ({len(rows)} kept, "
                      f"{time.monotonic() - t0:.0f} s)", flush=True)
    if not rows:
        raise SystemExit("[velocity_estimator] no references of the chosen clusters among the files")
    return save_rollouts(rows, out, str(policy))


class EpisodeRecorder:
    """What a `training.tracker.env.TrackingEnv`'s state estimate was fed, control tick by control tick, kept per
    episode (the env calls ``record`` as it updates the estimate and ``end`` when it resets an environment): the
    training physics' rollouts in ``collect``'s format. Episodes shorter than ``min_ticks`` are dropped."""

    def __init__(self, env, clusters: list[str], min_ticks: int = 25):
        self.env, self.clusters, self.min_ticks = env, clusters, min_ticks
        self.open: list[dict[str, list]] = [{k: [] for k in SENSED} for _ in range(env.n)]
        self.rows: list[dict] = []

    def record(self, ids, **arrays) -> None:
        for j, i in enumerate(np.asarray(ids)):
            for k in SENSED:
                self.open[i][k].append(np.array(arrays[k][j], dtype=np.float64))

    def end(self, ids) -> None:
        env = self.env
        for i in np.asarray(ids):
            ep = self.open[i]
            if len(ep["time"]) >= self.min_ticks:
                r = int(env.ref_idx[i])
                complete = (env.t[i] >= env.bank.durations[r] - 1e-6
                            or env.t[i] - env.t0[i] >= env.cfg.max_episode_s - 1e-6)  # truncated, not terminated
                self.rows.append({"reference": env.bank.names[r], "cluster": self.clusters[r],
                                  "success": bool(complete), **{k: np.stack(v) for k, v in ep.items()}})
            self.open[i] = {k: [] for k in SENSED}


def collect_training(experts: dict[str, Path], refs: list[Path], split: str | None, extra: list[Path], steps: int,
                     out: Path, envs: int = 192, seed: int = 0, estimator: str = "learned") -> int:
    """``collect --physics training``: each content cluster's expert in the training environment (200 Hz, box feet,
    the bridge's randomisation, noise and pushes, failure-weighted starts), its mean action, its anchor from
    ``estimator`` as it trains, on that cluster's references, ``steps`` control ticks of ``envs`` environments ->
    the episodes in ``collect``'s format."""
    import torch

    from tracker_node.policy import load_policy
    from tracker_node.reference import ReferenceBank
    from training.tracker.clusters import CONTENT_CLUSTERS, content_cluster
    from training.tracker.env import EnvConfig, TrackingEnv, drive
    from training.tracker.train import training_references

    torch.set_num_threads(1)
    rows: list[dict] = []
    t0 = time.monotonic()
    for cluster, policy_path in experts.items():
        if cluster not in CONTENT_CLUSTERS:
            raise SystemExit(f"[velocity_estimator] {cluster}: not a content cluster ({', '.join(CONTENT_CLUSTERS)})")
        chosen, _ = training_references(refs, extra, split=split, contents=list(CONTENT_CLUSTERS[cluster]))
        if not chosen:
            raise SystemExit(f"[velocity_estimator] no {cluster} references in {refs} ({split})")
        policy, _ = load_policy(Path(policy_path))
        env = TrackingEnv(ReferenceBank(chosen), EnvConfig(num_envs=envs, nthread=1, policy=policy.cfg,
                                                           seed=seed + len(rows), estimator=estimator))  # per cluster
        rec = EpisodeRecorder(env, [content_cluster(r) for r in chosen])
        env.recorder = rec  # the first episodes are kept from here on
        for k, _ in enumerate(drive(env, policy, steps)):
            if (k + 1) % max(1, steps // 5) == 0:
                print(f"[velocity_estimator] {cluster}: {k + 1}/{steps} ticks x {envs} environments, "
                      f"{len(rec.rows)} episodes ({time.monotonic() - t0:.0f} s)", flush=True)
        rec.end(np.arange(env.n))  # the episodes still running end with the collection
        rows += rec.rows
    return save_rollouts(rows, out, ",".join(f"{c}={p}" for c, p in experts.items()))


class OnlineRefit:
    """A training env's velocity model kept fitted to the gait its policy walks now (``training.tracker.train
    --refit-estimator``), as a robot's odometry is re-calibrated against motion capture when its gait changes: a
    model fitted to one set of gaits reads a policy that drifts off them short (measured: 1.002 -> 0.930 over 900
    PPO iterations of the run teacher), the policy then believes it is behind and over-runs.

    The env hands over, every control tick, each robot's input window (as `LegOdometry` filled it) and its true planar
    pelvis velocity in the IMU heading frame, the label `rollout_features` makes from a recorded rollout; a ``share``
    of the robots (drawn anew each tick) is kept, the newest ``capacity`` ticks in all. ``fit`` holds out the newest
    ``holdout`` of them (the gait of now, unseen by the fit), fine-tunes on the rest for ``steps`` AdamW steps pulled
    toward the starting weights (``anchor`` x the squared distance, L2-SP; the input normalisation stays the
    checkpoint's); ``model`` gives the new weights as the env's estimate runs them. Its figures on the held-out
    ticks, before and after: the MSE, the **scale**, the mean estimated velocity projected on the mean true one over
    its square (the displacement ratio of those ticks in the heading frame: 1 = no lag), and the **projection**
    sum(estimate . truth) / sum(truth . truth) per tick (below 1 even for an unbiased estimate: a least-squares fit
    shrinks toward the mean where its inputs do not tell the velocity)."""

    def __init__(self, path: Path, capacity: int = 40_000, share: float = 0.125, steps: int = 100, batch: int = 512,
                 lr: float = 3e-4, anchor: float = 1e-3, holdout: float = 0.15, seed: int = 0):
        import torch

        from tracker_node.estimator import VELOCITY_FEATURES, velocity_net

        self.path = Path(path)
        ck = torch.load(self.path, map_location="cpu", weights_only=True)
        if ck.get("features") != VELOCITY_FEATURES:
            raise ValueError(f"{path}: trained on {ck.get('features')} features per tick, the estimator gives "
                             f"{VELOCITY_FEATURES}")
        self.ck = ck
        self.net = velocity_net(ck["history"] * VELOCITY_FEATURES, tuple(ck["hidden"]))
        self.net.load_state_dict(ck["state_dict"])
        self.theta0 = [p.detach().clone() for p in self.net.parameters()]
        self.mean, self.std = ck["mean"].float(), ck["std"].float()
        self.opt = torch.optim.AdamW(self.net.parameters(), lr, weight_decay=0.0)
        self.X = np.zeros((capacity, ck["history"] * VELOCITY_FEATURES), np.float32)
        self.Y = np.zeros((capacity, 2), np.float32)
        self.capacity, self.share, self.steps, self.batch = capacity, share, steps, batch
        self.anchor, self.holdout = anchor, holdout
        self.added = 0   # ticks observed in all (the buffer holds the newest `capacity`)
        self.fits: list[dict] = list(ck.get("meta", {}).get("refit", {}).get("fits", []))
        self.rng = np.random.default_rng(seed)

    def observe(self, windows: np.ndarray, velocity: np.ndarray) -> None:
        """(N, history, F) the robots' input windows, (N, 2) their true velocity in the IMU heading frame."""
        # the same count every tick (every rank of a distributed run re-fits at the same iterations)
        keep = np.sort(self.rng.choice(len(windows), max(1, round(self.share * len(windows))), replace=False))
        idx = (self.added + np.arange(len(keep))) % self.capacity
        self.X[idx] = windows[keep].reshape(len(keep), -1)
        self.Y[idx] = velocity[keep]
        self.added += len(keep)

    def _scores(self, X, Y) -> dict:
        import torch

        with torch.no_grad():
            p = self.net(X)
        mp, my = p.mean(0), Y.mean(0)
        return {"heldout_mse": torch.nn.functional.mse_loss(p, Y).item(),
                "scale": float((mp * my).sum() / (my * my).sum().clamp_min(1e-9)),
                "projection": float((p * Y).sum() / (Y * Y).sum().clamp_min(1e-9))}

    def fit(self) -> dict | None:
        """One re-fit (None while the buffer holds too few ticks): its held-out figures, before and after."""
        import torch

        n = min(self.added, self.capacity)
        if n < 4 * self.batch:
            return None
        order = (self.added - n + np.arange(n)) % self.capacity  # oldest first
        cut = int(n * (1.0 - self.holdout))
        X = (torch.from_numpy(self.X[order]) - self.mean) / self.std
        Y = torch.from_numpy(self.Y[order])
        Xt, Yt, Xh, Yh = X[:cut], Y[:cut], X[cut:], Y[cut:]
        before = self._scores(Xh, Yh)
        self.net.train()
        for _ in range(self.steps):
            b = torch.from_numpy(self.rng.integers(0, cut, self.batch))
            loss = torch.nn.functional.mse_loss(self.net(Xt[b]), Yt[b])
            if self.anchor > 0:
                loss = loss + self.anchor * sum(((p - p0) ** 2).sum() for p, p0 in zip(self.net.parameters(),
                                                                                        self.theta0))
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
        self.net.eval()
        after = self._scores(Xh, Yh)
        r = {"ticks": int(n), **{f"{k}_before": v for k, v in before.items()},
             **{f"{k}_after": v for k, v in after.items()}}
        self.fits.append(r)
        return r

    def model(self):
        """The current weights as the estimator runs them (`tracker_node.estimator.VelocityModel`)."""
        from tracker_node.estimator import VelocityModel

        return VelocityModel.from_net(self.net, self.mean, self.std, int(self.ck["history"]),
                                      dict(self.ck.get("meta", {})))

    def save(self, out: Path, **meta) -> None:
        """A velocity model checkpoint (the format `train` writes), its re-fits in ``meta["refit"]``."""
        import torch

        m = dict(self.ck.get("meta", {}))
        m["refit"] = {"from": str(m.get("refit", {}).get("from", self.path)), "fits": self.fits, **meta}
        torch.save({**{k: v for k, v in self.ck.items() if k not in ("state_dict", "meta")},
                    "state_dict": {k: v.detach().clone() for k, v in self.net.state_dict().items()}, "meta": m}, out)


def save_rollouts(rows: list[dict], out: Path, policy: str) -> int:
    lengths = np.array([len(r["time"]) for r in rows])
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, lengths=lengths, reference=np.array([r["reference"] for r in rows]),
                        cluster=np.array([r["cluster"] for r in rows]), success=np.array([r["success"] for r in rows]),
                        policy=policy, **{k: np.concatenate([r[k] for r in rows]) for k in SENSED})
    print(f"[velocity_estimator] {len(rows)} rollouts, {lengths.sum()} ticks -> {out}")
    return len(rows)


def load_rollouts(path: Path | list[Path]) -> list[dict]:
    """The rollouts of one ``collect`` file (or of several, in order)."""
    if isinstance(path, (list, tuple)):
        return [r for p in path for r in load_rollouts(p)]
    with np.load(path) as z:  # each key read once (an NpzFile decompresses the array on every access)
        arrays = {k: z[k] for k in (*SENSED, "lengths", "reference", "cluster")}
    ends = np.cumsum(arrays["lengths"])
    return [{"reference": str(arrays["reference"][i]), "cluster": str(arrays["cluster"][i]),
             **{k: arrays[k][a:b] for k in SENSED}} for i, (a, b) in enumerate(zip(np.r_[0, ends[:-1]], ends))]


def replay(r: dict, velocity=None, kinematics=None) -> tuple[np.ndarray, np.ndarray]:
    """Run the robot's estimator (`LegOdometry`, with the velocity model ``velocity`` or without) over one recorded
    rollout from its true start pose, tick by tick as the controller does -> the estimate's xy (T, 2) and the
    velocity features of every tick (T, F)."""
    from g1_robot import CONTROL_PERIOD_S
    from styleg1_common.geometry import yaw_from_wxyz
    from tracker_node.estimator import FootKinematics, LegOdometry

    kin = kinematics or FootKinematics()
    odo = LegOdometry(1, control_dt=CONTROL_PERIOD_S, velocity=velocity)
    odo.keep_features = True
    odo.reset([0], r["root_pos"][:1], [float(yaw_from_wxyz(r["root_quat_wxyz"][0]))])
    feet = kin.points_in_base(r["q"])
    f, xy = [], []
    for k in range(len(feet)):
        odo.update(feet[k][None], r["quat_wxyz"][k][None], acc=r["acc"][k][None], gyro=r["gyro"][k][None],
                   q=r["q"][k][None], dq=r["dq"][k][None])
        f.append(odo.last_features[0])
        xy.append(odo.xy[0].copy())
    return np.asarray(xy), np.asarray(f)


def rollout_features(r: dict, kinematics=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One recorded rollout -> per tick the velocity features (T, F), the kinematic estimate's xy (T, 2) and the
    true planar velocity in the IMU heading frame (T, 2), all by the running estimator's code (`replay`)."""
    from g1_robot import CONTROL_PERIOD_S
    from styleg1_common.geometry import yaw_from_wxyz
    from tracker_node.estimator import heading_rotate

    xy, f = replay(r, None, kinematics)
    yaw = yaw_from_wxyz(r["quat_wxyz"])
    v = np.diff(r["root_pos"][:, :2], axis=0, prepend=r["root_pos"][:1, :2]) / CONTROL_PERIOD_S
    return f, xy, heading_rotate(v, yaw, inverse=True)


def dataset(rollouts: list[dict], history: int):
    from tracker_node.estimator import FootKinematics, feature_windows

    kin = FootKinematics()
    X, Y = [], []
    for r in rollouts:
        f, _, y = rollout_features(r, kin)
        X.append(feature_windows(f, history)[1:].reshape(len(f) - 1, -1))  # the first tick has no motion yet
        Y.append(y[1:])
    return np.concatenate(X).astype(np.float32), np.concatenate(Y).astype(np.float32)


def train(data: Path | list[Path], val: Path | list[Path], out: Path, history: int = 8,
          hidden: tuple[int, ...] = (256, 128),
          epochs: int = 40, lr: float = 1e-3, weight_decay: float = 1e-4, batch: int = 512, seed: int = 0) -> dict:
    import torch

    from tracker_node.estimator import VELOCITY_FEATURES, velocity_net

    torch.manual_seed(seed)
    t0 = time.monotonic()
    Xtr, Ytr = dataset(load_rollouts(data), history)
    Xva, Yva = dataset(load_rollouts(val), history)
    print(f"[velocity_estimator] {len(Xtr)} training ticks, {len(Xva)} validation ticks, {Xtr.shape[1]} inputs "
          f"({time.monotonic() - t0:.0f} s)", flush=True)
    X, Y, Xv, Yv = map(torch.from_numpy, (Xtr, Ytr, Xva, Yva))
    mean, std = X.mean(0), X.std(0) + 1e-3
    X, Xv = (X - mean) / std, (Xv - mean) / std
    net = velocity_net(X.shape[1], hidden)
    opt = torch.optim.AdamW(net.parameters(), lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    best, best_state, curve = float("inf"), None, []
    for ep in range(epochs):
        net.train()
        perm = torch.randperm(len(X))
        tl = []
        for i in range(0, len(X), batch):
            b = perm[i:i + batch]
            loss = torch.nn.functional.mse_loss(net(X[b]), Y[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tl.append(loss.item())
        sched.step()
        net.eval()
        with torch.no_grad():
            vl = torch.nn.functional.mse_loss(net(Xv), Yv).item()
        curve.append({"epoch": ep + 1, "train_mse": float(np.mean(tl)), "val_mse": vl})
        if vl < best:
            best, best_state = vl, {k: v.clone() for k, v in net.state_dict().items()}
        print(f"[velocity_estimator] epoch {ep + 1}/{epochs} train MSE {np.mean(tl):.4f} val MSE {vl:.4f} "
              f"(m/s)^2", flush=True)
    meta = {"data": [str(p) for p in np.atleast_1d(data)], "val": [str(p) for p in np.atleast_1d(val)],
            "training_ticks": int(len(Xtr)), "epochs": epochs, "lr": lr,
            "weight_decay": weight_decay, "best_val_mse": best, "curve": curve}
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": best_state, "mean": mean, "std": std, "history": history, "hidden": list(hidden),
                "features": VELOCITY_FEATURES, "meta": meta}, out)
    print(f"[velocity_estimator] best validation MSE {best:.4f} -> {out}")
    return meta


def _path_scores(est: np.ndarray, true: np.ndarray) -> dict:
    """The estimate's path against the true one (`styleg1_common.path.path_following`, the figures every tracker
    evaluation reports): scale = its displacement ratio; heading and end-point error only when the pelvis travels."""
    from styleg1_common.path import TRAVELLING_M, path_following

    p = path_following(true, est)
    out = {"true_m": p["reference_displacement_m"], "end_error_m": p["end_point_error_m"]}
    if p["reference_displacement_m"] < TRAVELLING_M:
        return out
    return {**out, "scale": p["displacement_ratio"], "heading_deg": p["heading_error_deg"],
            "end_error_per_m": p["end_point_error_per_m"]}


def evaluate(model: Path | None, data: Path | list[Path]) -> dict:
    """Open-loop integration of the learned and the kinematic estimate over every recorded rollout (docstring)."""
    return {"data": [str(p) for p in np.atleast_1d(data)], **evaluate_rollouts(model, load_rollouts(data))}


def evaluate_rollouts(model: Path | None, rollouts: list[dict]) -> dict:
    """`evaluate` on rollouts in memory (`load_rollouts`' dicts: reference, cluster and the ``SENSED`` arrays)."""
    from tracker_node.estimator import FootKinematics, VelocityModel

    vm = VelocityModel.from_checkpoint(model) if model else None
    names = ("kinematic", "learned") if vm is not None else ("kinematic",)
    kin = FootKinematics()
    rows, paths = [], {}
    for r in rollouts:
        true = r["root_pos"][:, :2]
        ests = {}
        for name in names:
            xy, _ = replay(r, vm if name == "learned" else None, kin)
            ests[name] = _path_scores(xy, true)
            paths.setdefault(r["reference"], {"true": true})[name] = xy
        rows.append({"reference": r["reference"], "cluster": r["cluster"], **ests})
    summary = {}
    for c in sorted({r["cluster"] for r in rows}) + ["all"]:
        rs = [r for r in rows if c in ("all", r["cluster"])]
        moving = [r for r in rs if "scale" in r["kinematic"]]
        still = [r for r in rs if "scale" not in r["kinematic"]]
        summary[c] = {"rollouts": len(moving), "in_place_rollouts": len(still)}
        for name in names:
            e = {}
            if moving:
                sc = np.array([r[name]["scale"] for r in moving])
                e.update({"scale_median": float(np.median(sc)),
                          "scale_iqr": [float(np.percentile(sc, 25)), float(np.percentile(sc, 75))],
                          "within_5pct": float(np.mean(np.abs(sc - 1.0) <= 0.05)),
                          "heading_deg_median": float(np.median([abs(r[name]["heading_deg"]) for r in moving])),
                          "end_error_per_m_median": float(np.median([r[name]["end_error_per_m"] for r in moving]))})
            if still:
                e["in_place_drift_m_median"] = float(np.median([r[name]["end_error_m"] for r in still]))
            summary[c][name] = e
    return {"model": str(model) if model else None, "summary": summary, "rollouts": rows, "paths": paths}


def plot_paths(result: dict, png: Path, count: int = 6) -> None:
    """The true pelvis path of the ``count`` longest recorded rollouts with the two estimates integrated over the
    same ticks, one panel each (the start at the origin cross), and the training curve when the model has one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(result["rollouts"], key=lambda r: -r["kinematic"]["true_m"])[:count]
    fig, axes = plt.subplots(1, len(rows), figsize=(3.2 * len(rows), 3.4), squeeze=False)
    for ax, r in zip(axes[0], rows):
        p = result["paths"][r["reference"]]
        t0 = p["true"][0]
        ax.plot(*(p["true"] - t0).T, "k-", lw=2.0, label="true pelvis")
        ax.plot(*(p["kinematic"] - t0).T, "--", color="tab:orange", label="leg odometry")
        if "learned" in p:
            ax.plot(*(p["learned"] - t0).T, "-", color="tab:blue", label="learned")
        ax.plot(0, 0, "k+", ms=10)
        ax.set_aspect("equal", "datalim")
        ax.set_title(r["reference"].replace("dataset-", "d").replace("_", " "), fontsize=8)
        ax.set_xlabel("x [m]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("y [m]")
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle("pelvis path: truth vs the estimates (held-out rollouts, open loop)", fontsize=10)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)


def table(summary: dict) -> str:
    lines = ["| cluster | travelling / in place | estimate | scale median (IQR) | within +-5 % | \\|heading\\| | "
             "end error per m | in-place drift |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for c, s in summary.items():
        for name in ("kinematic", "learned"):
            if name not in s:
                continue
            e = s[name]
            moving = (f"{e['scale_median']:.3f} ({e['scale_iqr'][0]:.2f}-{e['scale_iqr'][1]:.2f}) | "
                      f"{100 * e['within_5pct']:.0f} % | {e['heading_deg_median']:.1f} deg | "
                      f"{e['end_error_per_m_median']:.3f} m") if "scale_median" in e else "– | – | – | –"
            drift = f"{e['in_place_drift_m_median']:.2f} m" if "in_place_drift_m_median" in e else "–"
            lines.append(f"| {c} | {s['rollouts']} / {s['in_place_rollouts']} | {name} | {moving} | {drift} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from styleg1_common.paths import DEPLOYED_TRACKER_POLICY, DEPLOYED_VELOCITY_ESTIMATOR

    ap = argparse.ArgumentParser(prog="training.tracker.velocity_estimator", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="record sensed rollouts of a policy steered by the true pose")
    c.add_argument("--policy", type=Path, default=Path(DEPLOYED_TRACKER_POLICY))
    c.add_argument("--refs", type=Path, nargs="+", default=[Path(".cache/references")])
    c.add_argument("--split", default="models/eval/split.json:train")
    c.add_argument("--contents", nargs="*", default=None)
    c.add_argument("--clusters", nargs="*", default=[], help="content clusters to keep (walk, run, gesture; "
                   "default every one)")
    c.add_argument("--rollouts", type=int, default=1, help="rollouts per reference (seeds)")
    c.add_argument("--max-refs", type=int, default=0)
    c.add_argument("--workers", type=int, default=1)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--physics", choices=("evaluation", "training"), default="evaluation",
                   help="evaluation: the offline rollout (1 kHz, capsule feet) of --policy steered by the true pose; "
                   "training: the training environment (200 Hz, box feet) of each --expert on its cluster")
    c.add_argument("--expert", action="append", default=[], metavar="CLUSTER=POLICY",
                   help="--physics training: a content cluster's policy (walk, run, gesture)")
    c.add_argument("--extra-refs", type=Path, nargs="*", default=[],
                   help="--physics training: generated references, restricted to each expert's cluster")
    c.add_argument("--steps", type=int, default=600, help="--physics training: control ticks per cluster")
    c.add_argument("--envs", type=int, default=192, help="--physics training: environments")
    c.add_argument("--estimator", default="learned", help="--physics training: the anchor's estimate as the "
                   "experts train (kinematic, learned or a velocity model's path)")
    t = sub.add_parser("train", help="regress the planar pelvis velocity from the recorded rollouts")
    t.add_argument("--data", type=Path, nargs="+", required=True, help="collect files to train on")
    t.add_argument("--val", type=Path, nargs="+", required=True, help="collect files to choose the checkpoint on")
    t.add_argument("--out", type=Path, default=Path(DEPLOYED_VELOCITY_ESTIMATOR))
    t.add_argument("--history", type=int, default=8, help="control ticks per input window")
    t.add_argument("--hidden", type=int, nargs="+", default=[256, 128])
    t.add_argument("--epochs", type=int, default=40)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--weight-decay", type=float, default=1e-4)
    t.add_argument("--threads", type=int, default=1)
    e = sub.add_parser("evaluate", help="open-loop path of the learned and the kinematic estimate")
    e.add_argument("--model", type=Path, default=Path(DEPLOYED_VELOCITY_ESTIMATOR))
    e.add_argument("--data", type=Path, nargs="+", required=True)
    e.add_argument("--out", type=Path, default=None, help="every rollout's figures (JSON)")
    e.add_argument("--plot", type=Path, default=None, help="a PNG of the longest rollouts' paths")
    a = ap.parse_args(argv)
    import torch

    if a.cmd == "collect" and a.physics == "training":
        if any("=" not in e for e in a.expert):
            print(f"[velocity_estimator] --expert takes CLUSTER=POLICY, not {a.expert}", file=sys.stderr)
            return 2
        experts = dict(e.split("=", 1) for e in a.expert)
        if not experts or any(not Path(p).is_file() for p in experts.values()):
            print("[velocity_estimator] --physics training needs --expert CLUSTER=POLICY with existing policies",
                  file=sys.stderr)
            return 2
        split = None if a.split in ("", "none") else a.split
        collect_training(experts, a.refs, split, a.extra_refs, a.steps, a.out, a.envs, a.seed, a.estimator)
    elif a.cmd == "collect":
        from training.tracker.evaluate import select_references

        files = select_references(a.refs, a.split, a.contents, a.max_refs)
        if not files:
            print("[velocity_estimator] no references", file=sys.stderr)
            return 2
        collect(a.policy, files, a.rollouts, a.out, a.workers, a.seed, tuple(a.clusters))
    elif a.cmd == "train":
        torch.set_num_threads(a.threads)
        for p in (*a.data, *a.val):
            if not p.is_file():
                print(f"[velocity_estimator] {p} not found (make it with the collect command)", file=sys.stderr)
                return 2
        train(a.data, a.val, a.out, a.history, tuple(a.hidden), a.epochs, a.lr, a.weight_decay)
    else:
        torch.set_num_threads(1)
        out = evaluate(a.model, a.data)
        print(table(out["summary"]))
        if a.plot:
            plot_paths(out, a.plot)
            print(f"[velocity_estimator] paths -> {a.plot}")
        if a.out:
            a.out.parent.mkdir(parents=True, exist_ok=True)
            a.out.write_text(json.dumps({k: v for k, v in out.items() if k != "paths"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
