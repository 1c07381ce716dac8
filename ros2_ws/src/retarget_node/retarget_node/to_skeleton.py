"""Back to the judge's skeleton: G1 motion (root pose + 29 joints) -> SMPL-22 joints and 263-dim features.

The style and content judges (``human_motion.eval_nets``) read HumanML3D features of the 22-joint skeleton. To ask
them about the robot's motion (a G1 reference, or what the simulated or real robot executed), the robot's links that
correspond to the skeleton's joints are placed by the forward kinematics of the retargeting's own robot model
(`robot_model.G1Kinematics`, Pinocchio) and handed to the feature extraction, which re-poses them on the canonical
skeleton's proportions (``human_motion.features.canonicalize``: bone directions kept, lengths the canonical ones).

Correspondence (`SKELETON_POINTS`): the retargeting's own key frames where the G1 has the joint (hips, knees, ankles,
shoulders, elbows, wrists: `robot_model.HIP_FRAME` ...), the pelvis body origin for the pelvis, fixed points of the
torso link for the spine, neck, collars and head (the G1's torso is one rigid link above the waist joints), and the
toe of each sole (`g1_robot.FOOT_SOLE_POINTS`, raised 25 mm to the ball-of-foot joint height) for the feet.

It lives beside the retargeting because it is its inverse and needs both the robot model and the motion library
(two independent libraries below it); the features themselves are the motion library's ``extract_features``, the
same function that makes the judges' training data.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from g1_robot import ROOT_BODY, TORSO_BODY
from human_motion import bvh as B
from human_motion import features as F
from human_motion.dataset import FPS as FEATURE_FPS
from human_motion.skeleton import DATA_RIG_BONE_LENGTHS, NUM_JOINTS, RAW_OFFSETS, SMPL22_JOINT_NAMES

from .robot_model import ANKLE_FRAME, ELBOW_FRAME, HIP_FRAME, KNEE_FRAME, SHOULDER_FRAME, WRIST_FRAME, g1_kinematics

# Rigid parts (the torso link's points, ankle -> ball of the foot) are placed so that their rest
# directions are the data rig's (its median pose over normal walks, relative to the pelvis, scaled by the G1/rig
# torso ratio 0.76); the canonical lengths then come from `DATA_RIG_BONE_LENGTHS`. The G1's torso_link origin is
# 44 mm above the pelvis origin (the waist joints), so the torso points are given from there.
TORSO_SCALE = 0.76
RIG_OFFSETS = RAW_OFFSETS * DATA_RIG_BONE_LENGTHS[:, None]  # the canonical skeleton, as offsets
assert NUM_JOINTS == len(DATA_RIG_BONE_LENGTHS)


@dataclass(frozen=True)
class Point:
    frame: str                          # Pinocchio frame (a G1 link)
    offset: tuple[float, float, float]  # in that frame (m)


def _sided(template: str, side: str, offset=(0.0, 0.0, 0.0)) -> Point:
    return Point(template.format(side), tuple(float(v) for v in offset))


def _torso(x: float, y: float, z: float) -> Point:
    """A point of the torso link, from the data rig's rest offset (x, y, z) above the pelvis."""
    s = TORSO_SCALE
    return Point(TORSO_BODY, (s * x + 0.004, s * y, s * z - 0.044))


# the hips are the G1's hip joints (so that the thighs keep their directions), and the skeleton's pelvis is placed
# between them where the rig has it: 20 deg above the hip line, as the rig's (0.064 out, 0.023 down)
PELVIS_POINT = (0.0, 0.0, -0.090)
_BALL = (0.060, 0.0, -0.075)  # ankle -> ball of the foot, the rig's direction (its 0.118 m length is imposed)

#: SMPL-22 joint -> the G1 point that stands for it (skeleton order, `human_motion.skeleton.SMPL22_JOINT_NAMES`).
SKELETON_POINTS: dict[str, Point] = {
    "pelvis": Point(ROOT_BODY, PELVIS_POINT),
    "left_hip": _sided(HIP_FRAME, "left"), "right_hip": _sided(HIP_FRAME, "right"),
    "spine1": _torso(-0.010, 0.0, 0.157),
    "left_knee": _sided(KNEE_FRAME, "left"), "right_knee": _sided(KNEE_FRAME, "right"),
    "spine2": _torso(-0.011, 0.0, 0.202),
    "left_ankle": _sided(ANKLE_FRAME, "left"), "right_ankle": _sided(ANKLE_FRAME, "right"),
    "spine3": _torso(-0.012, 0.0, 0.247),
    "left_foot": _sided(ANKLE_FRAME, "left", _BALL), "right_foot": _sided(ANKLE_FRAME, "right", _BALL),
    "neck": _torso(0.0, 0.0, 0.410),
    "left_collar": _torso(-0.006, 0.049, 0.377), "right_collar": _torso(-0.006, -0.049, 0.377),
    "head": _torso(0.008, 0.0, 0.474),
    "left_shoulder": _sided(SHOULDER_FRAME, "left"), "right_shoulder": _sided(SHOULDER_FRAME, "right"),
    "left_elbow": _sided(ELBOW_FRAME, "left"), "right_elbow": _sided(ELBOW_FRAME, "right"),
    "left_wrist": _sided(WRIST_FRAME, "left"), "right_wrist": _sided(WRIST_FRAME, "right"),
}
assert tuple(SKELETON_POINTS) == SMPL22_JOINT_NAMES


def skeleton_joints(root_pos: np.ndarray, root_quat_xyzw: np.ndarray, joints: np.ndarray,
                    points: dict[str, Point] = SKELETON_POINTS) -> np.ndarray:
    """(T, 3) pelvis positions, (T, 4) pelvis orientations (x y z w) and (T, 29) joint angles (robot table order)
    -> (T, 22, 3) SMPL-22 joint positions in the robot's world frame (REP-103: x forward, z up, metres)."""
    root_pos = np.asarray(root_pos, dtype=np.float64).reshape(-1, 3)
    quat = np.asarray(root_quat_xyzw, dtype=np.float64).reshape(-1, 4)
    q29 = np.asarray(joints, dtype=np.float64).reshape(-1, 29)
    if not (len(root_pos) == len(quat) == len(q29)):
        raise ValueError(f"root_pos, root_quat and joints differ in length: {len(root_pos)}, {len(quat)}, {len(q29)}")
    if not (np.isfinite(root_pos).all() and np.isfinite(quat).all() and np.isfinite(q29).all()):
        raise ValueError("G1 motion with non-finite values")
    kin = g1_kinematics()
    data = kin.model.createData()
    fids = [kin.fid(p.frame) for p in points.values()]
    offs = np.array([p.offset for p in points.values()])
    out = np.empty((len(q29), len(points), 3))
    for t in range(len(q29)):
        qt = quat[t] / np.linalg.norm(quat[t])
        pin.framesForwardKinematics(kin.model, data, kin.q_from(root_pos[t], qt, q29[t]))
        for k, (fid, o) in enumerate(zip(fids, offs)):
            M = data.oMf[fid]
            out[t, k] = M.translation + M.rotation @ o
    return out


def skeleton_features(root_pos: np.ndarray, root_quat_xyzw: np.ndarray, joints: np.ndarray, fps: float,
                      points: dict[str, Point] = SKELETON_POINTS) -> np.ndarray:
    """G1 motion at ``fps`` -> (T'-1, 263) HumanML3D features at the judges' 20 fps (the motion library's
    extraction, canonical proportions)."""
    j = skeleton_joints(root_pos, root_quat_xyzw, joints, points)
    j = B.resample(j, float(fps), FEATURE_FPS) if abs(float(fps) - FEATURE_FPS) > 1e-9 else j
    if len(j) < 2:
        raise ValueError(f"a G1 motion of {len(j)} frame(s) at {FEATURE_FPS:g} fps has no features")
    return F.extract_features(B.rep103_to_generator(j), RIG_OFFSETS).astype(np.float32)


def reference_features(ref) -> np.ndarray:
    """A `g1_robot.reference.G1Reference` (what the retargeting serves) -> features for the judges."""
    return skeleton_features(ref.root_position, ref.root_orientation, ref.joint_positions, ref.fps)


