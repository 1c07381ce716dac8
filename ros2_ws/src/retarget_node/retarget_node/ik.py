"""Per-frame inverse kinematics of the G1 onto the targets: weighted damped least squares with the joint limits
as box constraints (an active-set box QP) and linearised self-collision avoidance."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from g1_robot import END_EFFECTOR_BODIES, FOOT_SITES, JOINT_NAMES, ROOT_BODY, TORSO_BODY

from .config import FLOOR_ACTIVATION, STANCE_CLEARANCE, RetargetConfig
from .robot_model import (ANKLE_FRAME, ELBOW_FRAME, HIP_FRAME, KNEE_FRAME, SHOULDER_FRAME, SIDES, WRIST_FRAME, G1Kinematics,
                          collision_capsules, segment_closest_batch, sole_min_z)
from .targets import Targets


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
