"""Splice a new G1 reference onto one the robot is executing (a live style change). No rclpy here.

The robot has committed to the running reference up to some frame (the tracker's 1 s preview reaches that far),
so the result keeps those frames *exactly* -- every field the tracker reads -- and only from ``at`` on does it
become the new motion:

* the new reference is moved onto the old one at ``at``: its heading turned and its path shifted so that its root
  stands where the old root stands at ``at`` (a regenerated motion may walk a little faster or slower, and a jump of
  the root target would be a push the policy never saw);
* over ``blend`` frames the joint positions, root height and orientation cross-fade from the old to the moved new
  reference with a smoothstep weight (zero slope at both ends, so the joint velocities stay continuous);
* velocities of the frames from ``at`` on are derived from the spliced poses with the retargeter's own central
  differences (``core.derive_poses``); end effectors by forward kinematics; foot contacts switch at mid-blend.

``splice_report`` measures the result: the largest frame-to-frame joint change around the splice against the
reference's own largest frame-to-frame change.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from g1_robot.reference import G1Reference
from styleg1_common.geometry import quat_mul, rot_z, wxyz_to_xyzw, xyzw_to_wxyz, yaw_from_xyzw

from styleg1_common.geometry import smoothstep
from .robot_model import G1Kinematics, g1_kinematics


class SpliceError(ValueError):
    """The two references cannot be spliced at that frame (the message says why)."""


def _slerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Row-wise slerp of x y z w quaternions a -> b with weights w (T,)."""
    dot = np.sum(a * b, axis=-1)
    b = np.where(dot[:, None] < 0, -b, b)
    dot = np.abs(dot).clip(-1.0, 1.0)
    theta = np.arccos(dot)
    s = np.sin(theta)
    small = s < 1e-6
    wa = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / np.where(small, 1.0, s))
    wb = np.where(small, w, np.sin(w * theta) / np.where(small, 1.0, s))
    q = wa[:, None] * a + wb[:, None] * b
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def end_effectors(kin: G1Kinematics, pos: np.ndarray, quat: np.ndarray, joints: np.ndarray,
                  names: tuple[str, ...]) -> np.ndarray:
    """(T, K, 3) world positions of the named bodies by Pinocchio forward kinematics."""
    data = kin.model.createData()
    fids = [kin.fid(n) for n in names]
    out = np.empty((len(joints), len(fids), 3))
    for t in range(len(joints)):
        q = kin.q_from(pos[t], quat[t], joints[t])
        pin.forwardKinematics(kin.model, data, q)
        pin.updateFramePlacements(kin.model, data)
        out[t] = [data.oMf[f].translation for f in fids]
    return out


def splice_references(old: G1Reference, new: G1Reference, at: int, blend: int,
                      kin: G1Kinematics | None = None, reference_id: str | None = None) -> G1Reference:
    """``old``'s frames ``[0, at)`` unchanged, then a ``blend``-frame cross-fade into ``new`` moved onto ``old`` at
    ``at``, then the rest of ``new``. Both at the same frame rate, on the same timeline (frame k = k / fps s)."""
    from .core import derive_poses

    old, new = old.checked(), new.checked()
    if abs(old.fps - new.fps) > 1e-9:
        raise SpliceError(f"frame rates differ: {old.fps:g} vs {new.fps:g} Hz")
    if tuple(old.end_effector_names) != tuple(new.end_effector_names):
        raise SpliceError("the references name different end effectors")
    T_old, T_new = old.num_frames, new.num_frames
    if not 1 <= at <= min(T_old, T_new) - 2:
        raise SpliceError(f"splice frame {at} outside 1..{min(T_old, T_new) - 2} (references of {T_old} and "
                          f"{T_new} frames)")
    blend = int(max(0, min(blend, T_old - at, T_new - at - 1)))
    kin = kin or g1_kinematics()

    # the new reference moved onto the old one at `at`: heading, then path
    dyaw = float(yaw_from_xyzw(old.root_orientation[at]) - yaw_from_xyzw(new.root_orientation[at]))
    Rz = rot_z(dyaw)
    pivot = new.root_position[at].copy()
    n_pos = (new.root_position - pivot) @ Rz.T + pivot
    n_pos[:, :2] += old.root_position[at, :2] - n_pos[at, :2]
    qz = np.array([np.cos(dyaw / 2.0), 0.0, 0.0, np.sin(dyaw / 2.0)])  # w x y z
    n_quat = wxyz_to_xyzw(quat_mul(qz, xyzw_to_wxyz(new.root_orientation)))

    T = T_new
    w = np.ones(T - at)
    if blend > 0:
        w[:blend] = smoothstep(np.arange(1, blend + 1) / (blend + 1))
    o_idx = np.minimum(np.arange(at, T), T_old - 1)
    pos = np.concatenate([old.root_position[:at],
                          (1 - w)[:, None] * old.root_position[o_idx] + w[:, None] * n_pos[at:]])
    quat = np.concatenate([old.root_orientation[:at], _slerp(old.root_orientation[o_idx], n_quat[at:], w)])
    joints = np.concatenate([old.joint_positions[:at],
                             (1 - w)[:, None] * old.joint_positions[o_idx] + w[:, None] * new.joint_positions[at:]])
    d = derive_poses(pos, quat, joints, old.fps)
    # everything before `at` is the old reference's, bit for bit (the tracker checks it); the quaternion sign is
    # made continuous with the old frames
    q_tail = d["root_orientation"][at:]
    if np.dot(q_tail[0], old.root_orientation[at - 1]) < 0:
        q_tail = -q_tail
    fields = {}
    for k in ("joint_velocities", "root_linear_velocity_b", "root_angular_velocity_b"):
        fields[k] = np.concatenate([getattr(old, k)[:at], d[k][at:]])
    fields["root_position"] = pos
    fields["root_orientation"] = np.concatenate([old.root_orientation[:at], q_tail])
    fields["joint_positions"] = joints
    yaw_old = old.yaw_rate if old.yaw_rate is not None else np.gradient(np.unwrap(yaw_from_xyzw(old.root_orientation)),
                                                                        1.0 / old.fps)
    fields["yaw_rate"] = np.concatenate([yaw_old[:at], d["yaw_rate"][at:]])
    mid = at + blend // 2
    contacts = np.concatenate([old.foot_contacts[:mid], new.foot_contacts[mid:T]]) if mid < T_old else \
        np.concatenate([old.foot_contacts[:T_old], new.foot_contacts[T_old:T]])
    ee = np.concatenate([old.end_effector_positions[:at],
                         end_effectors(kin, pos[at:], fields["root_orientation"][at:], joints[at:],
                                       tuple(new.end_effector_names))])
    extras = {}
    r_old, r_new = old.extras.get("ik_residual"), new.extras.get("ik_residual")
    if r_old is not None and r_new is not None and np.shape(r_old)[1:] == np.shape(r_new)[1:]:
        r_old, r_new = np.asarray(r_old), np.asarray(r_new)
        tail = r_new[at:T].copy()
        nb = min(blend, len(tail), len(r_old) - at)
        tail[:nb] = np.maximum(tail[:nb], r_old[at:at + nb])  # a blended frame is no better than either source
        extras["ik_residual"] = np.concatenate([r_old[:at], tail])
    info = {k: v for k, v in new.info.items() if k in ("residual_names", "scaling")}
    info["joint_limit_violations"] = int(old.info.get("joint_limit_violations", 0)) + \
        int(new.info.get("joint_limit_violations", 0))
    info["splice"] = {"onto": old.reference_id, "from": new.reference_id, "frame": int(at), "blend_frames": blend,
                      "heading_offset_rad": dyaw,
                      "path_offset_m": (old.root_position[at, :2] - new.root_position[at, :2]).tolist()}
    return G1Reference(fps=old.fps, foot_contacts=contacts.astype(np.uint8), end_effector_positions=ee,
                       end_effector_names=tuple(new.end_effector_names),
                       reference_id=reference_id or f"{new.reference_id}", source_motion_id=new.source_motion_id,
                       extras=extras, info=info, **fields).checked()


@dataclass
class SpliceReport:
    frame: int
    max_splice_step_rad: float      # largest |q[k+1] - q[k]| over joints, k from at-1 through the blend
    max_reference_step_rad: float   # the same over the running (old) reference as a whole
    max_new_step_rad: float         # and over the new reference alone

    @property
    def ratio(self) -> float:
        return self.max_splice_step_rad / max(self.max_reference_step_rad, 1e-12)


def max_step(q: np.ndarray) -> float:
    return float(np.abs(np.diff(np.asarray(q, dtype=np.float64), axis=0)).max()) if len(q) > 1 else 0.0


def splice_report(old: G1Reference, new: G1Reference, spliced: G1Reference, at: int, blend: int) -> SpliceReport:
    lo, hi = max(at - 1, 0), min(at + blend + 1, spliced.num_frames - 1)
    return SpliceReport(int(at), max_step(spliced.joint_positions[lo:hi + 1]), max_step(old.joint_positions),
                        max_step(new.joint_positions))
