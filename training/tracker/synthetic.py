"""A reference made by the simulator itself, for tests and smoke runs.

The G1 is driven under stiff PD through a slow squat and arm swing while standing. Root, end-effector and
contact channels are the recorded states; the joint channel is the commanded PD targets (the measured
joints sag under gravity, and replaying a sagged pose as targets sags further until the robot falls).
PD playback of this reference therefore reproduces the recorded motion, so the training and tracking
code can be exercised end to end without retargeted data.
"""
from __future__ import annotations

import mujoco
import numpy as np

from g1_robot import CONTROL_PERIOD_S, END_EFFECTOR_BODIES, JOINT_NAMES
from g1_sim_bridge.sim import G1Sim
from g1_robot.reference import G1Reference


def synthetic_reference(seconds: float = 4.0, fps: float = 30.0, amplitude: float = 0.3) -> G1Reference:
    sim = G1Sim()
    t_pose = sim.table.default_pose
    j = {n: i for i, n in enumerate(JOINT_NAMES)}
    ee = [sim.model.body(b).id for b in END_EFFECTOR_BODIES]
    n_ctrl = round(seconds / CONTROL_PERIOD_S)
    rec = {k: [] for k in ("pos", "quat", "q", "dq", "v", "w", "ee", "contact")}
    t_rec = []
    for k in range(n_ctrl + 1):
        t = k * CONTROL_PERIOD_S
        s = np.sin(2 * np.pi * 0.5 * t)
        q = t_pose.copy()
        for side, sign in (("left", 1), ("right", -1)):
            q[j[f"{side}_shoulder_pitch_joint"]] += amplitude * s * sign
            q[j[f"{side}_elbow_joint"]] += 0.5 * amplitude * (1 - np.cos(2 * np.pi * 0.5 * t))
            q[j[f"{side}_hip_pitch_joint"]] -= 0.5 * amplitude * (1 - np.cos(2 * np.pi * 0.25 * t)) * 0.5
            q[j[f"{side}_knee_joint"]] += amplitude * (1 - np.cos(2 * np.pi * 0.25 * t)) * 0.5
            q[j[f"{side}_ankle_pitch_joint"]] -= 0.5 * amplitude * (1 - np.cos(2 * np.pi * 0.25 * t)) * 0.5
        mujoco.mj_forward(sim.model, sim.data)
        d = sim.data
        rot = d.xmat[sim.idx.root_body].reshape(3, 3)
        rec["pos"].append(d.qpos[0:3].copy())
        rec["quat"].append(d.qpos[[4, 5, 6, 3]].copy())  # x y z w
        rec["q"].append(q.copy())
        rec["dq"].append(d.qvel[sim.idx.dof_adr].copy())
        rec["v"].append(rot.T @ d.qvel[0:3])
        rec["w"].append(d.qvel[3:6].copy())
        rec["ee"].append(d.xpos[ee].copy())
        rec["contact"].append(sim.ground_truth().foot_contact.astype(float))
        t_rec.append(t)
        sim.set_targets(q)
        sim.advance(CONTROL_PERIOD_S)
    t_rec = np.array(t_rec)
    t_out = np.arange(0.0, seconds + 1e-9, 1.0 / fps)

    def interp(a):
        a = np.asarray(a)
        flat = a.reshape(len(t_rec), -1)
        return np.stack([np.interp(t_out, t_rec, flat[:, c]) for c in range(flat.shape[1])], -1).reshape(
            (len(t_out),) + a.shape[1:])

    quat = interp(rec["quat"])
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    return G1Reference(fps=fps, root_position=interp(rec["pos"]), root_orientation=quat,
                       joint_positions=interp(rec["q"]), joint_velocities=interp(rec["dq"]),
                       root_linear_velocity_b=interp(rec["v"]), root_angular_velocity_b=interp(rec["w"]),
                       foot_contacts=(interp(rec["contact"]) > 0.5).astype(float),
                       end_effector_positions=interp(rec["ee"]), reference_id="synthetic_squat_armswing").checked()
