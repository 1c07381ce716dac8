"""Human motion (SMPL-22, REP-103) -> Unitree G1 29-DoF reference. No rclpy here.

Pipeline (paper §4.1 "reference conversion", SPEC §6):
1. check the input, put the lowest toe on the floor, resample to 30 Hz, Savitzky-Golay smooth the keypoints;
2. stance masks from the source with the paper's contact rule (metrics.contact_frames) on the toes and heels;
3. per-segment scaling from bone lengths (G1 segment / human segment), targets built down the chains;
4. stance feet: one anchor per stance phase (position, heading, flat sole exactly on the floor); the offset
   between anchor and raw target is blended smoothly through the swing, and a swing foot's target is never
   lower than what keeps its tilted sole above the floor;
5. per-frame IK warm-started from the previous frame (constant-velocity prediction): weighted damped least
   squares with the joint limits as box constraints on every step (an active-set box QP), feet weighted first,
   then root, then the rest; self-collision avoidance of hands/wrists against legs, pelvis, torso and the other
   arm as linearised distance inequalities; the pelvis is lowered where the G1 legs could not reach the feet;
6. derived quantities: joint velocities, root velocities in the root frame, yaw rate, contacts, end effectors.

Modules: ``human_input`` (steps 1-2), ``targets`` (3-4), ``ik`` (5), this one (6 and the pipeline),
``feasibility`` (the filter), ``quality`` (figures against the human source); the reference type is
``g1_robot.reference.G1Reference``.
"""
from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from g1_robot.reference import G1Reference
from human_motion import bvh as _bvh

from .robot_model import G1Kinematics, g1_kinematics
from .config import RetargetConfig, RetargetError
from .human_input import human_contacts, prepare_human
from .ik import RESIDUAL_NAMES, IKSolver
from .targets import build_targets, compute_scaling


def derive(qs: np.ndarray, kin: G1Kinematics, fps: float) -> dict:
    """Velocities from the pose trajectory (central differences)."""
    return derive_poses(qs[:, :3], qs[:, 3:7], qs[:, kin.q_index], fps)


def derive_poses(pos: np.ndarray, quat_xyzw: np.ndarray, joints: np.ndarray, fps: float) -> dict:
    """Root positions (T, 3), orientations (T, 4, x y z w) and joint positions (T, 29) -> the reference's position
    and velocity fields (central differences; the splice of a live change derives its new frames with it too)."""
    T = joints.shape[0]
    dt = 1.0 / fps
    joints = np.asarray(joints, dtype=np.float64).copy()
    quat = np.asarray(quat_xyzw, dtype=np.float64).copy()
    for t in range(1, T):  # sign continuity
        if np.dot(quat[t], quat[t - 1]) < 0:
            quat[t] = -quat[t]
    R = np.array([pin.Quaternion(np.asarray(x, dtype=np.float64)).toRotationMatrix() for x in quat])
    pos = np.asarray(pos, dtype=np.float64)
    if T > 1:
        qd = np.gradient(joints, dt, axis=0)
        v_w = np.gradient(pos, dt, axis=0)
    else:
        qd, v_w = np.zeros_like(joints), np.zeros_like(pos)
    v_b = np.einsum("tji,tj->ti", R, v_w)
    w_b = np.zeros((T, 3))
    for t in range(T):
        a, c = max(t - 1, 0), min(t + 1, T - 1)
        if c > a:
            # body-frame rotation from a to c, expressed at t (R_t^T R_a ~ I over one frame)
            w_b[t] = R[t].T @ R[a] @ pin.log3(R[a].T @ R[c]) / ((c - a) * dt)
    yaw = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    yaw_rate = np.gradient(yaw, dt) if T > 1 else np.zeros(T)
    return {"joint_positions": joints, "joint_velocities": qd, "root_position": pos.copy(), "root_orientation": quat,
            "root_linear_velocity_b": v_b, "root_angular_velocity_b": w_b, "yaw_rate": yaw_rate}


def retarget(joints: np.ndarray, fps: float, cfg: RetargetConfig = RetargetConfig(), kin: G1Kinematics | None = None,
             check_feasibility: bool = True, reference_id: str = "", source_motion_id: str = "",
             feasibility_checker=None) -> G1Reference:
    """SMPL-22 joint positions (T,22,3), REP-103, metres, at `fps` -> G1Reference at cfg.fps."""
    t0 = time.perf_counter()
    kin = kin or g1_kinematics()
    j30, smooth, notes = prepare_human(joints, fps, cfg)
    stance = human_contacts(j30, cfg)
    sc = compute_scaling(smooth, kin)
    tg = build_targets(smooth, stance, sc, kin)
    solver = IKSolver(kin, cfg)
    qs, ev = solver.solve(tg)
    t_ik = time.perf_counter() - t0
    d = derive(qs, kin, cfg.fps)
    violations = int((~((d["joint_positions"] >= kin.lower - 1e-9) & (d["joint_positions"] <= kin.upper + 1e-9))).sum())
    d["joint_positions"] = np.clip(d["joint_positions"], kin.lower, kin.upper)  # no-op unless violations > 0
    ref = G1Reference(
        fps=cfg.fps, foot_contacts=stance.astype(np.uint8), end_effector_positions=ev["ee"],
        reference_id=reference_id, source_motion_id=source_motion_id,
        extras={"foot_sites": ev["sites"], "sole_min_z": ev["sole_min_z"], "com": ev["com"], "ik_residual": ev["residual"],
                "ik_iterations": ev["iterations"], "human_joints": smooth.astype(np.float32),
                "human_joints_raw": j30.astype(np.float32)},
        info={"scaling": sc.as_dict(), "joint_limit_violations": violations, "ik_time_s": t_ik,
              "residual_names": list(RESIDUAL_NAMES), **notes},
        **d,
    )
    if check_feasibility:
        from .feasibility import FeasibilityChecker

        checker = feasibility_checker or FeasibilityChecker()
        ref.feasibility = checker.check(ref)
    ref.info["total_time_s"] = time.perf_counter() - t0
    return ref



def retarget_generated_why(joints: np.ndarray, name: str, fps: float = 20.0) -> tuple[G1Reference | None, str]:
    """Generated joints (T, 22, 3, generator frame, 20 fps) -> (a feasible G1 reference, "") or (None, why the
    retargeter or its feasibility check refused the motion)."""
    try:
        ref = retarget(_bvh.generator_to_rep103(np.asarray(joints, dtype=np.float64)), fps, reference_id=name)
    except RetargetError as e:
        return None, f"the retargeter refused it ({e})"
    if ref.feasibility is not None and not ref.feasibility.feasible:
        return None, "infeasible for the G1 (" + "; ".join(ref.feasibility.reasons) + ")"
    return ref, ""


def retarget_generated(joints: np.ndarray, name: str, fps: float = 20.0) -> G1Reference | None:
    """``retarget_generated_why`` without the reason (generator evaluation, stylized tracker refs)."""
    return retarget_generated_why(joints, name, fps)[0]
