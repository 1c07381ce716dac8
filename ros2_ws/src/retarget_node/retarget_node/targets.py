"""Keypoint targets for the G1 from the human motion: per-segment scaling, chains, planted stance feet."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from g1_robot import JOINT_NAMES, ROOT_BODY
from styleg1_common.geometry import rot_y, rot_z, smoothstep
from human_motion.skeleton import JOINT_INDEX as H, bone_lengths

from .filtering import savgol, segments
from .robot_model import HIP_FRAME, SIDES, G1Kinematics
from .config import STANCE_CLEARANCE


@dataclass
class Scaling:
    """Per-segment G1/human length ratios and the standing heights they come from."""

    thigh: float
    shin: float
    upper_arm: float
    forearm: float
    leg: float                  # (G1 thigh+shin)/(human thigh+shin): horizontal travel and pelvis excursions
    human_standing_height: float
    g1_standing_height: float
    human_ankle_rest: np.ndarray  # (2,) heel (ankle joint) height with the foot flat, per side
    human_height: float         # floor to head joint, m (for reference only)

    def as_dict(self) -> dict:
        return {"thigh": self.thigh, "shin": self.shin, "upper_arm": self.upper_arm, "forearm": self.forearm,
                "leg": self.leg, "human_standing_height": self.human_standing_height,
                "g1_standing_height": self.g1_standing_height, "human_height": self.human_height}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _frame_from_yz(y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Rotation matrices (T,3,3) with lateral axis y and (orthogonalised) up axis z."""
    y = _unit(y)
    z = _unit(z - (z * y).sum(-1, keepdims=True) * y)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)



def compute_scaling(joints: np.ndarray, kin: G1Kinematics) -> Scaling:
    bl = np.median(bone_lengths(joints), axis=0)
    thigh_h = 0.5 * (bl[H["left_knee"]] + bl[H["right_knee"]])
    shin_h = 0.5 * (bl[H["left_ankle"]] + bl[H["right_ankle"]])
    upper_h = 0.5 * (bl[H["left_elbow"]] + bl[H["right_elbow"]])
    fore_h = 0.5 * (bl[H["left_wrist"]] + bl[H["right_wrist"]])
    ankle_rest = np.percentile(joints[:, [H["left_ankle"], H["right_ankle"]], 2], 5, axis=0)
    hip_drop = np.median(joints[:, H["pelvis"], 2] - joints[:, [H["left_hip"], H["right_hip"]], 2].mean(-1))
    human_standing = float(hip_drop + thigh_h + shin_h + ankle_rest.mean())
    s = kin.seg
    return Scaling(
        thigh=s["thigh"] / thigh_h, shin=s["shin"] / shin_h, upper_arm=s["upper_arm"] / upper_h,
        forearm=s["forearm"] / fore_h, leg=(s["thigh"] + s["shin"]) / (thigh_h + shin_h),
        human_standing_height=human_standing, g1_standing_height=kin.standing_pelvis_height,
        human_ankle_rest=ankle_rest,
        human_height=float(np.median(joints[:, H["head"], 2])),
    )



# --------------------------------------------------------------------------------------------------- targets
@dataclass
class Targets:
    root_pos: np.ndarray    # (T,3)
    root_rot: np.ndarray    # (T,3,3)
    torso_rot: np.ndarray   # (T,3,3)
    foot_pos: np.ndarray    # (T,2,3) ankle_roll origin
    foot_rot: np.ndarray    # (T,2,3,3)
    knee_rel: np.ndarray    # (T,2,3) knee - hip
    elbow_rel: np.ndarray   # (T,2,3) elbow - shoulder
    wrist_rel: np.ndarray   # (T,2,3) wrist - elbow
    stance: np.ndarray      # (T,2) bool

    @property
    def T(self) -> int:
        return self.root_pos.shape[0]


def _blend_offsets(raw: np.ndarray, anchor_of: np.ndarray, stance: np.ndarray) -> np.ndarray:
    """Target = anchor in stance; in swing the offset (anchor - raw) at the neighbouring stance ends is
    blended with a smoothstep, so the target is continuous and the stance foot does not move at all."""
    T = raw.shape[0]
    out = raw.copy()
    segs = segments(stance)
    if not segs:
        return out
    off = np.zeros_like(raw)
    for a, b in segs:
        off[a:b + 1] = anchor_of[a:b + 1] - raw[a:b + 1]
    # swings between, before and after stance phases
    prev_end, prev_off = None, None
    bounds = segs + [(T, T)]
    for a, b in bounds:
        lo = 0 if prev_end is None else prev_end + 1
        if a > lo:
            if prev_end is None:
                off[lo:a] = off[a]
            elif a >= T:
                off[lo:a] = prev_off
            else:
                u = smoothstep((np.arange(lo, a) - prev_end) / float(a - prev_end))
                u = u.reshape((-1,) + (1,) * (raw.ndim - 1))
                off[lo:a] = (1 - u) * prev_off + u * off[a]
        if a < T:
            prev_end, prev_off = b, off[b].copy()
    return raw + off


def build_targets(joints: np.ndarray, stance: np.ndarray, sc: Scaling, kin: G1Kinematics) -> Targets:
    j = joints
    T = j.shape[0]
    root_rot = _frame_from_yz(j[:, H["left_hip"]] - j[:, H["right_hip"]], j[:, H["spine1"]] - j[:, H["pelvis"]])
    torso_rot = _frame_from_yz(j[:, H["left_shoulder"]] - j[:, H["right_shoulder"]], j[:, H["neck"]] - j[:, H["spine1"]])
    p0 = j[0, H["pelvis"]]
    root = np.empty((T, 3))
    root[:, :2] = p0[:2] + sc.leg * (j[:, H["pelvis"], :2] - p0[:2])
    root[:, 2] = sc.g1_standing_height + sc.leg * (j[:, H["pelvis"], 2] - sc.human_standing_height)

    # G1 hip positions in the pelvis frame (zero pose), for the leg chains
    data = kin.model.createData()
    pin.framesForwardKinematics(kin.model, data, pin.neutral(kin.model))
    o = data.oMf[kin.fid(ROOT_BODY)]
    hip_off = {s: o.rotation.T @ (data.oMf[kin.fid(HIP_FRAME.format(s))].translation - o.translation) for s in SIDES}

    foot_pos = np.empty((T, 2, 3))
    foot_rot = np.empty((T, 2, 3, 3))
    knee_rel = np.empty((T, 2, 3))
    elbow_rel = np.empty((T, 2, 3))
    wrist_rel = np.empty((T, 2, 3))
    reach_z = np.empty((T, 2))
    for k, s in enumerate(SIDES):
        hip, knee, ankle, toe = (j[:, H[f"{s}_{n}"]] for n in ("hip", "knee", "ankle", "foot"))
        knee_rel[:, k] = sc.thigh * (knee - hip)
        elbow_rel[:, k] = sc.upper_arm * (j[:, H[f"{s}_elbow"]] - j[:, H[f"{s}_shoulder"]])
        wrist_rel[:, k] = sc.forearm * (j[:, H[f"{s}_wrist"]] - j[:, H[f"{s}_elbow"]])
        chain = root + root_rot @ hip_off[s] + knee_rel[:, k] + sc.shin * (ankle - knee)
        f = toe - ankle
        # heading from the foot's lateral (ankle hinge) axis, the normal of the knee-ankle-toe plane: unlike the
        # ankle->toe direction it stays defined when the foot points down at toe-off
        lat = np.cross(knee - ankle, f)
        yaw = np.unwrap(np.arctan2(-lat[:, 0], lat[:, 1]))
        pitch = np.arctan2(-f[:, 2], np.linalg.norm(f[:, :2], axis=-1))
        st = stance[:, k]
        pitch_rest = np.median(pitch[st]) if st.any() else np.median(pitch)
        ai = JOINT_NAMES.index(f"{s}_ankle_pitch_joint")
        rel_pitch = np.clip(pitch - pitch_rest, kin.lower[ai], kin.upper[ai])  # what the ankle alone can do
        raw = np.stack([chain[:, 0], chain[:, 1],
                        kin.ankle_flat_height + sc.leg * (ankle[:, 2] - sc.human_ankle_rest[k]),
                        yaw, rel_pitch], axis=1)
        anchor = np.empty_like(raw)
        for a, b in segments(st):
            anchor[a:b + 1, 0:2] = raw[a:b + 1, 0:2].mean(0)
            anchor[a:b + 1, 2] = kin.ankle_flat_height
            anchor[a:b + 1, 3] = raw[a:b + 1, 3].mean()
            anchor[a:b + 1, 4] = 0.0
        tgt = _blend_offsets(raw, anchor, st)
        R = rot_z(tgt[:, 3]) @ rot_y(tgt[:, 4])
        R[st] = rot_z(tgt[st, 3])
        # a swing foot is never placed so low that its tilted sole would go through the floor
        lowest = np.einsum("tj,pj->tp", R[:, 2, :], kin.sole_points) - kin.sole_radius
        z_min = -lowest.min(axis=1)
        # stance: sole on the floor (a hair above, so IK round-off never puts it under)
        z = np.where(st, kin.ankle_flat_height + STANCE_CLEARANCE, np.maximum(tgt[:, 2], z_min + STANCE_CLEARANCE))
        foot_pos[:, k] = np.stack([tgt[:, 0], tgt[:, 1], z], axis=1)
        foot_rot[:, k] = R
        reach_z[:, k] = z - (chain[:, 2] - root[:, 2])  # pelvis height at which this leg's chain lands on its target
    # The pelvis is never higher than both legs' chains allow (the G1's hips sit lower under its pelvis than a
    # human's): otherwise a running or striding human gives a straight-kneed robot whose feet cannot reach.
    root[:, 2] = savgol(np.minimum(root[:, 2], reach_z.min(axis=1)), 9, 3)
    return Targets(root, root_rot, torso_rot, foot_pos, foot_rot, knee_rel, elbow_rel, wrist_rel, stance.copy())
