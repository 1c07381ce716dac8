"""The G1 simulator core: standing under PD, bad input, stale targets, falls, blow-ups, randomisation."""
import numpy as np
import pytest

from g1_robot import JOINT_NAMES, NUM_JOINTS
from g1_sim_bridge.batch import BatchConfig, G1Batch
from g1_robot.model import ModelConfig
from g1_sim_bridge.sim import G1Sim, InvalidPose, InvalidTargets, SimConfig, SimStatus


@pytest.fixture(scope="module")
def sim():
    return G1Sim()


def hold(sim: G1Sim, seconds: float, pose=None) -> list[float]:
    pose = sim.table.default_pose if pose is None else pose
    heights = []
    for _ in range(round(seconds / 0.02)):
        sim.set_targets(pose)
        sim.advance(0.02)
        heights.append(float(sim.data.qpos[2]))
    return heights


def test_reset_places_the_feet_on_the_floor(sim):
    sim.reset_default()
    assert abs(sim.lowest_foot_point()) < 1e-6
    assert sim.status == SimStatus.OK and sim.sim_time == 0.0


def test_stands_for_ten_seconds_under_pd(sim):
    sim.reset_default()
    z0 = float(sim.data.qpos[2])
    heights = hold(sim, 10.0)
    assert sim.status == SimStatus.OK, sim.status_text
    assert max(abs(h - z0) for h in heights) < 0.05
    gt = sim.ground_truth()
    assert gt.foot_contact.all()
    # both feet carry the robot's weight (~33 kg)
    assert 250 < gt.foot_force.sum() < 400
    assert sim.step_count == 10_000  # 1 kHz PD


@pytest.mark.parametrize("kwargs,match", [
    (dict(positions=np.zeros(12)), "12 entries, expected 29"),
    (dict(positions=np.full(NUM_JOINTS, np.nan)), "NaN"),
    (dict(positions=[0.1], joint_names=["left_tail_joint"]), "unknown G1 joint names"),
    (dict(positions=[0.1, 0.2], joint_names=["left_knee_joint"]), "2 entries for 1 joint names"),
    (dict(positions=np.zeros(NUM_JOINTS), kp=-np.ones(NUM_JOINTS)), "negative PD gains"),
    (dict(positions=[0.1, 0.1], joint_names=["left_knee_joint", "left_knee_joint"]), "duplicate"),
])
def test_bad_targets_are_refused_and_the_previous_ones_kept(sim, kwargs, match):
    sim.reset_default()
    before = sim.data.ctrl.copy()
    with pytest.raises(InvalidTargets, match=match):
        sim.set_targets(**kwargs)
    assert np.array_equal(sim.data.ctrl, before)
    hold(sim, 0.2)
    assert sim.status == SimStatus.OK


def test_partial_targets_by_name(sim):
    sim.reset_default()
    sim.set_targets([0.5], joint_names=["left_elbow_joint"])
    sim.advance(0.5)
    j = JOINT_NAMES.index("left_elbow_joint")
    assert sim.state().joint_pos[j] == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize("pose,match", [
    (dict(root_pos=[0, 0, 0.8], root_quat_wxyz=[1, 0, 0, 0], joint_pos=np.full(NUM_JOINTS, 3.5)), "outside its limits"),
    (dict(root_pos=[0, 0, np.nan], root_quat_wxyz=[1, 0, 0, 0], joint_pos=np.zeros(NUM_JOINTS)), "NaN"),
    (dict(root_pos=[0, 0, 0.8], root_quat_wxyz=[0, 0, 0, 0], joint_pos=np.zeros(NUM_JOINTS)), "zero norm"),
    (dict(root_pos=[0, 0, 0.8], root_quat_wxyz=[1, 0, 0, 0], joint_pos=np.zeros(7)), "expected 29"),
    (dict(root_pos=[0, 0, 50.0], root_quat_wxyz=[1, 0, 0, 0], joint_pos=np.zeros(NUM_JOINTS)), "root height"),
])
def test_invalid_reset_poses_are_refused_and_the_state_kept(sim, pose, match):
    sim.reset_default()
    hold(sim, 0.1)
    qpos = sim.data.qpos.copy()
    with pytest.raises(InvalidPose, match=match):
        sim.reset(**pose)
    assert np.array_equal(sim.data.qpos, qpos)


def test_stale_targets_hold_with_damping_within_three_periods(sim):
    sim.reset_default()
    hold(sim, 0.5)  # its last command was one period (20 ms) ago
    for _ in range(2):
        sim.advance(0.02)
        assert sim.status == SimStatus.OK
    sim.step(1)  # 3 periods + 1 ms without targets
    assert sim.status == SimStatus.STALE_HOLD
    assert "holding" in sim.status_text
    sim.advance(1.0)
    assert sim.data.qpos[2] > 0.7  # still standing while holding
    sim.set_targets(sim.table.default_pose)
    assert sim.status == SimStatus.OK


def test_a_hard_push_is_reported_as_a_fall(sim):
    sim.reset_default()
    hold(sim, 0.2)
    sim.push([0.0, 400.0, 0.0], duration=0.25, body="torso_link")
    hold(sim, 2.0)
    assert sim.status == SimStatus.FALLEN
    assert "fall" in sim.status_text


def test_bad_pushes_are_refused(sim):
    with pytest.raises(ValueError, match="unknown body"):
        sim.push([1, 0, 0], body="tail")
    with pytest.raises(ValueError, match="duration"):
        sim.push([1, 0, 0], duration=5.0)
    with pytest.raises(ValueError, match="NaN"):
        sim.push([np.nan, 0, 0])


def test_numerical_blow_up_is_reported_and_the_sim_survives(sim):
    sim.reset_default()
    sim.data.qvel[6:] = 1e9
    status = sim.step(5)
    assert status == SimStatus.DIVERGED and "blow-up" in sim.status_text
    assert np.isfinite(sim.data.qpos).all()
    sim.reset_default()
    hold(sim, 0.2)
    assert sim.status == SimStatus.OK


def test_domain_randomisation_is_seeded():
    def run(seed):
        s = G1Sim()
        s.randomize(seed)
        s.reset_default()
        hold(s, 0.5)
        return s.data.qpos.copy(), s.state().joint_pos, s.randomization

    a_q, a_obs, a_draw = run(7)
    b_q, b_obs, _ = run(7)
    c_q, _, c_draw = run(8)
    assert np.array_equal(a_q, b_q) and np.array_equal(a_obs, b_obs)
    assert not np.array_equal(a_q, c_q)
    assert 0.3 <= a_draw.foot_friction <= 1.6 and 0.0 <= a_draw.latency_s <= 0.02
    assert a_draw.foot_friction != c_draw.foot_friction


def test_latency_delays_the_command():
    s = G1Sim()
    s.randomize(1)
    s.randomization.latency_s = 0.015
    s.set_randomization(s.randomization)
    s.reset_default()
    j = JOINT_NAMES.index("left_elbow_joint")
    target = s.table.default_pose.copy()
    target[j] = 1.2
    s.set_targets(target)
    s.step(10)
    assert s.data.ctrl[s.idx.actuator_ids[j]] != pytest.approx(1.2)
    s.step(10)
    assert s.data.ctrl[s.idx.actuator_ids[j]] == pytest.approx(1.2)


def test_batch_stands_and_is_thread_count_independent():
    cfg = BatchConfig(nsim=8, nthread=1)
    results = []
    for nthread in (1, 2):
        b = G1Batch(BatchConfig(nsim=cfg.nsim, nthread=nthread))
        b.reset()
        targets = np.repeat(b.table.default_pose[None], cfg.nsim, 0)
        for _ in range(100):  # 2 s
            b.step(targets)
        results.append(b.qpos.copy())
    assert np.array_equal(results[0], results[1])
    assert (np.abs(results[0][:, 2] - 0.75) < 0.05).all()


def test_training_model_shares_the_pd_law():
    fine = G1Sim()
    coarse = G1Sim(SimConfig(model=ModelConfig(timestep=0.005, foot="box", visual_meshes=False)))
    for s in (fine, coarse):
        assert np.allclose(s.model.actuator_gainprm[s.idx.actuator_ids, 0], s.table.gains("stiff")[0])
        assert np.allclose(s.model.actuator_forcerange[s.idx.actuator_ids, 1], s.table.effort_limit)
        assert np.allclose(s.model.dof_armature[s.idx.dof_adr], s.table.armature)
    hold(coarse, 2.0)
    assert coarse.status == SimStatus.OK
