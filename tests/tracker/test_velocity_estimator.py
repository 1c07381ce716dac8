"""The state estimate's learned slip correction (tracker_node.estimator.VelocityModel,
training.tracker.velocity_estimator)."""
from __future__ import annotations

import numpy as np
import pytest

from g1_robot import CONTROL_PERIOD_S
from styleg1_common.geometry import yaw_from_wxyz
from styleg1_common.paths import deployed_velocity_estimator
from tracker_node.estimator import (VELOCITY_FEATURES, FootKinematics, LegOdometry, VelocityModel, feature_windows,
                                    heading_rotate)

# held-out walks of the test split (models/eval/split.json), none seen by the velocity model or the policy
HELD_OUT_WALKS = ("dataset-2_walk_active_006", "dataset-2_walk_elderly_002", "dataset-2_walk-turn-left_active_001")


@pytest.fixture(scope="module")
def held_out_walks(shared_data):
    import json
    from pathlib import Path

    from retarget_node.core import retarget
    from retarget_node.human_input import load_bvh_rep103

    test_split = json.loads(Path("models/eval/split.json").read_text())["splits"]["test"]
    refs = []
    for key in HELD_OUT_WALKS:
        assert key in test_split
        bvh = next((shared_data / "bandai_namco_motion" / "dataset").rglob(f"{key}.bvh"))
        refs.append(retarget(*load_bvh_rep103(bvh), reference_id=key).checked())
    return refs


def _sensed_rollout(ref, seed=0, randomize=True):
    from g1_sim_bridge.randomization import RandomizationRanges
    from g1_sim_bridge.sim import G1Sim, SimConfig
    from tracker_node.controller import TrackingController
    from tracker_node.offline import RolloutConfig, run_rollout
    from styleg1_common.paths import deployed_tracker_policy

    sim = G1Sim(SimConfig(), RandomizationRanges())
    ctl = TrackingController.from_checkpoint(deployed_tracker_policy(), "kinematic")
    r = run_rollout(sim, ctl, ref, seed, RolloutConfig(pose="truth", randomize=randomize), sensed=True)
    return {"reference": ref.reference_id, "cluster": "walk", "success": r["success"], **r["sensed"]}


def test_the_running_estimate_feeds_the_model_what_it_was_trained_on(held_out_walks):
    """On a simulated walk, the estimator's per-tick velocity (its rolling window of features) equals the model
    applied to the training path's windows of the same ticks (`rollout_features` + `feature_windows`), so the
    deployed estimator sees the inputs it was fitted to; and it refuses an update without the model's inputs."""
    from training.tracker.velocity_estimator import replay, rollout_features

    import torch

    from tracker_node.estimator import velocity_net

    vm = VelocityModel.from_checkpoint(deployed_velocity_estimator())
    r = _sensed_rollout(held_out_walks[0])
    f, xy_kin, _ = rollout_features(r)
    assert f.shape == (len(r["time"]), VELOCITY_FEATURES)
    v_batch = vm(feature_windows(f, vm.history))
    # the estimator's numpy forward pass is the trained torch network's
    ck = torch.load(deployed_velocity_estimator(), weights_only=True)
    net = velocity_net(ck["history"] * VELOCITY_FEATURES, tuple(ck["hidden"]))
    net.load_state_dict(ck["state_dict"])
    x = (feature_windows(f, vm.history).reshape(len(f), -1).astype(np.float32) - vm.mean) / vm.std
    with torch.no_grad():
        assert np.allclose(v_batch, net(torch.from_numpy(x)).numpy(), atol=1e-4)
    xy, f_running = replay(r, vm)  # the running estimator, tick by tick
    assert np.allclose(f_running, f)
    odo = LegOdometry(1, control_dt=CONTROL_PERIOD_S, velocity=vm)
    odo.reset([0], r["root_pos"][:1], [float(yaw_from_wxyz(r["root_quat_wxyz"][0]))])
    feet = FootKinematics().points_in_base(r["q"][:1])
    odo.update(feet, r["quat_wxyz"][:1], acc=r["acc"][:1], gyro=r["gyro"][:1], q=r["q"][:1], dq=r["dq"][:1])
    # the batch path: heading-frame velocity -> world (the IMU's yaw, then the estimate's yaw offset) -> integrated
    imu_yaw = yaw_from_wxyz(r["quat_wxyz"])
    v_w = heading_rotate(v_batch, imu_yaw)
    v_w = heading_rotate(v_w, np.full(len(v_w), odo.yaw_offset[0]))
    v_w[0] = 0.0  # the first tick sets the estimate's frame and does not move it
    want = r["root_pos"][0, :2] + np.cumsum(v_w * CONTROL_PERIOD_S, 0)
    assert np.allclose(xy, want, atol=1e-5)
    assert not np.allclose(xy, xy_kin, atol=1e-2)  # and it is not the kinematic estimate
    with pytest.raises(ValueError, match="needs acc, gyro, q and dq"):
        odo.update(feet, r["quat_wxyz"][:1], acc=r["acc"][:1])


def test_the_learned_estimate_follows_held_out_walks_better_than_leg_odometry(held_out_walks):
    """Three held-out walks (retargeted here, the bridge's randomisation and pushes), steered by the true pose: the
    kinematic leg odometry loses the slip of the stance foot (it covers under 0.93 of the true displacement), the
    learned estimate covers 0.93-1.07 of it and ends at most half as far from the true pelvis per metre."""
    from training.tracker.velocity_estimator import evaluate_rollouts

    rollouts = [_sensed_rollout(ref, seed=3) for ref in held_out_walks]
    s = evaluate_rollouts(deployed_velocity_estimator(), rollouts)["summary"]["all"]
    print("\n", s)
    assert s["rollouts"] == len(HELD_OUT_WALKS)
    kin, learned = s["kinematic"], s["learned"]
    assert kin["scale_median"] < 0.93
    assert 0.93 <= learned["scale_median"] <= 1.07
    assert learned["end_error_per_m_median"] <= 0.5 * kin["end_error_per_m_median"]
    assert learned["heading_deg_median"] <= 5.0


def test_collect_train_evaluate_learns_from_scratch(tmp_path, held_out_walks):
    """The three steps end to end on three walks with a tiny run: the data hold the ticks, the trained model's best
    validation error is at least 10 % below its first epoch's (measured: 0.115 -> 0.090), and it loads and
    evaluates."""
    from styleg1_common.paths import deployed_tracker_policy
    from training.tracker import velocity_estimator as ve

    refs = tmp_path / "refs"
    refs.mkdir()
    for ref in held_out_walks:
        ref.save(refs / f"{ref.reference_id}.npz")

    for name, files in (("train", sorted(refs.glob("*.npz"))[:2]), ("val", sorted(refs.glob("*.npz"))[2:])):
        n = ve.collect(deployed_tracker_policy(), files, 1, tmp_path / f"{name}.npz")
        assert n == len(files)
    data = ve.load_rollouts(tmp_path / "train.npz")
    assert len(data) == 2 and all(len(r["time"]) == len(r["q"]) > 100 for r in data)
    # batches of 64 of the ~520 ticks: ~50 updates in all (at the default 512, one or two per epoch left the
    # validation error where the first epoch put it, to the last digit, on one machine of two)
    meta = ve.train(tmp_path / "train.npz", tmp_path / "val.npz", tmp_path / "v.pt", history=4, hidden=(32,),
                    epochs=6, batch=64)
    print([round(c["val_mse"], 4) for c in meta["curve"]])
    assert meta["best_val_mse"] < 0.9 * meta["curve"][0]["val_mse"]
    vm = VelocityModel.from_checkpoint(tmp_path / "v.pt")
    assert vm.history == 4
    out = ve.evaluate(tmp_path / "v.pt", tmp_path / "val.npz")
    assert out["summary"]["all"]["rollouts"] == 1
    with pytest.raises(FileNotFoundError, match="velocity model"):
        VelocityModel.from_checkpoint(tmp_path / "missing.pt")


def test_training_physics_collection_records_what_the_env_estimate_was_fed(tmp_path, held_out_walks):
    """``collect --physics training``: the training environment's episodes as the estimate saw them. Replaying a
    recorded episode through the running estimator from its true start pose ends where the environment's own
    estimate ended (the recorder holds exactly what the estimate was fed), and the collection writes
    ``collect``'s format, cluster-labelled."""
    from pathlib import Path

    import torch

    from tracker_node.controller import load_velocity_estimator
    from tracker_node.policy import load_policy
    from tracker_node.reference import ReferenceBank
    from training.tracker import velocity_estimator as ve
    from training.tracker.env import EnvConfig, TrackingEnv

    ve_policy = Path("models/tracker/anchor_experts/walk/policy.pt")
    policy, _ = load_policy(ve_policy)
    env = TrackingEnv(ReferenceBank(list(held_out_walks)), EnvConfig(num_envs=3, nthread=1, policy=policy.cfg,
                                                                     estimator="learned", seed=5))
    rec = ve.EpisodeRecorder(env, ["walk"] * len(held_out_walks), min_ticks=1)
    env.recorder = rec
    env.reset(np.arange(env.n))  # fresh episodes, recorded from their first tick
    obs = env.observe()
    for _ in range(40):
        with torch.no_grad():
            obs, *_ = env.step(policy.dist(torch.as_tensor(obs)).mean.numpy())
    final = env.odometry.xy.copy()
    rec.end(np.arange(env.n))
    last = rec.rows[-env.n:]  # the episodes running at the end, in environment order
    vm = load_velocity_estimator("learned")
    for i, r in enumerate(last):
        assert r["cluster"] == "walk" and len(r["time"]) == len(r["q"]) >= 1
        xy, _ = ve.replay(r, vm)
        assert np.allclose(xy[-1], final[i], atol=1e-6)
    moved = [np.linalg.norm(r["root_pos"][-1, :2] - r["root_pos"][0, :2]) for r in last]
    assert max(moved) > 0.2  # the walks travel: the check is not of robots standing still

    refs = tmp_path / "refs"
    refs.mkdir()
    for ref in held_out_walks:
        ref.save(refs / f"{ref.reference_id}.npz")
    n = ve.collect_training({"walk": ve_policy}, [refs], None, [], steps=30, out=tmp_path / "t.npz", envs=4)
    data = ve.load_rollouts(tmp_path / "t.npz")
    assert len(data) == n >= 4 and all(r["cluster"] == "walk" for r in data)
    with pytest.raises(SystemExit, match="not a content cluster"):
        ve.collect_training({"straight": ve_policy}, [refs], None, [], steps=1, out=tmp_path / "x.npz", envs=2)


def test_the_online_refit_brings_a_biased_estimate_back_to_the_gait(tmp_path, held_out_walks):
    """``train --refit-estimator``: a velocity model that reads the walk expert's gait 30 % short in the training env
    (its output layer scaled by 0.7) is re-fitted on the env's own ticks to within 10 % on the newest ticks, which the
    fit did not see, and the env's estimate then runs the re-fitted weights; the saved model loads as the
    estimator."""
    from pathlib import Path

    import torch

    from tracker_node.controller import load_velocity_estimator
    from tracker_node.policy import load_policy
    from tracker_node.reference import ReferenceBank
    from training.tracker import velocity_estimator as ve
    from training.tracker.env import EnvConfig, TrackingEnv, drive

    ck = torch.load("models/tracker/velocity_estimator/velocity_training_physics.pt", weights_only=True)
    ck["state_dict"] = {k: v * 0.7 if k.startswith("4.") else v for k, v in ck["state_dict"].items()}
    biased = tmp_path / "biased.pt"
    torch.save(ck, biased)
    policy, _ = load_policy(Path("models/tracker/anchor_experts/walk/policy.pt"))
    env = TrackingEnv(ReferenceBank(list(held_out_walks)), EnvConfig(num_envs=8, nthread=1, policy=policy.cfg,
                                                                     estimator=str(biased), seed=3))
    refit = ve.OnlineRefit(biased, capacity=5000, share=1.0, steps=300, batch=128, lr=1e-3, holdout=0.2)
    env.refit = refit
    for _ in drive(env, policy, 250):
        pass
    assert refit.added == 250 * env.n  # one row per robot per control tick (the resets' first updates are not)
    r = refit.fit()
    print(f"\nheld-out scale {r['scale_before']:.3f} -> {r['scale_after']:.3f}")
    assert r["scale_before"] < 0.8 and abs(r["scale_after"] - 1.0) < 0.1, r
    assert r["heldout_mse_after"] < r["heldout_mse_before"]
    env.odometry.velocity = refit.model()
    x = np.random.default_rng(0).normal(size=(4, ck["history"], ck["features"]))
    with torch.no_grad():
        net_out = refit.net((torch.as_tensor(x.reshape(4, -1), dtype=torch.float32) - refit.mean) / refit.std)
    assert np.allclose(env.odometry.velocity(x), net_out.numpy(), atol=1e-4)
    refit.save(tmp_path / "estimator.pt", iteration=1)
    again = load_velocity_estimator(tmp_path / "estimator.pt")
    assert np.allclose(again(x), env.odometry.velocity(x), atol=1e-6) and again.meta["refit"]["fits"] == [r]
