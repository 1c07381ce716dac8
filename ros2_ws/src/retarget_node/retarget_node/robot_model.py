"""The G1 as Pinocchio sees it: built from the simulator's MJCF, joints mapped to the robot table BY NAME.

Also the few geometric facts the retargeter derives from that model (never restated as numbers): segment
lengths at the zero pose, the foot sole points (bottoms of the MJCF foot collision capsules) and the
standing pelvis height with straight legs.
"""
from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from g1_robot import END_EFFECTOR_BODIES, FOOT_BODIES, FOOT_SITES, JOINT_NAMES, ROOT_BODY, TORSO_BODY, mjcf_path, robot_table

# Robot points that stand for human keypoints (names of Pinocchio body frames of the MJCF).
SIDES = ("left", "right")
HIP_FRAME = "{}_hip_roll_link"        # the hip joint centre (roll/pitch axes meet near it)
KNEE_FRAME = "{}_knee_link"
ANKLE_FRAME = "{}_ankle_roll_link"    # = FOOT_BODIES
SHOULDER_FRAME = "{}_shoulder_roll_link"
ELBOW_FRAME = "{}_elbow_link"
WRIST_FRAME = "{}_wrist_yaw_link"     # wrist pitch/yaw centre (= HAND_BODIES)


def _build_pinocchio(path: str) -> pin.Model:
    """Free-flyer model from the MJCF. pin 4.x returns (model, constraints) and warns it is deprecated."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        builder = getattr(pin, "buildModelAndLegacyConstraintsFromMjcf", None)
        try:
            out = pin.buildModelFromMJCF(path, pin.JointModelFreeFlyer(), "root")
        except TypeError:  # very old signature
            out = builder(path, pin.JointModelFreeFlyer()) if builder else pin.buildModelFromMJCF(path)
    return out[0] if isinstance(out, tuple) else out


def _foot_capsules(path: str, body: str) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(end A, end B, radius) of the collision capsules of a foot body, in that body's frame, from the MJCF."""
    root = ET.parse(path).getroot()
    radius_by_class: dict[str, float] = {}
    for d in root.iter("default"):
        cls = d.get("class")
        g = d.find("geom")
        if cls and g is not None and g.get("size"):
            radius_by_class[cls] = float(g.get("size").split()[0])
    out = []
    for b in root.iter("body"):
        if b.get("name") != body:
            continue
        for g in b.findall("geom"):
            name = g.get("name") or ""
            if not name.endswith("_collision") or g.get("fromto") is None:
                continue
            ft = np.array([float(v) for v in g.get("fromto").split()])
            r = float(g.get("size").split()[0]) if g.get("size") else radius_by_class[g.get("class")]
            out.append((ft[:3], ft[3:], r))
    if not out:
        raise ValueError(f"no foot collision capsules found for {body} in {path}")
    return out


@dataclass
class G1Kinematics:
    """Pinocchio model + name maps + derived geometry. One per process (see :func:`g1_kinematics`)."""

    model: pin.Model
    q_index: np.ndarray          # (29,) Pinocchio q indices of the robot table joints (table order)
    v_index: np.ndarray          # (29,) Pinocchio v indices
    lower: np.ndarray            # (29,) table limits (from the same MJCF)
    upper: np.ndarray
    velocity_limit: np.ndarray
    default_pose: np.ndarray
    frame_ids: dict[str, int]
    sole_points: np.ndarray      # (P, 3) capsule axis end points of a foot, in the ankle_roll frame
    sole_corners: np.ndarray     # (4, 3) corners of the sole's bounding rectangle (counter-clockwise), same frame
    sole_radius: np.ndarray      # (P,) their radii
    ankle_flat_height: float     # ankle_roll origin height when the foot is flat on the floor
    standing_pelvis_height: float  # pelvis height, zero pose (straight legs), feet flat on the floor
    seg: dict[str, float]        # G1 segment lengths at the zero pose

    def fid(self, name: str) -> int:
        fid = self.frame_ids.get(name)
        if fid is None:
            if not self.model.existFrame(name):
                raise KeyError(f"Pinocchio model has no frame {name}")
            fid = self.frame_ids[name] = self.model.getFrameId(name)
        return fid

    def q_from(self, root_pos: np.ndarray, root_quat_xyzw: np.ndarray, joints: np.ndarray) -> np.ndarray:
        q = pin.neutral(self.model)
        q[:3] = root_pos
        q[3:7] = root_quat_xyzw
        q[self.q_index] = joints
        return q

    def joints_of(self, q: np.ndarray) -> np.ndarray:
        return q[..., self.q_index]


@lru_cache(maxsize=2)
def g1_kinematics(path: str | None = None) -> G1Kinematics:
    path = str(path or mjcf_path())
    model = _build_pinocchio(path)
    table = robot_table(path)
    q_index, v_index = [], []
    for j in JOINT_NAMES:
        if not model.existJointName(j):
            raise ValueError(f"Pinocchio model of {path} lacks joint {j}")
        jm = model.joints[model.getJointId(j)]
        if jm.nq != 1:
            raise ValueError(f"joint {j} is not a 1-DoF joint in the Pinocchio model")
        q_index.append(jm.idx_q)
        v_index.append(jm.idx_v)
    q_index, v_index = np.array(q_index), np.array(v_index)
    names = {ROOT_BODY, TORSO_BODY, *FOOT_BODIES, *FOOT_SITES, *END_EFFECTOR_BODIES}
    for s in SIDES:
        for f in (HIP_FRAME, KNEE_FRAME, ANKLE_FRAME, SHOULDER_FRAME, ELBOW_FRAME, WRIST_FRAME):
            names.add(f.format(s))
    frame_ids = {}
    for n in sorted(names):
        if not model.existFrame(n):
            raise ValueError(f"Pinocchio model of {path} lacks frame {n}")
        frame_ids[n] = model.getFrameId(n)

    caps = _foot_capsules(path, FOOT_BODIES[0])
    pts = np.array([p for a, b, _ in caps for p in (a, b)])
    rad = np.array([r for _, _, r in caps for _ in (0, 1)])
    ankle_flat = float(-(pts[:, 2] - rad).min())
    x0, x1 = (pts[:, 0] - rad).min(), (pts[:, 0] + rad).max()
    y0, y1 = (pts[:, 1] - rad).min(), (pts[:, 1] + rad).max()
    corners = np.array([[x0, y0, -ankle_flat], [x1, y0, -ankle_flat], [x1, y1, -ankle_flat], [x0, y1, -ankle_flat]])

    data = model.createData()
    q0 = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q0)
    P = lambda n: data.oMf[frame_ids[n]].translation.copy()  # noqa: E731
    L = "left"
    seg = {
        "thigh": float(np.linalg.norm(P(KNEE_FRAME.format(L)) - P(HIP_FRAME.format(L)))),
        "shin": float(np.linalg.norm(P(ANKLE_FRAME.format(L)) - P(KNEE_FRAME.format(L)))),
        "upper_arm": float(np.linalg.norm(P(ELBOW_FRAME.format(L)) - P(SHOULDER_FRAME.format(L)))),
        "forearm": float(np.linalg.norm(P(WRIST_FRAME.format(L)) - P(ELBOW_FRAME.format(L)))),
        "hip_width": float(np.linalg.norm(P(HIP_FRAME.format("left")) - P(HIP_FRAME.format("right")))),
        "shoulder_width": float(np.linalg.norm(P(SHOULDER_FRAME.format("left")) - P(SHOULDER_FRAME.format("right")))),
        "pelvis_to_shoulder_z": float(P(SHOULDER_FRAME.format(L))[2] - P(ROOT_BODY)[2]),
    }
    standing = float(P(ROOT_BODY)[2] - P(ANKLE_FRAME.format(L))[2] + ankle_flat)
    seg["leg"] = standing
    return G1Kinematics(
        model=model, q_index=q_index, v_index=v_index, lower=table.lower.copy(), upper=table.upper.copy(),
        velocity_limit=table.velocity_limit.copy(), default_pose=table.default_pose.copy(), frame_ids=frame_ids,
        sole_points=pts, sole_corners=corners, sole_radius=rad, ankle_flat_height=ankle_flat, standing_pelvis_height=standing, seg=seg,
    )


def sole_min_z(kin: G1Kinematics, R: np.ndarray, p: np.ndarray) -> float:
    """Lowest point of a foot's collision capsules for ankle frame rotation R, position p (world)."""
    z = p[2] + kin.sole_points @ R[2] - kin.sole_radius
    return float(z.min())


@dataclass(frozen=True)
class Capsule:
    name: str
    body: str
    a: np.ndarray      # segment end points in the body frame (equal for a sphere)
    b: np.ndarray
    radius: float


@lru_cache(maxsize=1)
def collision_capsules() -> dict[str, Capsule]:
    """Capsule/sphere collision geoms of the simulator's MuJoCo model (g1_robot.model), by geom name."""
    import mujoco

    from g1_robot.model import ModelConfig, build_model

    m = build_model(ModelConfig(visual_meshes=False))
    out = {}
    for g in range(m.ngeom):
        if not (m.geom_contype[g] or m.geom_conaffinity[g]) or m.geom_bodyid[g] == 0:
            continue
        t = int(m.geom_type[g])
        if t not in (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE)):
            continue
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.geom_quat[g])
        axis = R.reshape(3, 3)[:, 2]
        half = float(m.geom_size[g][1]) if t == int(mujoco.mjtGeom.mjGEOM_CAPSULE) else 0.0
        c = m.geom_pos[g].copy()
        out[m.geom(g).name] = Capsule(m.geom(g).name, m.body(m.geom_bodyid[g]).name, c - half * axis, c + half * axis,
                                      float(m.geom_size[g][0]))
    return out


def segment_closest(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points between segments p1-q1 and p2-q2 (Ericson, Real-Time Collision Detection 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    if a <= 1e-12 and e <= 1e-12:
        return p1, p2
    if a <= 1e-12:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = d1 @ r
        if e <= 1e-12:
            t, s = 0.0, min(max(-c / a, 0.0), 1.0)
        else:
            b = d1 @ d2
            den = a * e - b * b
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > 1e-12 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t, s = 0.0, min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    return p1 + d1 * s, p2 + d2 * t


def segment_closest_batch(p1, q1, p2, q2) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`segment_closest` over (N, 3) arrays of segments."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    a_ = np.maximum(a, 1e-12)
    e_ = np.maximum(e, 1e-12)
    den = a * e - b * b
    s = np.where(den > 1e-12, np.clip((b * f - c * e) / np.maximum(den, 1e-12), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_
    lo, hi = t < 0.0, t > 1.0
    s = np.where(lo, np.clip(-c / a_, 0.0, 1.0), np.where(hi, np.clip((b - c) / a_, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments (spheres)
    pa_pt, pb_pt = a <= 1e-12, e <= 1e-12
    s = np.where(pa_pt, 0.0, s)
    t = np.where(pa_pt & ~pb_pt, np.clip(f / e_, 0.0, 1.0), t)
    s = np.where(pb_pt & ~pa_pt, np.clip(-c / a_, 0.0, 1.0), s)
    t = np.where(pb_pt, 0.0, t)
    return p1 + d1 * s[:, None], p2 + d2 * t[:, None]
