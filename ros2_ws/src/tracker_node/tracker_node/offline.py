"""The deployed controller tracking a reference against the simulator core, without ROS: one implementation of an
offline rollout for the tracker's evaluation (training.tracker.evaluate) and for the generator's executability
check (tracker_node.executability).

A rollout starts like a deployed trial (the tracker asks /g1/reset for the reference's first frame, placed on the
ground: ``G1Reference.frame_pose``), draws the bridge's domain randomisation from its seed and gives the robot a
horizontal velocity push every 1-3 s; success = the reference ran to its end with no fall, no divergence and no
safety stop. With ``record`` the rollout also returns what the robot executed (the simulator's pelvis pose and joint
angles at every control period, ``executed``: for the style judges, ``retarget_node.to_skeleton``). Each rollout also
reports its path (``styleg1_common.path``: the true pelvis against the reference's up to
the instant reached) and the error of the robot's own position estimate at the end (``estimate_error_m``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from g1_robot import CONTROL_PERIOD_S, NUM_JOINTS
from styleg1_common.geometry import yaw_from_wxyz
from styleg1_common.path import path_following


@dataclass(frozen=True)
class RolloutConfig:
    push_interval_s: tuple[float, float] = (1.0, 3.0)
    push_velocity: float = 0.3      # m/s, horizontal velocity push (evaluation: milder than training)
    randomize: bool = True
    # where the anchor observation's pose comes from: "estimate" (the robot's leg odometry + IMU, as deployed on a G1
    # without external odometry) or "truth" (the simulator's pelvis pose, as a motion-capture or external odometry
    # source would give it: what a perfect estimator would buy)
    pose: str = "estimate"


def reset_like_the_bridge(sim, ref, frame: int) -> None:
    """The reset the deployed path does (MODE_REFERENCE_FRAME, placed on the ground), root velocities included, so
    offline and deployed trials start from the same state (tests/tracker/test_tracker_ros.py checks they run alike)."""
    pose = ref.frame_pose(frame)
    sim.reset(pose.root_pos, pose.root_quat_wxyz, pose.joint_pos, joint_vel=pose.joint_vel,
              root_lin_vel=pose.root_lin_vel, root_ang_vel=pose.root_ang_vel, place_on_ground=True)


def run_rollout(sim, ctl, ref, seed: int, cfg: RolloutConfig = RolloutConfig(), record: bool = False,
                sensed: bool = False) -> dict:
    """One seeded rollout of controller ``ctl`` on ``ref`` in ``sim`` (a ``g1_sim_bridge.sim.G1Sim``).

    ``record``: the executed motion at the control rate (``executed``); ``sensed``: per control tick what the
    controller was given and where the pelvis really was (``sensed``: ``time``, ``quat_wxyz``, ``gyro``, ``q``, ``dq``,
    ``acc`` as sensed, noise included, and the true ``root_pos`` / ``root_quat_wxyz``), the state estimator's data."""
    rng = np.random.default_rng(seed)
    if cfg.pose not in ("estimate", "truth"):
        raise ValueError(f"pose must be 'estimate' or 'truth', got {cfg.pose!r}")
    ctl.external_pose = (lambda: (sim.data.qpos[0:2].copy(), float(yaw_from_wxyz(sim.data.qpos[3:7])))) \
        if cfg.pose == "truth" else None
    if cfg.randomize:
        sim.randomize(seed)
    else:
        sim.clear_randomization()
    reset_like_the_bridge(sim, ref, 0)
    ctl.start(ref, sim.sim_time)
    next_push = rng.uniform(*cfg.push_interval_s)
    steps = int(np.ceil(ref.duration / CONTROL_PERIOD_S)) + 2
    res = None
    ticks = 0
    start_xy = sim.data.qpos[0:2].copy()
    trace: list[np.ndarray] = []
    sensed_rows: list[np.ndarray] = []
    for _ in range(steps):
        st = sim.state()
        if record:
            trace.append(sim.data.qpos.copy())
        if sensed:
            sensed_rows.append(np.concatenate([[st.sim_time], st.imu_quat_wxyz, st.imu_gyro, st.joint_pos, st.joint_vel,
                                         st.imu_acc, sim.data.qpos[0:7]]))
        res = ctl.step(st.sim_time, st.imu_quat_wxyz, st.imu_gyro, st.joint_pos, st.joint_vel, int(st.status),
                       acc=st.imu_acc)
        if res.done:
            break
        if res.command is not None:
            sim.set_targets(res.command.positions, kp=res.command.kp, kd=res.command.kd)
            ticks += 1
        if sim.sim_time >= next_push and cfg.push_velocity > 0:
            a = rng.uniform(0, 2 * np.pi)
            sim.push_velocity([cfg.push_velocity * rng.uniform(0.5, 1.0) * np.cos(a),
                               cfg.push_velocity * rng.uniform(0.5, 1.0) * np.sin(a), 0.0])
            next_push = sim.sim_time + rng.uniform(*cfg.push_interval_s)
        sim.advance(CONTROL_PERIOD_S)
    assert res is not None
    # the reference's pelvis at the instant reached (a fall ends the comparison there)
    ref_end = ctl.bank.sample("root_pos", np.array([0]), np.array([min(max(ctl.tr, 0.0), ref.duration)]))[0]
    truth = sim.data.qpos[0:3].copy()
    path = path_following(np.stack([ref.root_position[0], ref_end]), np.stack([np.r_[start_xy, 0.0], truth]))
    est_err = float(np.linalg.norm(ctl.odometry.xy[0] - truth[:2]))
    out = {"reference": ref.reference_id, "seed": seed, "success": bool(res.done and res.success),
           "reason": res.reason if res.done else "did not finish", "tracking_error": res.tracking_error,
           "progress": res.progress, "ticks": ticks, "path": path, "estimate_error_m": est_err}
    if record:
        qp = np.asarray(trace)
        out["executed"] = {"fps": 1.0 / CONTROL_PERIOD_S, "root_pos": qp[:, 0:3],
                           "root_quat_xyzw": qp[:, [4, 5, 6, 3]], "joint_pos": qp[:, sim.idx.qpos_adr]}
    if sensed:
        tk = np.asarray(sensed_rows)
        n = NUM_JOINTS
        out["sensed"] = {"time": tk[:, 0], "quat_wxyz": tk[:, 1:5], "gyro": tk[:, 5:8], "q": tk[:, 8:8 + n],
                         "dq": tk[:, 8 + n:8 + 2 * n], "acc": tk[:, 8 + 2 * n:11 + 2 * n],
                         "root_pos": tk[:, 11 + 2 * n:14 + 2 * n], "root_quat_wxyz": tk[:, 14 + 2 * n:18 + 2 * n]}
    return out
