"""Infeasibility filter for G1 references, with reasons (paper: non-executable motions filtered, PHC protocol).

Checks: joint limits, joint speed against the motor velocity limits, self-collision between non-adjacent links
(the simulator's MuJoCo model), balance (far outside the support polygon for too long: by default the
cart-table zero-moment point computed from the CoM motion, because the static ground-projected CoM leaves
the support polygon in every normal run and brisk walk; balance_point="com" gives the static rule; a frame
with no foot on the floor is unbalanced either way, so long flights fail while a run's short ones pass),
IK residual and foot penetration. A rejected reference is reported with every failed check, never dropped.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from g1_robot import FOOT_BODIES, JOINT_NAMES, robot_table
from g1_robot.reference import FeasibilityResult

REASON_CODES = ("joint_limits", "joint_speed", "self_collision", "balance", "ik_residual", "foot_penetration")


@dataclass(frozen=True)
class FilterConfig:
    max_speed_ratio: float = 1.0           # |qdot| / motor velocity limit
    collision_depth: float = 0.002         # a self-contact deeper than this (m) counts
    max_self_collision_frames: int = 2     # more frames than this -> rejected
    support_margin: float = 0.05           # CoM/ZMP more than this outside the support polygon is "unbalanced"
    # "zmp": a frame is unbalanced when neither the cart-table ZMP (from the CoM motion) nor the ground-projected
    # CoM is within the margin of the support polygon; "com": the static rule alone
    balance_point: str = "zmp"
    support_contact_height: float = 0.01   # a foot whose sole is this close to the floor supports
    max_unbalanced_s: float = 0.5          # longest tolerated unbalanced stretch (flight phases of a run pass)
    max_ik_residual_primary: float = 0.10  # m, root and feet (the keypoints the IK weights first)
    max_ik_residual: float = 0.25          # m, any keypoint (arms and knees yield to feet, limits and collisions)
    max_penetration: float = 0.01          # m


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise) of 2-D points, monotone chain."""
    p = np.unique(np.round(points, 9), axis=0)
    if len(p) < 3:
        return p
    p = p[np.lexsort((p[:, 1], p[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for pt in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], pt) <= 0:
            lower.pop()
        lower.append(pt)
    for pt in p[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], pt) <= 0:
            upper.pop()
        upper.append(pt)
    return np.array(lower[:-1] + upper[:-1])


def distance_outside(poly: np.ndarray, x: np.ndarray) -> float:
    """0 inside the convex polygon (CCW), else the distance to it."""
    if len(poly) == 0:
        return np.inf
    x = np.asarray(x, dtype=np.float64)
    if len(poly) == 1:
        return float(np.linalg.norm(x - poly[0]))
    a = poly
    e = np.roll(poly, -1, axis=0) - a
    w = x - a
    if len(poly) >= 3 and np.all(e[:, 0] * w[:, 1] - e[:, 1] * w[:, 0] >= 0):
        return 0.0
    u = np.clip(np.einsum("ij,ij->i", w, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(w - u[:, None] * e, axis=1).min())


def _longest_run(mask: np.ndarray) -> int:
    best = cur = 0
    for v in mask:
        cur = cur + 1 if v else 0
        best = max(best, cur)
    return best


class FeasibilityChecker:
    """Holds the MuJoCo model (built once per process) and runs every check on a G1Reference."""

    def __init__(self, cfg: FilterConfig = FilterConfig()):
        from g1_robot.model import FLOOR_GEOM, ModelConfig, build_model

        from .robot_model import g1_kinematics

        self.cfg = cfg
        self.model = build_model(ModelConfig(visual_meshes=False, self_collision=True))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.qadr = np.array([m.joint(j).qposadr[0] for j in JOINT_NAMES])
        self.floor = m.geom(FLOOR_GEOM).id
        self.feet = [m.body(b).id for b in FOOT_BODIES]
        self.table = robot_table()
        kin = g1_kinematics()
        self.sole_points = kin.sole_points
        self.sole_radius = kin.sole_radius
        self.sole_corners = kin.sole_corners
        parent = m.body_parentid
        self.adjacent = {(int(b), int(parent[b])) for b in range(m.nbody)} | {(int(parent[b]), int(b)) for b in range(m.nbody)}

    def check(self, ref) -> FeasibilityResult:
        cfg, m, d = self.cfg, self.model, self.data
        T = ref.num_frames
        res = FeasibilityResult()
        q = np.asarray(ref.joint_positions, dtype=np.float64)
        names = list(ref.joint_names)
        if names != list(JOINT_NAMES):
            idx = [names.index(n) for n in JOINT_NAMES]
            q = q[:, idx]
            qd = np.asarray(ref.joint_velocities)[:, idx]
        else:
            qd = np.asarray(ref.joint_velocities)
        tol = 1e-6
        outside = (q < self.table.lower - tol) | (q > self.table.upper + tol)
        res.joint_limit_violations = int(max(outside.sum(), int(ref.info.get("joint_limit_violations", 0))))
        ratio = np.abs(qd) / self.table.velocity_limit
        t_max, j_max = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        res.max_joint_speed_ratio = float(ratio[t_max, j_max])
        res.max_joint_speed_joint = JOINT_NAMES[j_max]

        collide = np.zeros(T, dtype=bool)
        unbalanced = np.zeros(T, dtype=bool)
        sole = np.zeros((T, 2))
        pairs: dict[str, int] = {}
        coms = np.zeros((T, 3))
        supports: list[np.ndarray | None] = [None] * T
        pos = np.asarray(ref.root_position)
        quat = np.asarray(ref.root_orientation)
        for t in range(T):
            d.qpos[:3] = pos[t]
            d.qpos[3:7] = (quat[t, 3], quat[t, 0], quat[t, 1], quat[t, 2])
            d.qpos[self.qadr] = q[t]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_collision(m, d)
            if d.ncon:
                con = d.contact
                g1, g2, dist = con.geom1, con.geom2, con.dist
                hits = np.flatnonzero((g1 != self.floor) & (g2 != self.floor) & (dist < -cfg.collision_depth))
                for h in hits:
                    b1, b2 = int(m.geom_bodyid[g1[h]]), int(m.geom_bodyid[g2[h]])
                    if (b1, b2) in self.adjacent:
                        continue
                    collide[t] = True
                    key = "-".join(sorted((m.body(b1).name, m.body(b2).name)))
                    pairs[key] = pairs.get(key, 0) + 1
            support = []
            for k, b in enumerate(self.feet):
                R = d.xmat[b].reshape(3, 3)
                pts = d.xpos[b] + self.sole_points @ R.T
                sole[t, k] = float((pts[:, 2] - self.sole_radius).min())
                if sole[t, k] < cfg.support_contact_height:
                    support.append((d.xpos[b] + self.sole_corners @ R.T)[:, :2])
            coms[t] = d.subtree_com[0]
            supports[t] = (support[0] if len(support) == 1 else _hull(np.concatenate(support))) if support else None
        point = coms[:, :2]
        if cfg.balance_point == "zmp" and T >= 5:
            from .filtering import savgol

            c = savgol(coms, 9, 3)
            acc = np.gradient(np.gradient(c, 1.0 / ref.fps, axis=0), 1.0 / ref.fps, axis=0)
            g = 9.81
            point = c[:, :2] - c[:, 2:3] * acc[:, :2] / np.maximum(acc[:, 2:3] + g, 0.1 * g)
        for t in range(T):
            if supports[t] is None:
                unbalanced[t] = True
                continue
            out = distance_outside(supports[t], point[t]) > cfg.support_margin
            if out and cfg.balance_point == "zmp":  # neither the dynamic nor the static point is supported
                out = distance_outside(supports[t], coms[t, :2]) > cfg.support_margin
            unbalanced[t] = out
        res.self_collision_frames = int(collide.sum())
        res.collision_pairs = [f"{k} ({v} frames)" for k, v in sorted(pairs.items(), key=lambda kv: -kv[1])]
        res.max_unbalanced_duration_s = float(_longest_run(unbalanced) / ref.fps)
        res.max_foot_penetration_m = float(max(0.0, -sole.min())) if T else 0.0
        r = ref.extras.get("ik_residual") if isinstance(ref.extras, dict) else None
        res.max_ik_residual_m = float(np.max(r)) if r is not None and np.size(r) else 0.0
        rnames = list(ref.info.get("residual_names", [])) if isinstance(ref.info, dict) else []
        primary_max, worst_name = 0.0, ""
        if r is not None and np.size(r) and len(rnames) == np.shape(r)[1]:
            prim = [i for i, n in enumerate(rnames) if n == "root" or n.endswith("_foot")]
            primary_max = float(np.max(np.asarray(r)[:, prim]))
            worst_name = rnames[int(np.argmax(np.max(r, axis=0)))]

        def fail(code: str, text: str) -> None:
            res.codes.append(code)
            res.reasons.append(text)

        if res.joint_limit_violations > 0:
            fail("joint_limits", f"{res.joint_limit_violations} joint values outside the MJCF limits had to be clamped")
        if res.max_joint_speed_ratio > cfg.max_speed_ratio:
            fail("joint_speed", f"joint speed {res.max_joint_speed_ratio:.2f}x the motor velocity limit at "
                                f"{res.max_joint_speed_joint} (frame {int(t_max)})")
        if res.self_collision_frames > cfg.max_self_collision_frames:
            fail("self_collision", f"self-collision in {res.self_collision_frames} frames: {', '.join(res.collision_pairs[:3])}")
        if res.max_unbalanced_duration_s > cfg.max_unbalanced_s:
            what = "zero-moment point" if cfg.balance_point == "zmp" else "ground-projected CoM"
            fail("balance", f"{what} more than {cfg.support_margin:.2f} m outside the support polygon "
                            f"for {res.max_unbalanced_duration_s:.2f} s (limit {cfg.max_unbalanced_s:.2f} s)")
        if res.max_ik_residual_m > cfg.max_ik_residual or primary_max > cfg.max_ik_residual_primary:
            fail("ik_residual", f"IK residual too large: worst keypoint {res.max_ik_residual_m:.3f} m ({worst_name}; limit "
                                f"{cfg.max_ik_residual:.2f} m), root/feet {primary_max:.3f} m (limit "
                                f"{cfg.max_ik_residual_primary:.2f} m)")
        if res.max_foot_penetration_m > cfg.max_penetration:
            fail("foot_penetration", f"foot {res.max_foot_penetration_m * 100:.1f} cm below the floor "
                                     f"(limit {cfg.max_penetration * 100:.1f} cm)")
        res.feasible = not res.codes
        return res
