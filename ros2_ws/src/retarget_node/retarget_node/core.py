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
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from g1_robot import END_EFFECTOR_BODIES, FOOT_SITES, JOINT_NAMES, ROOT_BODY, TORSO_BODY
from style_gen_node.motion import bvh as _bvh
from style_gen_node.motion import metrics as _metrics
from style_gen_node.motion.skeleton import JOINT_INDEX as H, NUM_JOINTS as H_JOINTS, bone_lengths

from .filtering import clean_mask, savgol, segments, smoothstep
from .robot_model import (ANKLE_FRAME, ELBOW_FRAME, HIP_FRAME, KNEE_FRAME, SHOULDER_FRAME, SIDES, WRIST_FRAME,
                          G1Kinematics, collision_capsules, g1_kinematics, segment_closest_batch, sole_min_z)

# Self-collision avoidance in the IK: the arm's distal capsules against the legs, pelvis and torso and against
# the other arm (the pairs that collide when human arms swing close to the body; MuJoCo geom names).
_ARM_PARTS = ("{}_hand_collision", "{}_wrist_collision")
_BODY_PARTS = ("left_hip_collision", "right_hip_collision", "left_thigh_collision", "right_thigh_collision",
               "pelvis_collision", "torso_collision")


def avoidance_pairs() -> list[tuple[str, str]]:
    pairs = []
    for s in SIDES:
        for a in _ARM_PARTS:
            pairs += [(a.format(s), b) for b in _BODY_PARTS]
    pairs += [(a.format("left"), b.format("right")) for a in _ARM_PARTS for b in _ARM_PARTS]
    return pairs

REFERENCE_FPS = 30.0  # paper: the robot reference is 30 Hz
STANCE_CLEARANCE = 3e-4  # m between a stance sole and the floor in the targets
FLOOR_ACTIVATION = 0.02  # m: a foot whose sole is this close to the floor gets 'stay above' inequalities


class RetargetError(ValueError):
    """The input motion cannot be retargeted; the message says why."""


@dataclass(frozen=True)
class RetargetConfig:
    fps: float = REFERENCE_FPS
    min_frames: int = 8                 # at the output rate
    smooth_window: int = 9              # Savitzky-Golay on the 30 Hz keypoints (~5 Hz cut-off)
    smooth_order: int = 3
    contact_height: float = 0.05        # paper contact rule (m, m per frame at 30 Hz)
    contact_displacement: float = 0.02
    first_iters: int = 60
    max_iters: int = 3
    tol: float = 4e-3                   # stop when the largest step component is below this (rad or m)
    damping: float = 1e-3
    max_step: float = 0.2               # trust region per iteration (rad) on joints
    # task weights (residual multipliers; metres ~ radians)
    w_foot_stance: float = 10.0
    w_foot_swing: float = 4.0
    w_foot_rot_stance: float = 3.0
    w_foot_rot_swing: float = 0.1
    w_root_xy: float = 3.0
    w_root_z: float = 1.0
    w_root_rot: float = 2.0
    w_torso_rot: float = 1.5
    w_knee: float = 1.0
    w_elbow: float = 1.5
    w_wrist: float = 1.0
    w_posture: float = 0.03             # every joint towards the default pose
    w_posture_wrist: float = 0.4        # wrist joints: unobserved (no hands in SMPL-22)
    w_posture_hip: float = 0.15         # hip roll/yaw: keeps the legs on the natural IK branch
    w_temporal: float = 0.15            # joints towards the previous frame's solution
    penetration_tol: float = 1e-3       # a foot deeper than this is lifted and re-solved
    w_collision: float = 30.0           # penalty weight of violated (linearised) self-collision inequalities
    collision_activation: float = 0.05  # pairs closer than margin + this get a linearised inequality
    relinearize_avoidance: bool = True  # re-linearise after a step in which an avoidance inequality was active
    collision_margin: float = 0.01     # m of clearance kept between avoided capsules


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


def _rz(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros(yaw.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def _ry(pitch: np.ndarray) -> np.ndarray:
    c, s = np.cos(pitch), np.sin(pitch)
    R = np.zeros(pitch.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2], R[..., 1, 1] = c, s, -s, c, 1.0
    return R


# --------------------------------------------------------------------------------------------------- input
def check_human_joints(joints: np.ndarray, fps: float, cfg: RetargetConfig = RetargetConfig()) -> np.ndarray:
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 3 or j.shape[1:] != (H_JOINTS, 3):
        raise RetargetError(f"expected SMPL-22 joint positions of shape (T, {H_JOINTS}, 3), got {j.shape}")
    if not (math.isfinite(fps) and fps > 0):
        raise RetargetError(f"fps must be positive and finite, got {fps}")
    if not np.isfinite(j).all():
        t = int(np.argwhere(~np.isfinite(j))[0, 0])
        raise RetargetError(f"joint positions contain NaN or infinite values (first at frame {t})")
    duration = (j.shape[0] - 1) / fps
    n_out = int(math.floor(duration * cfg.fps + 1e-9)) + 1
    if j.shape[0] < 2 or n_out < cfg.min_frames:
        raise RetargetError(f"too few frames: {j.shape[0]} at {fps:g} fps gives {n_out} frames at {cfg.fps:g} Hz, "
                            f"need at least {cfg.min_frames}")
    legs = np.median(bone_lengths(j)[:, [H["left_knee"], H["left_ankle"]]].sum(-1))
    height = np.median(j[:, H["head"], 2] - j[:, [H["left_foot"], H["right_foot"]], 2].min(-1))
    if not (0.3 < legs < 1.6) or not (0.5 < height < 2.6):
        raise RetargetError(f"implausible human proportions (leg {legs:.3f} m, head height {height:.3f} m): positions must "
                            "be metres in REP-103 (z up) on the SMPL-22 skeleton")
    return j


def human_contacts(joints: np.ndarray, cfg: RetargetConfig = RetargetConfig()) -> np.ndarray:
    """(T, 2) stance masks [left, right] at the reference rate: the paper's contact rule (metrics.contact_frames)
    on the toe joints, or on the heel (ankle joint measured from its flat-foot height), then cleaned."""
    toes = joints[:, [H["left_foot"], H["right_foot"]]]
    ankles = joints[:, [H["left_ankle"], H["right_ankle"]]].copy()
    ankles[..., 2] -= np.percentile(ankles[..., 2], 5, axis=0)
    c = (_metrics.contact_frames(toes, "z", cfg.contact_height, cfg.contact_displacement)
         | _metrics.contact_frames(ankles, "z", cfg.contact_height, cfg.contact_displacement))
    if c.shape[0] > 1:
        c[0] = c[1]  # the rule defines no contact for frame 0
    return np.stack([clean_mask(c[:, k]) for k in range(2)], axis=1)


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
        R = _rz(tgt[:, 3]) @ _ry(tgt[:, 4])
        R[st] = _rz(tgt[st, 3])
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


# --------------------------------------------------------------------------------------------------- IK
def box_qp(H_: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_iter: int = 30) -> np.ndarray:
    """min 0.5 x'Hx - g'x  s.t. lo <= x <= hi (H positive definite), primal active set."""
    x = np.linalg.solve(H_, g)
    if np.all(x >= lo) and np.all(x <= hi):
        return x
    n = g.size
    fixed = np.zeros(n, dtype=bool)
    xf = np.zeros(n)
    for _ in range(max_iter):
        viol_lo, viol_hi = (x < lo - 1e-12) & ~fixed, (x > hi + 1e-12) & ~fixed
        if viol_lo.any() or viol_hi.any():
            # fix the worst violation only (monotone progress)
            r = np.where(viol_lo, lo - x, 0.0) + np.where(viol_hi, x - hi, 0.0)
            i = int(np.argmax(r))
            fixed[i] = True
            xf[i] = lo[i] if viol_lo[i] else hi[i]
        else:
            grad = H_ @ x - g
            release = fixed & (((xf <= lo) & (grad < -1e-10)) | ((xf >= hi) & (grad > 1e-10)))
            if not release.any():
                return x
            fixed[int(np.argmax(np.abs(grad) * release))] = False
        free = ~fixed
        x = xf.copy()
        if free.any():
            x[free] = np.linalg.solve(H_[np.ix_(free, free)], g[free] - H_[np.ix_(free, fixed)] @ xf[fixed])
    return np.clip(x, lo, hi)


RESIDUAL_NAMES = ("root", "left_foot", "right_foot", "left_knee", "right_knee", "left_elbow", "right_elbow",
                  "left_wrist", "right_wrist")


class IKSolver:
    """Weighted DLS over the G1 keypoints with joint limits as box constraints on every step."""

    def __init__(self, kin: G1Kinematics, cfg: RetargetConfig = RetargetConfig()):
        self.kin, self.cfg = kin, cfg
        self.model = kin.model
        self.data = kin.model.createData()
        nv = kin.model.nv
        self.nv = nv
        f = kin.fid
        self.f_root, self.f_torso = f(ROOT_BODY), f(TORSO_BODY)
        self.f_hip = [f(HIP_FRAME.format(s)) for s in SIDES]
        self.f_knee = [f(KNEE_FRAME.format(s)) for s in SIDES]
        self.f_ankle = [f(ANKLE_FRAME.format(s)) for s in SIDES]
        self.f_sh = [f(SHOULDER_FRAME.format(s)) for s in SIDES]
        self.f_elb = [f(ELBOW_FRAME.format(s)) for s in SIDES]
        self.f_wr = [f(WRIST_FRAME.format(s)) for s in SIDES]
        self.f_ee = [f(n) for n in END_EFFECTOR_BODIES]
        self.f_site = [f(n) for n in FOOT_SITES]
        wp = np.full(len(JOINT_NAMES), cfg.w_posture)
        for i, n in enumerate(JOINT_NAMES):
            if "wrist" in n:
                wp[i] = cfg.w_posture_wrist
            elif "hip_roll" in n or "hip_yaw" in n:
                wp[i] = cfg.w_posture_hip
        self.P = np.zeros(nv)
        self.P[kin.v_index] = wp ** 2
        self.Pt = np.zeros(nv)
        self.Pt[kin.v_index] = cfg.w_temporal ** 2
        self.Hreg = np.diag(self.P + self.Pt + cfg.damping)
        self.q_prev = kin.default_pose.copy()
        self._avoid = None
        self._avoid_active = False
        self.w_root = np.array([cfg.w_root_xy, cfg.w_root_xy, cfg.w_root_z])
        self.q_default = kin.default_pose
        self.lo = np.full(nv, -np.inf)
        self.hi = np.full(nv, np.inf)
        self.rows = 3 + 3 + 3 + 6 + 6 + 6 + 6 + 6
        caps = collision_capsules()
        names = sorted({n for p in avoidance_pairs() for n in p})
        self.cap_names = names
        self.cap_frames = [f(caps[n].body) for n in names]
        self.cap_a = np.array([caps[n].a for n in names])
        self.cap_b = np.array([caps[n].b for n in names])
        self.cap_r = np.array([caps[n].radius for n in names])
        self.cap_half = 0.5 * np.linalg.norm(self.cap_b - self.cap_a, axis=1)
        ix = {n: i for i, n in enumerate(names)}
        self.pair_i = np.array([ix[a] for a, _ in avoidance_pairs()])
        self.pair_j = np.array([ix[b] for _, b in avoidance_pairs()])
        self.pair_dmin = self.cap_r[self.pair_i] + self.cap_r[self.pair_j] + cfg.collision_margin
        self.pair_reach = self.pair_dmin + self.cap_half[self.pair_i] + self.cap_half[self.pair_j]
        self.A = np.zeros((self.rows, nv))
        self.b = np.zeros(self.rows)

    def initial_q(self, tg: Targets) -> np.ndarray:
        R = tg.root_rot[0]
        yaw = math.atan2(R[1, 0], R[0, 0])
        quat = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, 0.0, yaw)).coeffs()  # x y z w
        return self.kin.q_from(tg.root_pos[0], quat, self.q_default)

    def _jac(self, fid: int) -> np.ndarray:
        return pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)

    def step(self, q: np.ndarray, tg: Targets, t: int, foot_lift: np.ndarray) -> tuple[np.ndarray, float]:
        m, d, cfg, A, b = self.model, self.data, self.cfg, self.A, self.b
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        oMf = d.oMf
        cache: dict[int, np.ndarray] = {}

        def jac(fid: int) -> np.ndarray:
            J = cache.get(fid)
            if J is None:
                J = cache[fid] = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            return J

        r = 0
        # root position / orientation
        J = jac(self.f_root)
        w = self.w_root
        A[r:r + 3] = w[:, None] * J[:3]
        b[r:r + 3] = w * (tg.root_pos[t] - oMf[self.f_root].translation)
        r += 3
        A[r:r + 3] = cfg.w_root_rot * J[3:]
        b[r:r + 3] = cfg.w_root_rot * pin.log3(tg.root_rot[t] @ oMf[self.f_root].rotation.T)
        r += 3
        J = jac(self.f_torso)
        A[r:r + 3] = cfg.w_torso_rot * J[3:]
        b[r:r + 3] = cfg.w_torso_rot * pin.log3(tg.torso_rot[t] @ oMf[self.f_torso].rotation.T)
        r += 3
        for k in range(2):
            st = tg.stance[t, k]
            wpos = cfg.w_foot_stance if st else cfg.w_foot_swing
            wrot = cfg.w_foot_rot_stance if st else cfg.w_foot_rot_swing
            J = jac(self.f_ankle[k])
            M = oMf[self.f_ankle[k]]
            p_t = tg.foot_pos[t, k].copy()
            p_t[2] += foot_lift[k]
            A[r:r + 3] = wpos * J[:3]
            b[r:r + 3] = wpos * (p_t - M.translation)
            A[r + 3:r + 6] = wrot * J[3:]
            b[r + 3:r + 6] = wrot * pin.log3(tg.foot_rot[t, k] @ M.rotation.T)
            r += 6
        for parents, children, rel, wgt in ((self.f_hip, self.f_knee, tg.knee_rel, cfg.w_knee),
                                            (self.f_sh, self.f_elb, tg.elbow_rel, cfg.w_elbow),
                                            (self.f_elb, self.f_wr, tg.wrist_rel, cfg.w_wrist)):
            for k in range(2):
                Jc, Jp = jac(children[k]), jac(parents[k])
                A[r:r + 3] = wgt * (Jc[:3] - Jp[:3])
                b[r:r + 3] = wgt * (rel[t, k] - (oMf[children[k]].translation - oMf[parents[k]].translation))
                r += 3
        Hm = A.T @ A + self.Hreg
        g = A.T @ b
        qj = q[self.kin.q_index]
        vi = self.kin.v_index
        g[vi] += self.P[vi] * (self.q_default - qj) + self.Pt[vi] * (self.q_prev - qj)
        lo, hi = self.lo, self.hi
        lo[self.kin.v_index] = np.maximum(self.kin.lower - qj, -cfg.max_step)
        hi[self.kin.v_index] = np.minimum(self.kin.upper - qj, cfg.max_step)
        dq = box_qp(Hm, g, lo, hi)
        # avoidance inequalities: linearised at the frame's first step and shifted by the motion made since
        # (G (dq_so_far + dq) >= h0); re-linearised at the next step only after one of them was active
        if self._avoid is None or (self._avoid_active and cfg.relinearize_avoidance):
            self._avoid = (q.copy(), self._avoidance_rows(oMf, jac))
            self._avoid_active = False
        q0, lin = self._avoid
        extra = None
        n_avoid = 0 if lin is None else len(lin[1])
        if lin is not None:
            extra = (lin[0], lin[1] - lin[0] @ pin.difference(m, q0, q))
        floor = self._floor_rows(oMf, jac)
        if floor is not None:
            extra = floor if extra is None else (np.vstack([extra[0], floor[0]]), np.concatenate([extra[1], floor[1]]))
        if extra is not None:
            # linearised inequalities G dq >= h (distance stays above the margin); the violated ones become stiff
            # equality-like penalty rows and the step is solved again (penalty active set, no chattering)
            G, h = extra
            active = np.zeros(len(h), dtype=bool)
            w2 = cfg.w_collision ** 2
            for _ in range(4):
                viol = (G @ dq < h - 1e-4) & ~active
                if not viol.any():
                    break
                active |= viol
                if active[:n_avoid].any():
                    self._avoid_active = True
                Ga, ha = G[active], h[active]
                dq = box_qp(Hm + w2 * Ga.T @ Ga, g + w2 * Ga.T @ ha, lo, hi)
        q_new = pin.integrate(m, q, dq)
        # integrate is exact for the 1-DoF joints; keep them inside the box against round-off
        q_new[self.kin.q_index] = np.clip(q_new[self.kin.q_index], self.kin.lower, self.kin.upper)
        return q_new, float(np.abs(dq).max())

    def _floor_rows(self, oMf, jac):
        """Linearised 'sole above the floor' inequalities for the two lowest sole points of a foot near the floor."""
        rows, rhs = [], []
        kin = self.kin
        for f in self.f_ankle:
            M = oMf[f]
            z = M.translation[2] + kin.sole_points @ M.rotation[2] - kin.sole_radius
            low = np.argsort(z)[:2]
            if z[low[0]] > FLOOR_ACTIVATION:
                continue
            J = jac(f)
            for p in low:
                r = M.rotation @ kin.sole_points[p]
                rows.append(J[2] - (pin.skew(r) @ J[3:])[2])
                rhs.append(STANCE_CLEARANCE * 0.5 - z[p])
        if not rows:
            return None
        return np.array(rows), np.array(rhs)

    def _avoidance_rows(self, oMf, jac):
        Ms = [oMf[fid] for fid in self.cap_frames]
        Rs = np.array([M.rotation for M in Ms])
        ps = np.array([M.translation for M in Ms])
        A0 = ps + np.einsum("kij,kj->ki", Rs, self.cap_a)
        A1 = ps + np.einsum("kij,kj->ki", Rs, self.cap_b)
        i, j = self.pair_i, self.pair_j
        PA, PB = segment_closest_batch(A0[i], A1[i], A0[j], A1[j])
        V = PA - PB
        dist = np.linalg.norm(V, axis=1)
        close = np.flatnonzero(dist < self.pair_dmin + self.cfg.collision_activation)
        if close.size == 0:
            return None
        rows = np.empty((close.size, self.nv))
        rhs = self.pair_dmin[close] - dist[close]
        for r, k in enumerate(close):
            n = V[k] / dist[k] if dist[k] > 1e-9 else np.array([0.0, 0.0, 1.0])
            a, b = i[k], j[k]
            Ja, Jb = jac(self.cap_frames[a]), jac(self.cap_frames[b])
            Jpa = Ja[:3] - pin.skew(PA[k] - ps[a]) @ Ja[3:]
            Jpb = Jb[:3] - pin.skew(PB[k] - ps[b]) @ Jb[3:]
            rows[r] = n @ (Jpa - Jpb)
        return rows, rhs

    def evaluate(self, q: np.ndarray, tg: Targets, t: int) -> dict:
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q)
        pin.updateFramePlacements(m, d)
        oMf = d.oMf
        P = lambda f: oMf[f].translation  # noqa: E731
        err = np.array([
            tg.root_pos[t] - P(self.f_root),
            tg.foot_pos[t, 0] - P(self.f_ankle[0]), tg.foot_pos[t, 1] - P(self.f_ankle[1]),
            tg.knee_rel[t, 0] - (P(self.f_knee[0]) - P(self.f_hip[0])), tg.knee_rel[t, 1] - (P(self.f_knee[1]) - P(self.f_hip[1])),
            tg.elbow_rel[t, 0] - (P(self.f_elb[0]) - P(self.f_sh[0])), tg.elbow_rel[t, 1] - (P(self.f_elb[1]) - P(self.f_sh[1])),
            tg.wrist_rel[t, 0] - (P(self.f_wr[0]) - P(self.f_elb[0])), tg.wrist_rel[t, 1] - (P(self.f_wr[1]) - P(self.f_elb[1])),
        ])
        res = np.sqrt(np.einsum("ij,ij->i", err, err))
        sole = np.array([sole_min_z(self.kin, oMf[f].rotation, oMf[f].translation) for f in self.f_ankle])
        return {
            "residual": res, "sole_min_z": sole,
            "ee": np.array([oMf[f].translation for f in self.f_ee]),
            "sites": np.array([oMf[f].translation for f in self.f_site]),
            "com": pin.centerOfMass(m, d, q, False).copy(),
        }

    def solve(self, tg: Targets) -> tuple[np.ndarray, dict]:
        cfg = self.cfg
        T = tg.T
        qs = np.empty((T, self.model.nq))
        out = {"residual": np.empty((T, len(RESIDUAL_NAMES))), "sole_min_z": np.empty((T, 2)),
               "ee": np.empty((T, len(self.f_ee), 3)), "sites": np.empty((T, 2, 3)), "com": np.empty((T, 3)),
               "iterations": np.zeros(T, dtype=np.int32)}
        q = self.initial_q(tg)
        no_lift = np.zeros(2)
        for t in range(T):
            self.q_prev = q[self.kin.q_index].copy()
            self._avoid = None
            if t >= 2:  # warm start: constant-velocity prediction from the last two solutions
                q = pin.integrate(self.model, q, pin.difference(self.model, qs[t - 2], q))
                qj = q[self.kin.q_index]
                q[self.kin.q_index] = np.clip(qj, self.kin.lower, self.kin.upper)
            iters = cfg.first_iters if t == 0 else cfg.max_iters
            n = 0
            for n in range(1, iters + 1):
                q, dmax = self.step(q, tg, t, no_lift)
                if dmax < cfg.tol:
                    break
            ev = self.evaluate(q, tg, t)
            lift = np.zeros(2)
            for _ in range(3):  # a foot that still dips under the floor is lifted and re-solved
                deficit = -ev["sole_min_z"] - cfg.penetration_tol
                if not (deficit > 0).any():
                    break
                lift += np.maximum(deficit + cfg.penetration_tol, 0.0)
                for _ in range(2):
                    q, _ = self.step(q, tg, t, lift)
                    n += 1
                ev = self.evaluate(q, tg, t)
            qs[t] = q
            for key in ("residual", "sole_min_z", "ee", "sites", "com"):
                out[key][t] = ev[key]
            out["iterations"][t] = n
        return qs, out


# --------------------------------------------------------------------------------------------------- output
@dataclass
class G1Reference:
    """A G1 reference, arrays with time on axis 0, mirroring style_msgs/RobotReference (REP-103, quats x y z w)."""

    fps: float
    root_position: np.ndarray            # (T,3)
    root_orientation: np.ndarray         # (T,4) x y z w
    joint_positions: np.ndarray          # (T,29) robot table order
    joint_velocities: np.ndarray         # (T,29)
    root_linear_velocity_b: np.ndarray   # (T,3)
    root_angular_velocity_b: np.ndarray  # (T,3), z = yaw rate in the root frame
    foot_contacts: np.ndarray            # (T,2) uint8 [left, right]
    end_effector_positions: np.ndarray   # (T,K,3)
    joint_names: tuple[str, ...] = JOINT_NAMES
    end_effector_names: tuple[str, ...] = END_EFFECTOR_BODIES
    yaw_rate: np.ndarray | None = None   # (T,) world heading rate, rad/s
    reference_id: str = ""
    source_motion_id: str = ""
    feasibility: object | None = None    # feasibility.FeasibilityResult
    extras: dict = field(default_factory=dict)  # diagnostics: foot sites, sole heights, CoM, IK residuals, ...
    info: dict = field(default_factory=dict)    # scaling, timings, limit violations

    @property
    def num_frames(self) -> int:
        return int(self.joint_positions.shape[0])

    _ARRAYS = ("root_position", "root_orientation", "joint_positions", "joint_velocities", "root_linear_velocity_b",
               "root_angular_velocity_b", "foot_contacts", "end_effector_positions", "yaw_rate")

    def save(self, path) -> None:
        import json

        arrays = {k: getattr(self, k) for k in self._ARRAYS if getattr(self, k) is not None}
        arrays.update({f"extra_{k}": v for k, v in self.extras.items()})
        meta = {"fps": self.fps, "joint_names": list(self.joint_names), "end_effector_names": list(self.end_effector_names),
                "reference_id": self.reference_id, "source_motion_id": self.source_motion_id, "info": self.info,
                "feasibility": self.feasibility.as_dict() if self.feasibility is not None else None}
        np.savez_compressed(path, meta=np.array(json.dumps(meta, default=_json_default)), **arrays)

    @classmethod
    def load(cls, path) -> "G1Reference":
        import json

        from .feasibility import FeasibilityResult

        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in cls._ARRAYS if k in z}
            extras = {k[len("extra_"):]: z[k] for k in z.files if k.startswith("extra_")}
        feas = FeasibilityResult.from_dict(meta["feasibility"]) if meta.get("feasibility") else None
        return cls(fps=meta["fps"], joint_names=tuple(meta["joint_names"]),
                   end_effector_names=tuple(meta["end_effector_names"]), reference_id=meta["reference_id"],
                   source_motion_id=meta["source_motion_id"], feasibility=feas, extras=extras, info=meta["info"],
                   **arrays)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(type(o))


def derive(qs: np.ndarray, kin: G1Kinematics, fps: float) -> dict:
    """Velocities from the pose trajectory (central differences)."""
    T = qs.shape[0]
    dt = 1.0 / fps
    joints = qs[:, kin.q_index]
    quat = qs[:, 3:7].copy()
    for t in range(1, T):  # sign continuity
        if np.dot(quat[t], quat[t - 1]) < 0:
            quat[t] = -quat[t]
    R = np.array([pin.Quaternion(np.asarray(x, dtype=np.float64)).toRotationMatrix() for x in quat])
    pos = qs[:, :3]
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


def prepare_human(joints: np.ndarray, fps: float, cfg: RetargetConfig = RetargetConfig()) -> tuple[np.ndarray, np.ndarray, dict]:
    """Checked, floored, 30 Hz (raw) and smoothed copies of the human joints, plus notes."""
    j = check_human_joints(joints, fps, cfg).copy()
    floor = float(j[:, [H["left_foot"], H["right_foot"]], 2].min())
    j[..., 2] -= floor
    j30 = _bvh.resample(j, fps, cfg.fps) if abs(fps - cfg.fps) > 1e-6 else j
    smooth = savgol(j30, cfg.smooth_window, cfg.smooth_order)
    return j30, smooth, {"floor_shift_m": -floor, "source_fps": float(fps)}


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


def load_bvh_rep103(path, mapping: str = "bandai_namco") -> tuple[np.ndarray, float]:
    """A BVH clip as SMPL-22 REP-103 joints at the reference rate."""
    j = _bvh.load_bvh_smpl22(path, mapping=mapping, target_fps=REFERENCE_FPS)
    return _bvh.generator_to_rep103(j), REFERENCE_FPS


def human_metrics(ref: G1Reference) -> dict:
    """Figures of SPEC/issue 5 for one reference: foot FSF (G1 vs human), penetration, smoothness, residuals."""
    fps = ref.fps
    human = ref.extras["human_joints_raw"].astype(np.float64)
    sites = ref.extras["foot_sites"]
    res = ref.extras["ik_residual"]
    return {
        "frames": ref.num_frames,
        "joint_limit_violations": int(ref.info["joint_limit_violations"]),
        "fsf_g1": _metrics.fsf(sites, fps, "z", foot_indices=None),
        "fsf_human": _metrics.fsf(human, fps, "z"),
        "max_foot_penetration_m": float(max(0.0, -ref.extras["sole_min_z"].min())),
        "a_pos": _metrics.a_pos(ref.joint_positions, fps),
        "j_pos": _metrics.j_pos(ref.joint_positions, fps),
        "mean_keypoint_error_m": float(res.mean()),
        "mean_foot_error_m": float(res[:, 1:3].mean()),
        "max_ik_residual_m": float(res.max()),
    }
