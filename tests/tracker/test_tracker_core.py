"""Tracker core: reference sampling and preview, observation layout, checkpoint contract, env and PPO."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from g1_robot import NUM_JOINTS
from training.tracker.env import EnvConfig, TrackingEnv
from training.tracker.rewards import RewardWeights
from training.tracker.synthetic import synthetic_reference
from training.tracker.train import train
from tracker_node.policy import (
    ContractError, PolicyConfig, ProprioHistory, TrackerPolicy, assemble, load_policy, save_policy,
)
from g1_robot.reference import G1Reference
from styleg1_common.geometry import gravity_in_base_wxyz as gravity_in_base
from tracker_node.reference import PREVIEW_FEATURES, ReferenceBank


@pytest.fixture(scope="module")
def ref() -> G1Reference:
    return synthetic_reference(3.0)


def test_reference_interpolation_and_preview(ref):
    bank = ReferenceBank([ref, synthetic_reference(2.0, amplitude=0.1)])
    idx = np.array([0, 0, 1])
    t = np.array([0.0, 1.0 / 30 * 2.5, 10.0])  # a frame, between frames, past the end
    q = bank.sample("q", idx, t)
    assert np.allclose(q[0], ref.joint_positions[0])
    assert np.allclose(q[1], 0.5 * (ref.joint_positions[2] + ref.joint_positions[3]))
    assert np.allclose(q[2], bank.refs[1].joint_positions[-1])  # holds the last pose
    assert np.allclose(bank.sample("dq", idx, t)[2], 0.0)        # and stands still
    pv = bank.preview(idx, t)
    assert pv.shape == (3, 10, PREVIEW_FEATURES)
    assert np.allclose(pv[0, -1, 7:], bank.sample("q", np.array([0]), np.array([1.0]))[0])
    assert np.allclose(pv[0, :, 0], bank.sample("root_pos", np.zeros(10, int), np.linspace(0.1, 1.0, 10))[:, 2])


def test_bad_references_are_refused(ref):
    from dataclasses import replace

    q = ref.joint_positions.copy()
    q[3, 4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        replace(ref, joint_positions=q).checked()
    with pytest.raises(ValueError, match="frames"):
        replace(ref, root_position=ref.root_position[:5]).checked()
    with pytest.raises(ValueError, match="share one frame rate"):
        ReferenceBank([ref, synthetic_reference(1.0, fps=20.0)])


def test_gravity_in_base_frame():
    up = np.array([[1.0, 0, 0, 0]])
    assert np.allclose(gravity_in_base(up), [[0, 0, -1]])
    # pitched forward 90 deg about y: gravity points along the body's +x
    q = np.array([[np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0]])
    assert np.allclose(gravity_in_base(q), [[1, 0, 0]], atol=1e-9)


def test_policy_layout_and_contract(tmp_path, ref):
    cfg = PolicyConfig()
    pol = TrackerPolicy(cfg)
    hist = ProprioHistory(4, cfg.history)
    obs = assemble(hist, ReferenceBank([ref]).preview(np.zeros(4, int), np.zeros(4)), cfg)
    assert obs.shape == (4, cfg.obs_dim)
    assert pol.act(obs).shape == (4, NUM_JOINTS)
    path = tmp_path / "policy.pt"
    save_policy(path, pol)
    loaded, contract = load_policy(path)
    assert np.allclose(loaded.act(obs), pol.act(obs))
    assert contract.action_scale == cfg.action_scale
    blob = torch.load(path, weights_only=True)
    blob["contract"]["joint_names"] = list(reversed(blob["contract"]["joint_names"]))
    torch.save(blob, tmp_path / "swapped.pt")
    with pytest.raises(ContractError, match="joint order"):
        load_policy(tmp_path / "swapped.pt")
    blob["contract"]["joint_names"] = list(reversed(blob["contract"]["joint_names"]))
    blob["contract"]["kp"] = [k * 2 for k in blob["contract"]["kp"]]
    torch.save(blob, tmp_path / "gains.pt")
    with pytest.raises(ContractError, match="gains"):
        load_policy(tmp_path / "gains.pt")
    # a policy trained at another control period would act at the wrong rate: refused at load
    blob["contract"]["kp"] = [k / 2 for k in blob["contract"]["kp"]]
    blob["contract"]["control_dt"] = 0.01
    torch.save(blob, tmp_path / "period.pt")
    with pytest.raises(ContractError, match="control period of 10 ms"):
        load_policy(tmp_path / "period.pt")


def test_each_reward_term_pays_one_for_perfect_tracking_and_less_for_its_own_error():
    from dataclasses import replace

    from training.tracker.rewards import ERRORS, TrackingSample, reward

    n, z = 4, lambda *s: np.zeros((4, *s))  # noqa: E731
    perfect = TrackingSample(q=z(29), q_ref=z(29), dq=z(29), dq_ref=z(29), root_z=z(), root_z_ref=z(),
                             roll_pitch=z(2), roll_pitch_ref=z(2), nu=z(4), nu_ref=z(4), ee_rel=z(4, 3),
                             ee_ref_rel=z(4, 3), foot_v=z(2, 2), stance=np.ones((n, 2), bool), limit_excess=z(29),
                             action=z(29), prev_action=z(29), anchor_xy=z(2), anchor_xy_ref=z(2), yaw=z(),
                             yaw_ref=z())
    alive = np.zeros(n, bool)
    weights = RewardWeights.anchored()
    assert abs(sum(t.weight for _, t in weights.items()) - 1.0) < 1e-9
    total, terms = reward(perfect, alive, weights)
    assert np.allclose(total, 1.0) and all(v == 1.0 for v in terms.values())
    # the paper's table has no anchor terms: they are not computed there
    assert "anchor_pos" not in reward(perfect, alive)[1]
    off = {"joint_pos": dict(q=z(29) + 0.1), "joint_vel": dict(dq=z(29) + 1.0), "root_pose": dict(root_z=z() + 0.05),
           "root_vel": dict(nu=z(4) + 0.3), "end_effector": dict(ee_rel=z(4, 3) + 0.05),
           "slip": dict(foot_v=z(2, 2) + 0.1), "joint_limit": dict(limit_excess=z(29) + 0.05),
           "action_rate": dict(action=z(29) + 0.5), "anchor_pos": dict(anchor_xy=z(2) + 0.3),
           # a heading error is wrapped: 2 pi off is no error, pi + 0.1 off is as far as pi - 0.1
           "anchor_heading": dict(yaw=z() + 0.4)}
    assert set(off) == set(ERRORS)
    wrap = reward(replace(perfect, yaw=z() + 2 * np.pi), alive, weights)[1]["anchor_heading"]
    assert abs(wrap - 1.0) < 1e-9
    a1 = reward(replace(perfect, yaw=z() + np.pi + 0.1), alive, weights)[1]["anchor_heading"]
    a2 = reward(replace(perfect, yaw=z() + np.pi - 0.1), alive, weights)[1]["anchor_heading"]
    assert abs(a1 - a2) < 1e-9
    for name, change in off.items():
        _, t = reward(replace(perfect, **change), alive, weights)
        assert t[name] < 1.0 and all(v == 1.0 for k, v in t.items() if k != name), (name, t)
    assert reward(perfect, np.ones(n, bool))[1]["alive"] == 0.0
    # a sharper anchor kernel (train --anchor-scales): 0.3 m off is exp(-25 * 0.09) instead of exp(-4 * 0.09)
    sharp = RewardWeights.anchored(0.2, 0.08, pos_scale=25.0)
    t4 = reward(replace(perfect, anchor_xy=z(2) + [0.3, 0.0]), alive, weights)[1]["anchor_pos"]
    t25 = reward(replace(perfect, anchor_xy=z(2) + [0.3, 0.0]), alive, sharp)[1]["anchor_pos"]
    assert np.allclose(t4, np.exp(-4 * 0.09)) and np.allclose(t25, np.exp(-25 * 0.09))
    assert sharp.anchor_heading.scale == weights.anchor_heading.scale and sharp.anchor_pos.weight == 0.2


def test_env_rewards_follow_the_paper_table(ref):
    assert abs(sum(t.weight for _, t in RewardWeights().items()) - 1.0) < 1e-9
    env = TrackingEnv(ReferenceBank([ref]), EnvConfig(num_envs=8, randomize=False, push_velocity=0.0))
    obs, rew, done, trunc, info = env.step(np.zeros((8, NUM_JOINTS)))
    assert obs.shape == (8, env.pcfg.obs_dim) and np.isfinite(obs).all()
    assert ((rew > 0) & (rew <= 1.0)).all()
    # with zero residual the PD tracks the reference closely: the tracking kernels are near 1
    for _ in range(20):
        obs, rew, done, trunc, info = env.step(np.zeros((8, NUM_JOINTS)))
    assert info["terms"]["joint_pos"] > 0.8 and info["terms"]["alive"] == 1.0
    # a large wrong action is punished
    _, rew_bad, _, _, info_bad = env.step(np.full((8, NUM_JOINTS), 3.0))
    assert rew_bad.mean() < rew.mean()


def test_training_runs_resumes_and_writes_curves(tmp_path, ref):
    out = tmp_path / "run"
    train([ref], out, iters=2, num_envs=16, save_every=1, log=lambda *_: None)
    rows = (out / "curves.csv").read_text().strip().splitlines()
    assert len(rows) == 3
    last = train([ref], out, iters=1, num_envs=16, save_every=1, log=lambda *_: None)
    assert last["iteration"] == 3
    assert len((out / "curves.csv").read_text().strip().splitlines()) == 4
    assert (out / "curves.png").is_file()
    policy, contract = load_policy(out / "policy.pt")
    assert contract.extra["iteration"] == 3
    assert json.loads((out / "config.json").read_text())["references"] == [ref.reference_id]


def test_warm_start_copies_the_weights_and_counts_from_zero(tmp_path, ref):
    src = tmp_path / "src"
    train([ref], src, iters=1, num_envs=8, save_every=1, log=lambda *_: None)
    a, _ = load_policy(src / "policy.pt")
    dst = tmp_path / "dst"
    logs: list[str] = []
    last = train([ref], dst, iters=1, num_envs=8, save_every=1, log=logs.append, init=src / "checkpoint.pt")
    assert last["iteration"] == 1 and any("warm start" in m for m in logs)
    assert json.loads((dst / "config.json").read_text())["init"] == str(src / "checkpoint.pt")
    b, _ = load_policy(dst / "policy.pt")
    # one PPO iteration moves the weights a little; a fresh policy would be far from the source's
    fresh = TrackerPolicy(a.cfg)
    da = sum((x - y).abs().sum() for x, y in zip(a.actor.parameters(), b.actor.parameters()))
    df = sum((x - y).abs().sum() for x, y in zip(a.actor.parameters(), fresh.actor.parameters()))
    assert da < 0.1 * df


def test_dagger_distils_experts_into_a_student_and_resumes(tmp_path, ref):
    from training.tracker.clusters import assign_cluster
    from training.tracker.distill import distill, load_experts

    cluster = assign_cluster(ref)
    expert = TrackerPolicy(PolicyConfig())
    with torch.no_grad():  # an expert with a distinct, non-zero action: the student must learn to copy it
        expert.mu.bias.fill_(0.3)
    save_policy(tmp_path / "experts" / cluster / "policy.pt", expert)
    experts = load_experts(tmp_path / "experts")
    out = tmp_path / "cd"
    first = distill([ref], experts, out, iters=3, num_envs=8, steps=8, batch=64, updates=20, lr=3e-3,
                    buffer=512, save_every=1, log=lambda *_: None)
    last = distill([ref], experts, out, iters=3, num_envs=8, steps=8, batch=64, updates=20, lr=3e-3,
                   buffer=512, save_every=1, log=lambda *_: None)
    assert last["iteration"] == 6 and last["samples"] == 6 * 8 * 8
    assert last["loss"] < 0.5 * first["loss"]  # it learns the experts' actions
    student, contract = load_policy(out / "policy.pt")
    assert contract.extra["distilled_from"] == [cluster]
    assert len((out / "curves.csv").read_text().strip().splitlines()) == 7
    with pytest.raises(FileNotFoundError):
        load_experts(tmp_path / "nothing")
    # a folder of content-cluster experts beside a stray one ("run_path", a stage's output) is refused: the stray
    # name would switch the student to the walking-only motion clusters
    mixed = tmp_path / "mixed"
    for name in ("walk", "run_path"):
        save_policy(mixed / name / "policy.pt", expert)
    with pytest.raises(ValueError, match="--expert"):
        load_experts(mixed)
    assert set(load_experts(None, [f"walk={mixed / 'walk' / 'policy.pt'}", f"run={mixed / 'run_path' / 'policy.pt'}"])) \
        == {"walk", "run"}


def test_dagger_student_observes_the_anchor_when_an_expert_does(tmp_path, ref):
    """Anchor experts for the travelling clusters, one without the anchor for another: the student gets the anchor
    layout, the anchor-less expert reads the student's observation without the anchor block (its own layout)."""
    from training.tracker.clusters import assign_cluster
    from training.tracker.distill import distill, load_experts, student_config

    cluster = assign_cluster(ref)
    anchor_expert = TrackerPolicy(PolicyConfig(anchor=True))
    with torch.no_grad():
        anchor_expert.mu.bias.fill_(0.3)
    save_policy(tmp_path / "experts" / cluster / "policy.pt", anchor_expert)
    plain = TrackerPolicy(PolicyConfig())
    save_policy(tmp_path / "plain" / "policy.pt", plain)
    experts = load_experts(tmp_path / "experts", [f"other={tmp_path / 'plain' / 'policy.pt'}"])
    assert sorted(experts) == sorted([cluster, "other"])
    cfg = student_config(experts)
    assert cfg.anchor and cfg.obs_dim == PolicyConfig().obs_dim + cfg.anchor_dim
    # the anchor block is the layout's last part: the plain expert's observation is the anchored one's prefix
    bank = ReferenceBank([ref])
    hist = ProprioHistory(2, cfg.history)
    idx, t = np.zeros(2, dtype=np.int64), np.array([0.5, 1.0])
    prev = bank.preview(idx, t)
    anchored = assemble(hist, prev, cfg, bank.anchor(idx, t, np.zeros((2, 2)), np.zeros(2)))
    np.testing.assert_array_equal(anchored[:, :PolicyConfig().obs_dim], assemble(hist, prev, PolicyConfig()))
    out = tmp_path / "cd"
    last = distill([ref], experts, out, iters=2, num_envs=8, steps=8, batch=64, updates=20, lr=3e-3,
                   buffer=512, save_every=1, init=tmp_path / "plain" / "policy.pt", log=lambda *_: None)
    assert last["iteration"] == 2
    student, _ = load_policy(out / "policy.pt")
    assert student.cfg.anchor and json.loads((out / "config.json").read_text())["anchor"] is True
    with pytest.raises(ValueError, match="expected <cluster>=<path"):
        load_experts(None, ["walk"])
    with pytest.raises(ValueError, match="layout differs"):
        student_config({"a": anchor_expert, "b": TrackerPolicy(PolicyConfig(history=2))})


def test_expert_folder_evaluation_selects_the_expert_of_the_cluster(tmp_path, ref):
    import training.tracker.evaluate as TE
    from training.tracker.clusters import assign_cluster

    for c in ("straight", "upper_body"):
        save_policy(tmp_path / "experts" / c / "policy.pt", TrackerPolicy(PolicyConfig()))
    TE._init_worker(str(tmp_path / "experts"))
    assert sorted(TE._WORKER["experts"]) == ["straight", "upper_body"]
    want = assign_cluster(ref)
    got = TE.controller_for(ref)
    expected = want if want in TE._WORKER["experts"] else TE._FALLBACK[want]
    assert got is TE._WORKER["experts"][expected]
    TE._WORKER.pop("experts")


def test_offline_evaluation_runs_the_node_controller_at_1khz(tmp_path, ref):
    from training.tracker.evaluate import _init_worker, rollout

    path = tmp_path / "synthetic.npz"
    np.savez(path, fps=np.asarray(ref.fps), root_position=ref.root_position, root_orientation=ref.root_orientation,
             joint_positions=ref.joint_positions, joint_velocities=ref.joint_velocities,
             root_linear_velocity_b=ref.root_linear_velocity_b, root_angular_velocity_b=ref.root_angular_velocity_b,
             foot_contacts=ref.foot_contacts, end_effector_positions=ref.end_effector_positions)
    _init_worker(None)  # PD playback
    from training.tracker.evaluate import EvalConfig

    calm = rollout(str(path), seed=1, cfg=EvalConfig(push_velocity=0.0, randomize=False))
    assert calm["success"] and calm["reason"] == "completed" and calm["tracking_error"] < 0.02
    shoved = rollout(str(path), seed=1, cfg=EvalConfig(push_velocity=3.0, push_interval_s=(0.2, 0.3)))
    assert not shoved["success"] and shoved["reason"] == "fall"


def test_content_clusters_from_root_path_and_arm_energy(ref):
    from dataclasses import replace as dc_replace

    from training.tracker.clusters import assign_cluster, cluster_features

    T = ref.num_frames
    t = np.arange(T) / ref.fps
    walk = dc_replace(ref, root_position=np.stack([0.8 * t, 0 * t, ref.root_position[:, 2]], -1),
                      joint_velocities=np.zeros_like(ref.joint_velocities))
    walk.joint_velocities[:, :12] = 1.0  # legs working, arms still
    assert assign_cluster(walk) == "straight"
    yaw = np.linspace(0, np.pi / 2, T)  # a 90 degree turn while walking
    turn = dc_replace(walk, root_orientation=np.stack([0 * yaw, 0 * yaw, np.sin(yaw / 2), np.cos(yaw / 2)], -1))
    assert assign_cluster(turn) == "turning"
    yaw = np.linspace(0, 2.2 * np.pi, T)
    circle = dc_replace(walk, root_orientation=np.stack([0 * yaw, 0 * yaw, np.sin(yaw / 2), np.cos(yaw / 2)], -1))
    assert assign_cluster(circle) == "circle"
    wave = dc_replace(walk, joint_velocities=np.zeros_like(walk.joint_velocities))
    wave.joint_velocities[:, 15:] = 2.0  # arms only
    assert assign_cluster(wave) == "upper_body"
    assert cluster_features(wave)["arm_energy_share"] == pytest.approx(1.0)


def test_clusters_over_every_content_by_label_then_by_motion(ref):
    """Content clusters (walk / run / gesture) come from the data's labels; an unlabelled reference is placed by
    its motion; the expert set decides which scheme evaluation and DAgger use."""
    from dataclasses import replace as dc_replace

    from training.tracker.clusters import CONTENT_CLUSTERS, cluster_for_experts, content_cluster, content_label
    from training.tracker.evaluate import content_table, per_content

    assert content_label("ref-dataset-1_raise-up-both-hands_angry_001") == "raise-up-both-hands"
    assert content_label("gen-dataset-2_walk-turn-left_active_002-proud-g0.5-1") == "walk-turn-left"
    assert content_label("synthetic-walk") == ""
    assert sum(len(v) for v in CONTENT_CLUSTERS.values()) == len({c for v in CONTENT_CLUSTERS.values() for c in v})
    T = ref.num_frames
    t = np.arange(T) / ref.fps
    legs = np.zeros_like(ref.joint_velocities)
    legs[:, :12] = 1.0
    moving = dc_replace(ref, root_position=np.stack([0.8 * t, 0 * t, ref.root_position[:, 2]], -1),
                        joint_velocities=legs)
    for rid, want in (("ref-dataset-2_dash_active_001", "run"), ("ref-dataset-1_bow_old_001", "gesture"),
                      ("ref-dataset-1_walk-back_proud_001", "walk")):
        assert content_cluster(dc_replace(moving, reference_id=rid)) == want, rid
    # no label: by the motion (0.8 m/s walk, 2.4 m/s run, in place)
    assert content_cluster(dc_replace(moving, reference_id="x")) == "walk"
    fast = dc_replace(moving, reference_id="x", root_position=np.stack([2.4 * t, 0 * t, ref.root_position[:, 2]], -1))
    assert content_cluster(fast) == "run"
    still = dc_replace(moving, reference_id="x", root_position=np.repeat(ref.root_position[:1], T, 0))
    assert content_cluster(still) == "gesture"
    bow = dc_replace(moving, reference_id="ref-dataset-1_bow_old_001")
    assert cluster_for_experts(bow, {"walk": 0, "gesture": 0, "run": 0}) == "gesture"
    assert cluster_for_experts(bow, {"straight": 0, "turning": 0}) == "straight"  # the walking-only experts
    # an expert for a cluster's generated references takes those, the cluster's own the recorded ones
    run = dc_replace(moving, reference_id="ref-dataset-2_run_active_001")
    gen_run = dc_replace(moving, reference_id="gen-dataset-2_run_active_001-proud-g1-0")
    gen_walk = dc_replace(moving, reference_id="gen-dataset-2_walk_active_001-proud-g1-0")
    split_run = {"walk": 0, "run": 0, "run:generated": 0, "gesture": 0}
    assert [cluster_for_experts(r, split_run) for r in (run, gen_run, gen_walk)] == ["run", "run:generated", "walk"]
    assert cluster_for_experts(gen_run, {"walk": 0, "run": 0}) == "run"
    from styleg1_common.path import path_following

    bow_path = path_following(np.zeros((2, 3)), np.array([[0, 0, 0], [0.1, 0, 0]]))  # in place: no path figures
    rows = [{"reference": "ref-dataset-1_bow_old_001", "success": s, "tracking_error": 0.02, "path": bow_path,
             "estimate_error_m": 0.1} for s in (True, False)]
    # a run 4 m straight ahead, the robot 3 m of it veering 10 degrees left, and 4.3 m straight
    a = np.radians(10.0)
    for end in ([3 * np.cos(a), 3 * np.sin(a), 0], [4.3, 0, 0]):
        rows.append({"reference": "ref-dataset-2_run_active_003", "success": True, "tracking_error": 0.04,
                     "path": path_following(np.array([[0, 0, 0], [4.0, 0, 0]]), np.array([[0, 0, 0], end])),
                     "estimate_error_m": 0.3})
    per = per_content(rows)
    bow = dict(per["bow"])
    assert bow.pop("path")["travelling"] == 0
    assert bow == {"cluster": "gesture", "rollouts": 2, "references": 1, "success_rate": 0.5,
                   "tracking_error": pytest.approx(0.02), "estimate_error_m_median": pytest.approx(0.1)}
    assert per["run"]["success_rate"] == 1.0
    run = per["run"]["path"]
    assert run["travelling"] == 2 and run["displacement_ratio_median"] == pytest.approx((0.75 + 1.075) / 2)
    assert run["within_10pct"] == 0.5 and run["heading_error_deg_median"] == pytest.approx(5.0)
    end_a = np.hypot(3 * np.cos(a) - 4, 3 * np.sin(a)) / 4
    assert run["end_point_error_per_m_median"] == pytest.approx((end_a + 0.075) / 2)
    assert content_table(per).splitlines()[2].startswith("| bow | gesture | 1 | 2 | 50.0 %")


def test_a_resumed_run_drops_the_curve_rows_it_runs_again(tmp_path):
    from training.tracker.train import truncate_curves

    csv = tmp_path / "curves.csv"
    csv.write_bytes(b"iteration,samples\r\n" + b"".join(f"{i},{100 * i}\r\n".encode() for i in range(1, 26)))
    assert truncate_curves(csv, 20) == 5
    assert csv.read_bytes().endswith(b"19,1900\r\n20,2000\r\n") and len(csv.read_text().splitlines()) == 21
    assert truncate_curves(csv, 20) == 0 and truncate_curves(tmp_path / "none.csv", 3) == 0


def test_generated_references_are_restricted_to_the_run_contents(tmp_path, ref):
    """An expert of one content cluster trains on that cluster's generated clips only (they have no split)."""
    from training.tracker.train import training_references

    real, gen = tmp_path / "real", tmp_path / "gen"
    real.mkdir(), gen.mkdir()
    for stem in ("dataset-2_run_active_001", "dataset-2_walk_active_001", "dataset-2_run_proud_002"):
        ref.save(real / f"{stem}.npz")
    for stem in ("gen-dataset-2_run_active_001-elderly-g1-0", "gen-dataset-2_walk_proud_003-active-g0.5-0",
                 "gen-dataset-2_bow_normal_001-proud-g1-0"):
        ref.save(gen / f"{stem}.npz")
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"splits": {"train": ["dataset-2_run_active_001", "dataset-2_walk_active_001"]}}))
    refs, skipped = training_references([real], [gen], split=f"{split}:train", contents=["run", "dash"])
    assert sorted(r.reference_id for r in refs) == [ref.reference_id] * 2 and not skipped
    loaded = [training_references([real], [gen], split=f"{split}:train", contents=c)[0] for c in (["run"], None)]
    assert [len(x) for x in loaded] == [2, 5]  # 1 + 1 run clips; unrestricted: 2 real of the split + 3 generated


def test_env_randomises_as_the_bridge_does(ref):
    """The training env draws from the bridge's own ranges: latency, joint friction, inertia, sensor noise."""
    from g1_sim_bridge.randomization import RandomizationRanges

    env = TrackingEnv(ReferenceBank([ref]), EnvConfig(num_envs=64, push_velocity=0.0))
    R = RandomizationRanges()
    assert env.cfg.ranges == R
    # latency 0-20 ms in whole 5 ms substeps, i.e. 0..4, and not all the same
    assert env.latency_steps.min() >= 0 and env.latency_steps.max() <= 4 and len(set(env.latency_steps)) >= 3
    jf = env.sim.dr_jfric[:, env.dadr]
    assert (jf >= R.joint_friction[0]).all() and (jf <= R.joint_friction[1]).all() and jf.std() > 0.05
    ratio = env.sim.dr_inertia[:, 1:] / env.sim.model.body_inertia[None, 1:]
    assert ratio.min() >= R.inertia_scale[0] - 1e-9 and ratio.max() <= R.inertia_scale[1] + 1e-9
    # sensing the same state twice gives different, noisy frames of the bridge's size
    a, b = env._proprio(), env._proprio()
    q_cols = slice(6, 6 + NUM_JOINTS)
    assert np.std(a[:, q_cols] - b[:, q_cols]) == pytest.approx(np.sqrt(2) * R.joint_pos_noise, rel=0.1)
    quiet = TrackingEnv(ReferenceBank([ref]), EnvConfig(num_envs=4, randomize=False, push_velocity=0.0))
    assert np.array_equal(quiet._proprio(), quiet._proprio()) and not quiet.latency_steps.any()


def test_batch_latency_holds_the_previous_targets():
    """A latency of k substeps keeps the old targets for k substeps; a full period's latency = old targets."""
    from g1_sim_bridge.batch import BatchConfig, G1Batch

    runs = []
    for lat in ([0, 0], [4, 2]):
        b = G1Batch(BatchConfig(nsim=2, nthread=1))
        b.reset()
        old = np.repeat(b.table.default_pose[None], 2, 0)
        new = old.copy()
        new[:, 3] += 0.3  # a knee
        b.step(old)
        b.step(new, np.array(lat))
        runs.append(b.qpos.copy())
    ref_b = G1Batch(BatchConfig(nsim=2, nthread=1))
    ref_b.reset()
    old = np.repeat(ref_b.table.default_pose[None], 2, 0)
    ref_b.step(old)
    ref_b.step(old)
    assert np.array_equal(runs[1][0], ref_b.qpos[0])        # 4 of 4 substeps late: the old targets throughout
    assert not np.array_equal(runs[1][1], runs[0][1])         # 2 of 4 late: between
    assert not np.array_equal(runs[1][1], ref_b.qpos[1])


def test_batch_latency_is_the_substep_loop_exactly():
    """A latency step of the batch is bit-identical to one MjData per simulation stepped substep by substep
    with the old targets for `latency` substeps, then the new ones."""
    import mujoco

    from g1_sim_bridge.batch import BatchConfig, G1Batch

    lat = np.array([0, 1, 2, 3, 4, 2, 0, 5])  # 5: more than a period, clipped to the 4 substeps
    b = G1Batch(BatchConfig(nsim=len(lat), nthread=2))
    b.reset()
    old = np.repeat(b.table.default_pose[None], len(lat), 0)
    new = old + np.linspace(0.0, 0.3, len(lat))[:, None]
    b.step(old)
    b.step(new, lat)
    m, a = b.model, b.idx.actuator_ids
    for i, late in enumerate(np.minimum(lat, b.substeps)):
        d = mujoco.MjData(m)  # the batch's reset and first period, then the late one (warm starts included)
        d.qpos[:] = b._standing_qpos
        d.ctrl[a] = old[i]
        mujoco.mj_forward(m, d)
        for _ in range(b.substeps):
            mujoco.mj_step(m, d)
        for k in range(b.substeps):
            if k == late:
                d.ctrl[a] = new[i]
            mujoco.mj_step(m, d)
        assert np.array_equal(d.qpos, b.qpos[i]), f"simulation {i} (latency {late}) differs"


def test_sparse_jacobian_is_the_same_physics():
    """The training model's sparse constraint Jacobian changes the linear algebra, not the dynamics."""
    from g1_robot.model import ModelConfig
    from g1_sim_bridge.batch import BatchConfig, G1Batch

    runs = []
    for jac in ("dense", "sparse"):
        b = G1Batch(BatchConfig(nsim=4, nthread=1, model=ModelConfig(timestep=0.005, foot="box",
                                                                    visual_meshes=False, jacobian=jac)))
        b.reset()
        targets = np.repeat(b.table.default_pose[None], 4, 0)
        targets[:, 3] += np.linspace(0.0, 0.4, 4)  # a knee bend per simulation: contacts change
        for _ in range(25):  # 0.5 s
            b.step(targets)
        runs.append(b.qpos.copy())
    assert np.abs(runs[0] - runs[1]).max() < 1e-9


def test_evaluation_conditions_remove_exactly_what_is_named():
    from g1_sim_bridge.randomization import RandomizationRanges
    from training.tracker.evaluate import EvalConfig, conditions

    cfg, sim_cfg, ranges = conditions()
    assert cfg == EvalConfig() and ranges == RandomizationRanges() and sim_cfg.model.timestep == 0.001
    cfg, _, ranges = conditions(["latency", "pushes"])
    assert cfg.push_velocity == 0.0 and cfg.randomize
    assert ranges.latency_s == (0.0, 0.0) and ranges.joint_friction == RandomizationRanges().joint_friction
    cfg, sim_cfg, _ = conditions(["randomization"], training_physics=True)
    assert not cfg.randomize and cfg.push_velocity > 0
    assert sim_cfg.model.timestep == 0.005 and sim_cfg.model.foot == "box"
    with pytest.raises(ValueError, match="unknown"):
        conditions(["gravity"])


def test_stylized_references_of_another_generator_are_made_again(tmp_path):
    """The manifest records which generator made the references; a changed checkpoint makes them stale."""
    from training.tracker.stylized_refs import generator_fingerprint, load_manifest, save_manifest

    gen = tmp_path / "generator"
    gen.mkdir()
    for name in ("vae.pt", "style_encoder.pt", "denoiser.pt"):
        (gen / name).write_bytes(name.encode())
    fp = generator_fingerprint(gen)
    out = tmp_path / "refs"
    out.mkdir()
    (out / "gen-a.npz").write_bytes(b"x")
    save_manifest(out, fp, gen, {"gen-a": {"guidance": 1.0}})
    assert load_manifest(out, fp) == {"gen-a": {"guidance": 1.0}} and (out / "gen-a.npz").is_file()
    (gen / "denoiser.pt").write_bytes(b"retrained")
    fp2 = generator_fingerprint(gen)
    assert fp2 != fp
    assert load_manifest(out, fp2) == {} and not (out / "gen-a.npz").exists()
    # the sampler is part of what the node serves: the same checkpoints through another sampler are another generator
    from training.generator.protocol import sampler_of

    assert generator_fingerprint(gen, sampler_of("content")) != generator_fingerprint(gen, sampler_of("content-unlocked"))


def test_stylized_references_are_served_as_the_node_serves(shared_data, tmp_path):
    """One generated reference end to end: the node's sampler (foot lock on) recorded in the manifest."""
    import json

    from training.tracker.stylized_refs import main

    out = tmp_path / "refs"
    assert main(["--split", "test", "--contents", "walk", "--max-clips", "1", "--guidance", "1.0", "--out", str(out),
                 "--data", str(shared_data)]) == 0
    blob = json.loads((out / "manifest.json").read_text())
    assert "foot_lock=True" in blob["sampler"] and "start=0.75" in blob["sampler"]
    assert len(blob["references"]) == 1 and len(list(out.glob("gen-*.npz"))) == 1
    ref = next(iter(blob["references"].values()))
    assert ref["guidance"] == 1.0 and ref["style"] != ref["content"].split("_")[2]


def test_the_stale_state_unit_follows_a_paced_lockstep_bridge_and_not_the_robot_clock():
    from tracker_node.latency import stale_after_s

    # realtime: the robot's clock, whatever the gaps were
    assert stale_after_s("realtime", 0.02, 3, [0.06] * 25) == pytest.approx(0.06)
    # lockstep at a third of the wall clock: a state every ~60 ms is the bridge's pace, stale only past 3x it
    paced = [0.0605, 0.0598, 0.061, 0.0602, 0.083, 0.0601, 0.0604]
    assert stale_after_s("lockstep", 0.02, 3, paced) == pytest.approx(3 * 0.0604)
    assert stale_after_s("lockstep", 0.02, 3, paced) > 0.083  # the slowest healthy gap is not stale
    # an unpaced lockstep bridge answers faster than the control period: the control period is the unit
    assert stale_after_s("lockstep", 0.02, 3, [0.005] * 25) == pytest.approx(0.06)
    # before 5 gaps are known: the longest seen, or 5 control periods
    assert stale_after_s("lockstep", 0.02, 3, []) == pytest.approx(0.3)
    assert stale_after_s("lockstep", 0.02, 3, [0.06, 0.15]) == pytest.approx(0.45)
