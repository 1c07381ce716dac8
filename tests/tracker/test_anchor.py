"""The path half of tracking: the robot's own pose estimate (leg odometry + IMU) and the anchor observation."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from g1_robot import CONTROL_PERIOD_S, robot_table
from styleg1_common.geometry import rot_z
from tracker_node.estimator import FootKinematics, LegOdometry
from tracker_node.policy import PolicyConfig, TrackerPolicy, grow_state_dict, init_new_norm_dims
from tracker_node.reference import ANCHOR_FEATURES, ANCHOR_INSTANTS, ReferenceBank
from training.tracker.synthetic import synthetic_reference


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def test_leg_odometry_follows_a_pelvis_over_a_planted_foot_in_any_heading():
    """A pelvis moving 1 cm per tick over a planted left foot (the right one 5 cm up, swinging): the estimate moves
    the pelvis' way by the pelvis' distance, whatever the IMU's yaw, and starts where it is told."""
    for yaw in (0.0, 1.2, -2.5):
        odo = LegOdometry(1, control_dt=CONTROL_PERIOD_S)
        odo.reset([0], np.array([[2.0, -1.0, 0.78]]), [0.3])
        R = rot_z(yaw)
        heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        left = np.array([[0.0, 0.12, 0.0], [0.18, 0.12, 0.0]])             # heel, toe on the floor
        right0 = np.array([[0.0, -0.12, 0.05], [0.18, -0.12, 0.05]])
        for k in range(101):
            pelvis = np.array([0.0, 0.0, 0.78]) + 0.01 * k * heading
            right = (R @ right0.T).T + 0.02 * k * heading  # the swing foot moves, it must not count
            soles_w = np.concatenate([(R @ left.T).T, right]) - pelvis
            soles_b = soles_w @ R  # into the pelvis frame (R^T p)
            odo.update(soles_b[None], _yaw_quat(yaw)[None], acc=np.array([[0.0, 0.0, 9.81]]))
        # the estimate's frame is the start pose's: the IMU yaw maps to heading 0.3
        want = rot_z(0.3 - yaw) @ (1.0 * heading)
        assert np.allclose(odo.xy[0], [2.0 + want[0], -1.0 + want[1]], atol=1e-3), (yaw, odo.xy)
        assert abs(odo.yaw[0] - 0.3) < 1e-9
        assert abs(odo.pos[0, 2] - 0.78) < 1e-6


def test_leg_odometry_keeps_its_velocity_through_a_flight_phase():
    """With no specific force (flying), the sole points' motion is not the pelvis': the last velocity is kept."""
    odo = LegOdometry(1, control_dt=CONTROL_PERIOD_S)
    odo.reset([0], np.zeros((1, 3)), [0.0])
    q = _yaw_quat(0.0)[None]
    soles = np.array([[[0.0, 0.1, -0.78], [0.2, 0.1, -0.78], [0.0, -0.1, -0.70], [0.2, -0.1, -0.70]]])
    v = 2.0  # m/s over the planted foot
    for k in range(20):
        odo.update(soles - [[[v * CONTROL_PERIOD_S * k, 0, 0]]], q, acc=np.array([[0.0, 0.0, 9.81]]))
    x0 = odo.xy[0, 0]
    for k in range(10):  # flying: the feet do not move relative to the pelvis, the IMU feels ~0 g
        odo.update(soles - [[[v * CONTROL_PERIOD_S * 19, 0, 0]]], q, acc=np.array([[0.0, 0.0, 0.3]]))
    assert odo.xy[0, 0] - x0 == pytest.approx(10 * v * CONTROL_PERIOD_S, rel=1e-6)
    # and without the accelerometer the same phase would look like standing still
    still = LegOdometry(1, control_dt=CONTROL_PERIOD_S)
    still.reset([0], np.zeros((1, 3)), [0.0])
    for k in range(10):
        still.update(soles, q)
    assert np.allclose(still.xy, 0.0)


def test_foot_kinematics_match_the_simulated_robot():
    """The sole points from the joints alone equal the simulated robot's own, expressed in its pelvis frame."""
    import mujoco

    from g1_sim_bridge.sim import G1Sim
    from tracker_node.estimator import sole_points

    sim = G1Sim()
    rng = np.random.default_rng(0)
    t = robot_table()
    q = t.clamp(t.default_pose + rng.normal(0, 0.2, t.default_pose.shape))
    quat = np.array([np.cos(0.4), 0.1, -0.05, np.sin(0.4)])
    quat /= np.linalg.norm(quat)
    sim.reset([1.0, 2.0, 0.9], quat, q)
    mujoco.mj_forward(sim.model, sim.data)
    d, feet = sim.data, sim.idx.foot_bodies
    world = sole_points(d.xpos[None, feet], d.xmat[None, feet].reshape(1, 2, 3, 3))[0] - d.xpos[sim.idx.root_body]
    R = d.xmat[sim.idx.root_body].reshape(3, 3)
    assert np.allclose(FootKinematics().points_in_base(q), world @ R, atol=1e-9)


def test_foot_kinematics_batched_equal_mujoco_per_robot():
    """The batched chain (every training environment at once) equals MuJoCo's forward kinematics robot by robot,
    far from the default pose too."""
    import mujoco

    from g1_sim_bridge.sim import G1Sim
    from tracker_node.estimator import sole_points

    sim = G1Sim()
    q = np.random.default_rng(1).normal(0.0, 0.6, (16, 29))
    d, feet, root = sim.data, sim.idx.foot_bodies, sim.idx.root_body
    expected = []
    for qi in q:
        d.qpos[:] = 0.0
        d.qpos[3] = 1.0
        d.qpos[sim.idx.qpos_adr] = qi
        mujoco.mj_kinematics(sim.model, d)
        expected.append(sole_points(d.xpos[None, feet], d.xmat[None, feet].reshape(1, 2, 3, 3))[0] - d.xpos[root])
    got = FootKinematics().points_in_base(q)
    assert got.shape == (16, 4, 3)
    assert np.allclose(got, np.array(expected), atol=1e-9)
    assert np.ptp(got[:, :, 2]) > 0.05  # the poses differ: the check is not one repeated pose


def test_the_anchor_block_is_the_path_error_in_the_robots_heading_frame():
    ref = synthetic_reference(2.0)
    bank = ReferenceBank([ref])
    idx, t = np.array([0, 0, 0]), np.array([1.0, 1.0, 1.0])
    p = bank.sample("root_pos", idx, t)[:, :2]
    yaw = bank.sample("rpy", idx, t)[:, 2]
    robot_yaw = yaw + np.array([0.0, 0.0, 0.4])
    behind = p - 0.5 * np.stack([np.cos(yaw), np.sin(yaw)], -1)  # 0.5 m behind the reference, facing its way
    a = bank.anchor(idx, t, np.stack([p[0], behind[1], p[2]]), robot_yaw)
    assert a.shape == (3, ANCHOR_INSTANTS, ANCHOR_FEATURES)
    assert np.allclose(a[0, 0], 0.0, atol=1e-9)                   # on the reference: no error
    assert np.allclose(a[1, 0], [0.5, 0.0, 0.0], atol=1e-9)       # behind: the reference is 0.5 m ahead
    assert np.allclose(a[2, 0], [0.0, 0.0, -0.4], atol=1e-9)      # turned away: the heading error, wrapped
    # the path ahead: the reference's own later positions relative to the robot
    later = bank.sample("root_pos", np.array([0]), np.array([2.0]))[0, :2] - p[0]
    c, s = np.cos(yaw[0]), np.sin(yaw[0])
    assert np.allclose(a[0, -1, :2], [c * later[0] + s * later[1], -s * later[0] + c * later[1]], atol=1e-9)


def test_a_policy_grown_by_the_anchor_block_acts_as_the_one_it_came_from():
    torch.manual_seed(0)
    old = TrackerPolicy(PolicyConfig())
    with torch.no_grad():
        for prm in old.parameters():
            prm.add_(0.05 * torch.randn_like(prm))
        old.norm.mean.normal_()
    new = TrackerPolicy(PolicyConfig(anchor=True))
    grown = grow_state_dict(new, old.state_dict())
    assert set(grown) == {"norm.mean", "norm.var", "actor.0.weight", "critic.0.0.weight"}
    obs = torch.randn(8, old.cfg.obs_dim)
    anchor = torch.randn(8, new.cfg.anchor_dim) * 3.0
    full = torch.cat([obs, anchor], -1)
    init_new_norm_dims(new, full.numpy(), old.cfg.obs_dim)
    assert torch.allclose(new.actor_mean(full), old.actor_mean(obs), atol=1e-6)
    assert torch.allclose(new.value(full), old.value(obs), atol=1e-6)
    assert torch.allclose(new.norm.mean[old.cfg.obs_dim:], anchor.mean(0))
    with pytest.raises(ValueError, match="anchor"):
        from tracker_node.policy import ProprioHistory, assemble

        assemble(ProprioHistory(1, 3), np.zeros((1, 10, 36)), new.cfg)


@pytest.mark.parametrize("estimator", ["kinematic", "learned"])
def test_the_training_env_observes_the_path_from_the_estimate_and_rewards_the_true_path(estimator):
    """A policy with the anchor block in the training environment: its observation carries the block, computed from
    the pose estimate run on the simulated sensors (leg odometry alone, or with the deployed slip correction as the
    robot runs it; starting on the reference: no error), and the reward has the anchor terms; the estimate follows
    the simulated pelvis while the robot plays the reference."""
    from dataclasses import replace

    from training.tracker.env import EnvConfig, TrackingEnv
    from training.tracker.rewards import RewardWeights

    ref = synthetic_reference(3.0)
    pcfg = PolicyConfig(anchor=True)
    env = TrackingEnv(ReferenceBank([ref]), replace(EnvConfig(num_envs=4, randomize=False, push_velocity=0.0,
                                                              start_noise_joint=0.0, policy=pcfg, estimator=estimator),
                                                    rewards=RewardWeights.anchored()))
    assert (env.odometry.velocity is not None) == (estimator == "learned")
    obs = env.observe()
    assert obs.shape == (4, pcfg.obs_dim)
    block = obs[:, pcfg.proprio_dim + pcfg.preview_dim:].reshape(4, ANCHOR_INSTANTS, ANCHOR_FEATURES)
    assert np.abs(block[:, 0]).max() < 0.02, block[:, 0]  # on the reference at the start: no path error
    terms = {}
    for _ in range(25):
        _, _, _, _, info = env.step(np.zeros((4, 29)))
        terms = info["terms"]
    assert {"anchor_pos", "anchor_heading"} <= set(terms) and terms["anchor_pos"] > 0.9, terms
    drift = np.linalg.norm(env.odometry.xy - env.sim.qpos[:, 0:2], axis=-1)
    # standing and squatting in place: the estimate stays with the pelvis. The slip correction was fitted on the
    # evaluation's physics (1 kHz, capsule feet), not the training env's box feet: on this synthetic squat it drifts
    # ~0.1 m in 0.5 s (on the training split's gestures in this env, end drift median 0.04 m against 0.02 m for leg
    # odometry alone; on its walks it reads 0.95 of the true displacement against 0.85)
    assert drift.max() < (0.05 if estimator == "kinematic" else 0.15), drift


def test_the_training_env_ends_an_episode_that_strays_from_the_path():
    """``EnvConfig.anchor_error``: an environment whose true pelvis is moved 0.5 m off the reference's ends its episode
    on the next step when the bound is 0.3 m, and not when it is off (0) or 1 m; the others play on."""
    from dataclasses import replace

    from training.tracker.env import EnvConfig, TrackingEnv

    ref = synthetic_reference(3.0)
    for bound, ended in ((0.3, True), (1.0, False), (0.0, False)):
        env = TrackingEnv(ReferenceBank([ref]), replace(EnvConfig(num_envs=3, randomize=False, push_velocity=0.0,
                                                                  start_noise_joint=0.0), anchor_error=bound))
        env.sim.qpos[1, 0] += 0.5  # environment 1 displaced forward by 0.5 m
        _, _, done, truncated, info = env.step(np.zeros((3, 29)))
        assert list(info["terminated"]) == [False, ended, False], (bound, info["terminated"])


def test_adaptive_reference_sampling_starts_more_episodes_where_they_fail():
    """``EnvConfig.adaptive_refs``: of two references, one the robot cannot follow (its pelvis 0.4 m above the robot's
    reach: every episode ends at once on the root-height bound), the failing one's failure rate climbs and it takes
    most of the starts; with the option off the references stay equally likely whatever fails."""
    import copy
    from dataclasses import replace

    from training.tracker.env import EnvConfig, TrackingEnv

    good = synthetic_reference(3.0)
    bad = copy.deepcopy(good)
    bad.root_position = bad.root_position + np.array([0.0, 0.0, 0.4])
    bad.reference_id = "unreachable"
    base = EnvConfig(num_envs=8, nthread=1, randomize=False, push_velocity=0.0, start_noise_joint=0.0)
    for share in (0.8, 0.0):
        env = TrackingEnv(ReferenceBank([good, bad]), replace(base, adaptive_refs=share, failure_rate_step=0.2))
        starts = np.zeros(2)
        for _ in range(30):
            _, _, done, _, info = env.step(np.zeros((8, 29)))
            starts += np.bincount(env.ref_idx[done], minlength=2)
        p = env.reference_probabilities()
        assert env.ref_failure[1] > 0.9 and env.ref_failure[0] < 0.5, env.ref_failure
        if share > 0:
            assert p[1] > 0.75 and starts[1] > 2 * starts[0], (p, starts)
        else:
            assert np.allclose(p, 0.5)


ANCHOR_WALKS = ("dataset-2_walk_active_006", "dataset-2_walk_active_009", "dataset-2_walk_elderly_002",
                "dataset-2_walk_elderly_007", "dataset-2_walk_exhausted_001", "dataset-2_walk_exhausted_012")


def test_the_anchor_policy_keeps_its_heading_and_drifts_when_its_anchor_is_zeroed(shared_data):
    """The deployed policy (an anchor-observing DAgger student) on six held-out walks (retargeted here; no
    randomisation, no pushes): it walks where the reference goes, and with its anchor block zeroed (it then believes
    it is on the path) it drifts off. Measured (the deployed estimate, learned slip correction): median |heading
    error of the displacement| 0.5 deg with the anchor, 25.5 deg zeroed. Fed the true pose instead of its estimate
    (motion capture), its estimate error is nil."""
    import json
    from pathlib import Path

    from retarget_node.core import retarget
    from retarget_node.human_input import load_bvh_rep103
    from g1_sim_bridge.randomization import RandomizationRanges
    from g1_sim_bridge.sim import G1Sim, SimConfig
    from tracker_node.controller import TrackingController
    from tracker_node.offline import RolloutConfig, run_rollout

    test_split = json.loads(Path("models/eval/split.json").read_text())["splits"]["test"]
    sim = G1Sim(SimConfig(), RandomizationRanges())
    from styleg1_common.paths import deployed_tracker_policy

    ctl = TrackingController.from_checkpoint(deployed_tracker_policy())
    assert ctl.cfg.anchor, "the deployed policy does not observe its anchor"
    heading: dict[bool, list[float]] = {True: [], False: []}
    for key in ANCHOR_WALKS:
        assert key in test_split
        bvh = next((shared_data / "bandai_namco_motion" / "dataset").rglob(f"{key}.bvh"))
        ref = retarget(*load_bvh_rep103(bvh), reference_id=f"ref-{key}").checked()
        for observe in (True, False):
            ctl.observe_anchor = observe
            r = run_rollout(sim, ctl, ref, seed=0, cfg=RolloutConfig(randomize=False, push_velocity=0.0))
            assert r["success"] or not observe, (key, r["reason"])
            heading[observe].append(abs(r["path"]["heading_error_deg"]))
    with_anchor, zeroed = float(np.median(heading[True])), float(np.median(heading[False]))
    print(f"\nmedian |heading error|: {with_anchor:.1f} deg with the anchor, {zeroed:.1f} deg zeroed "
          f"({[round(h, 1) for h in heading[True]]} / {[round(h, 1) for h in heading[False]]})")
    assert with_anchor <= 8.0
    assert zeroed >= 2.0 * with_anchor + 5.0
    # an external pose source (motion capture) in place of the estimate: the anchor then reads the true pelvis
    ctl.observe_anchor = True
    ests = {}
    for pose in ("estimate", "truth"):
        r = run_rollout(sim, ctl, ref, seed=0, cfg=RolloutConfig(randomize=False, push_velocity=0.0, pose=pose))
        assert r["success"], (pose, r["reason"])
        ests[pose] = r["estimate_error_m"]
    assert ests["truth"] < 0.02 < ests["estimate"], ests
    with pytest.raises(ValueError, match="pose must be"):
        run_rollout(sim, ctl, ref, seed=0, cfg=RolloutConfig(pose="gps"))


def test_the_estimate_bias_tool_compares_the_estimate_with_the_simulated_pelvis(tmp_path):
    """`training.tracker.estimate_bias` on an in-place reference: every ended episode counts as in place, and leg
    odometry stays within centimetres of the simulated pelvis (a broken comparison, e.g. of the wrong frames or of
    the pose after the reset, would read the reference's start-to-end distance or metres)."""
    from tracker_node.policy import save_policy
    from training.tracker.estimate_bias import estimate_bias

    policy = TrackerPolicy(PolicyConfig(anchor=True))
    with torch.no_grad():  # the reference's own joints (zero residual), so the robot squats as the reference does
        policy.mu.weight.zero_()
        policy.mu.bias.zero_()
    save_policy(tmp_path / "policy.pt", policy)
    r = estimate_bias(tmp_path / "policy.pt", [synthetic_reference(1.0)], "kinematic", envs=6, steps=60)
    assert r["travelling_episodes"] == 0 and r["in_place_episodes"] >= 6, r
    assert r["in_place_drift_m_median"] < 0.05, r
