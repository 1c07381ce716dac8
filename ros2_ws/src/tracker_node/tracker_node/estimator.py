"""What the robot knows of where it is: leg odometry + IMU heading, the state estimate a G1 can run.

The G1's low-level state (``/g1/state`` in simulation, ``LowState`` on the robot) carries joint angles and the
pelvis IMU, no position. The tracker's anchor observation needs the pelvis position and heading in the
reference's frame, so they are estimated the way a legged robot without external odometry does it:

- **soles from the joints**: the heel and toe of each sole (``g1_robot.FOOT_SOLE_POINTS``) relative to the pelvis, in
  the pelvis frame, from the joint angles by forward kinematics of the robot model (`FootKinematics`), rotated into
  the gravity-aligned world frame by the IMU orientation;
- **the contact point stays put**: the pelvis moves by minus the change of the lowest sole point's relative position
  (the heel at heel strike, the toe at toe-off), blended by a soft-min of the points' heights
  (``stance_sigma_m``) so that the hand-over between points and feet is smooth;
- **flight from the accelerometer**: with no foot on the floor (a run's flight phase, a hop) the IMU measures
  little specific force and no sole point stays put; the estimate then keeps the last horizontal velocity, blended
  by a contact confidence from the measured specific force (``flight_g``: below 0.25 g flying, above 0.65 g in
  contact);
- **heading from the IMU** (its yaw, offset at the start so that the estimate begins at the reference's pose).

Drift comes from foot slip, from the soft stance choice during toe-off and flight phases (runs), and from sensor
noise; it is the estimator's error, measured (``training.tracker.evaluate`` reports it; the policies were trained
with this kinematic filter running on the training environment's simulated sensors), so the simulation's figures
are what a robot would get. On a G1 whose IMU yaw drifts, the heading estimate inherits that drift; an external odometry or mocap
source replaces the whole estimate through the same interface (``xy``, ``yaw``).

**Learned slip correction** (``velocity``: a `VelocityModel`, the deployed one by default in the controller). In
the simulator the stance foot does not stay put: the sole rolls and creeps forward on the floor by about a tenth of
the distance walked, so the kinematic step above covers only ~0.85 of the true displacement (walks and runs). The
velocity model, a small MLP trained by regression on simulated rollouts (``training.tracker.velocity_estimator``),
maps a short window of what the robot senses (the kinematic step, the soft stance weights, the sole points and their
motion in the heading frame, gravity, gyro, accelerometer, joint angles and speeds: `velocity_features`) to the
pelvis's planar velocity in the IMU heading frame; the estimate integrates it instead of the kinematic step. It
uses no sensor a G1 lacks; what it learned of the simulator's foot-floor contact is what a robot would need to
re-fit on its own floors (with motion capture), as for any calibrated odometry.

Batched over N robots (the training environments); the node and the offline rollout use N = 1.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from g1_robot import FOOT_SOLE_POINTS
from styleg1_common.geometry import quat_mul, quat_to_matrix_wxyz, yaw_from_wxyz


class FootKinematics:
    """Sole points (heel and toe of each foot) relative to the pelvis, in the pelvis frame, from the 29 joint angles.

    Forward kinematics of the robot model's two leg chains (pelvis -> ankle roll link, six hinges each), batched over
    N robots in numpy: the training environments call it every control tick for all of them (192 robots: ~2 ms,
    against ~9 ms for one ``mj_kinematics`` per robot). `test_anchor` checks it against MuJoCo's own."""

    def __init__(self):
        from g1_robot import FOOT_BODIES
        from g1_robot.model import ModelConfig, ModelIndex, build_model

        m = build_model(ModelConfig(visual_meshes=False))
        idx = ModelIndex.of(m)
        self.chains = []  # per foot: [(body offset (3,), body rotation (3, 3), joint axis (3,), index into q)]
        for name in FOOT_BODIES:
            b, chain = m.body(name).id, []
            while b != idx.root_body:
                (j,) = range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])  # one hinge per leg link
                if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or np.any(m.jnt_pos[j] != 0):
                    raise ValueError(f"FootKinematics: {m.body(b).name} is not a hinge at its body origin")
                rot = np.empty(9)
                mujoco.mju_quat2Mat(rot, m.body_quat[b])
                chain.append((m.body_pos[b].copy(), rot.reshape(3, 3), m.jnt_axis[j].copy(),
                              int(np.where(idx.qpos_adr == m.jnt_qposadr[j])[0][0])))
                b = m.body_parentid[b]
            self.chains.append(chain[::-1])

    @staticmethod
    def _axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Rodrigues: (3,) unit axis, (N,) angles -> (N, 3, 3)."""
        k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
        s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
        return np.eye(3) + s * k + (1.0 - c) * (k @ k)

    def points_in_base(self, q: np.ndarray) -> np.ndarray:
        """(29,) or (N, 29) joint angles -> (4, 3) or (N, 4, 3) sole points (left heel, left toe, right heel, right
        toe) in the pelvis frame."""
        q = np.asarray(q, dtype=np.float64)
        single = q.ndim == 1
        qs = q[None] if single else q
        n = qs.shape[0]
        pos, mat = np.empty((n, len(self.chains), 3)), np.empty((n, len(self.chains), 3, 3))
        for f, chain in enumerate(self.chains):
            p, R = np.zeros((n, 3)), np.broadcast_to(np.eye(3), (n, 3, 3))
            for offset, body_rot, axis, k in chain:
                p = p + R @ offset
                R = (R @ body_rot) @ self._axis_rotation(axis, qs[:, k])
            pos[:, f], mat[:, f] = p, R
        out = sole_points(pos, mat)
        return out[0] if single else out


def sole_points(foot_pos: np.ndarray, foot_mat: np.ndarray) -> np.ndarray:
    """(N, 2, 3) foot body positions and (N, 2, 3, 3) orientations -> (N, 4, 3) heel and toe of each sole."""
    p = np.asarray(FOOT_SOLE_POINTS)
    pts = foot_pos[:, :, None, :] + np.einsum("nfij,kj->nfki", foot_mat, p)
    return pts.reshape(foot_pos.shape[0], -1, 3)


# per control tick, what `velocity_features` gives the velocity model (in this order)
VELOCITY_FEATURE_GROUPS = (("kinematic step velocity, heading frame", 2), ("stance weights of the 4 sole points", 4),
                           ("sole points from the pelvis, heading frame", 12), ("their velocity, heading frame", 12),
                           ("gravity in the IMU frame", 3), ("gyro", 3), ("accelerometer", 3), ("joint angles", 29),
                           ("joint speeds / 10", 29))
VELOCITY_FEATURES = sum(n for _, n in VELOCITY_FEATURE_GROUPS)


def heading_rotate(v: np.ndarray, yaw: np.ndarray, inverse: bool = False) -> np.ndarray:
    """(N, ..., 2+) planar vectors rotated by ``yaw`` (N,) (``inverse``: by -yaw, world -> heading frame)."""
    c, s = np.cos(yaw), np.sin(yaw)
    if inverse:
        s = -s
    shape = (-1,) + (1,) * (v.ndim - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    out = v.copy()
    out[..., 0] = c * v[..., 0] - s * v[..., 1]
    out[..., 1] = s * v[..., 0] + c * v[..., 1]
    return out


def velocity_features(step_w: np.ndarray, w: np.ndarray, feet_w: np.ndarray, prev_feet_w: np.ndarray,
                      R: np.ndarray, imu_yaw: np.ndarray, gyro: np.ndarray, acc: np.ndarray, q: np.ndarray,
                      dq: np.ndarray, dt: float) -> np.ndarray:
    """(M, VELOCITY_FEATURES) one tick's inputs of the velocity model (`VELOCITY_FEATURE_GROUPS`), from the
    estimator's kinematic step ``step_w`` (M, 2, world-aligned), stance weights ``w`` (M, 4), sole points ``feet_w``
    now and a period ago (M, 4, 3, world-aligned), the IMU rotation ``R`` (M, 3, 3) and yaw, and the sensed gyro,
    accelerometer, joint angles and speeds."""
    fh = heading_rotate(feet_w, imu_yaw, inverse=True)
    dfh = fh - heading_rotate(prev_feet_w, imu_yaw, inverse=True)
    m = len(w)
    return np.concatenate([heading_rotate(step_w, imu_yaw, inverse=True) / dt, w, fh.reshape(m, -1),
                           dfh.reshape(m, -1) / dt, R[:, 2, :], gyro, acc, q, 0.1 * dq], 1)


def velocity_net(inputs: int, hidden: tuple[int, ...]):
    import torch

    layers, n = [], inputs
    for h in hidden:
        layers += [torch.nn.Linear(n, h), torch.nn.ELU()]
        n = h
    return torch.nn.Sequential(*layers, torch.nn.Linear(n, 2))


def feature_windows(f: np.ndarray, history: int) -> np.ndarray:
    """(T, F) one rollout's per-tick features -> (T, history, F) the model's input windows, the first tick
    repeated before the start (as `LegOdometry` fills a fresh window)."""
    pad = np.concatenate([np.repeat(f[:1], history - 1, 0), f], 0)
    return np.stack([pad[i:i + len(f)] for i in range(history)], 1)


@dataclass
class VelocityModel:
    """The learned planar velocity (module docstring): a window of ``history`` ticks of `velocity_features`,
    normalised by ``mean`` / ``std``, -> the pelvis's (forward, left) velocity in the IMU heading frame, m/s.
    ``layers``: the MLP's (weight, bias) pairs, ELU between them, run in numpy (one robot's tick is a few
    matrix-vector products; torch's per-call overhead would be most of its cost)."""

    layers: list
    mean: np.ndarray
    std: np.ndarray
    history: int
    meta: dict

    @classmethod
    def from_checkpoint(cls, path: Path) -> "VelocityModel":
        import torch

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"velocity model {path} not found (train one with "
                                    f"python -m training.tracker.velocity_estimator, or use the kinematic estimate)")
        ck = torch.load(path, map_location="cpu", weights_only=True)
        if ck.get("features") != VELOCITY_FEATURES:
            raise ValueError(f"{path}: trained on {ck.get('features')} features per tick, this estimator gives "
                             f"{VELOCITY_FEATURES}")
        net = velocity_net(ck["history"] * VELOCITY_FEATURES, tuple(ck["hidden"]))
        net.load_state_dict(ck["state_dict"])  # checks the shapes against the recorded architecture
        return cls.from_net(net, ck["mean"], ck["std"], int(ck["history"]), dict(ck.get("meta", {})))

    @classmethod
    def from_net(cls, net, mean, std, history: int, meta: dict) -> "VelocityModel":
        """A `velocity_net` (torch) with its input normalisation, as the estimator runs it."""
        import torch

        layers = [(m.weight.detach().numpy().T.astype(np.float32).copy(), m.bias.detach().numpy().astype(np.float32))
                  for m in net if isinstance(m, torch.nn.Linear)]
        return cls(layers, mean.numpy().astype(np.float32), std.numpy().astype(np.float32), int(history), meta)

    def __call__(self, window: np.ndarray) -> np.ndarray:
        """(M, history, VELOCITY_FEATURES) -> (M, 2) velocity in the heading frame."""
        x = (window.reshape(len(window), -1).astype(np.float32) - self.mean) / self.std
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))  # ELU
        return x.astype(np.float64)


class LegOdometry:
    """Pelvis position (x, y, z) and heading from leg kinematics and the IMU, for N robots."""

    def __init__(self, n: int = 1, stance_sigma_m: float = 0.003, control_dt: float = 0.02,
                 flight_g: tuple[float, float] = (0.25, 0.65), velocity: VelocityModel | None = None):
        self.n, self.sigma, self.dt, self.flight_g = n, stance_sigma_m, control_dt, flight_g
        self.velocity = velocity
        # the velocity model's input window, oldest first
        self.window = np.zeros((n, velocity.history if velocity else 0, VELOCITY_FEATURES))
        # keep the last update's velocity features (``last_features``, (M, VELOCITY_FEATURES)) without a model:
        # what the velocity model's training data are made of
        self.keep_features = False
        self.last_features: np.ndarray | None = None
        self.pos = np.zeros((n, 3))
        self.vel = np.zeros((n, 3))          # world-frame pelvis velocity of the last update (m/s)
        self.yaw_offset = np.zeros(n)
        self.yaw = np.zeros(n)
        self.prev_feet = np.zeros((n, 2 * len(FOOT_SOLE_POINTS), 3))  # sole points from the pelvis, world-aligned
        self.z_offset = np.zeros(n)
        self.fresh = np.ones(n, dtype=bool)   # no update since the last reset: the next one sets the yaw offset
        self.start_pose = np.zeros((n, 4))    # x, y, z, yaw the estimate starts from

    @property
    def xy(self) -> np.ndarray:
        return self.pos[:, :2]

    def orientation_wxyz(self, quat_wxyz: np.ndarray) -> np.ndarray:
        """(N, 4) the IMU orientation turned into the estimate's frame (its yaw offset applied about z)."""
        h = 0.5 * self.yaw_offset
        qz = np.stack([np.cos(h), np.zeros_like(h), np.zeros_like(h), np.sin(h)], -1)
        return quat_mul(qz, np.asarray(quat_wxyz, dtype=np.float64).reshape(self.n, 4))

    def reset(self, ids, xyz: np.ndarray, yaw: np.ndarray) -> None:
        """Start the estimate of robots ``ids`` at ``xyz`` (N, 3) and heading ``yaw`` (N,), e.g. the reference's
        pose at the trial's first frame; the IMU's own yaw and the feet are read at the next update."""
        ids = np.atleast_1d(np.asarray(ids))
        self.start_pose[ids, :3] = np.asarray(xyz, dtype=np.float64).reshape(len(ids), 3)
        self.start_pose[ids, 3] = np.asarray(yaw, dtype=np.float64).reshape(len(ids))
        self.pos[ids] = self.start_pose[ids, :3]
        self.vel[ids] = 0.0
        self.yaw[ids] = self.start_pose[ids, 3]
        self.fresh[ids] = True

    def update(self, feet_b: np.ndarray, quat_wxyz: np.ndarray, ids=None, acc: np.ndarray | None = None,
               gyro: np.ndarray | None = None, q: np.ndarray | None = None, dq: np.ndarray | None = None) -> None:
        """One control period: ``feet_b`` (M, 4, 3) sole points relative to the pelvis in the pelvis frame (forward
        kinematics of the measured joints), ``quat_wxyz`` (M, 4) the IMU orientation as measured, for the robots
        ``ids`` (M of them; all N when None); ``acc`` (M, 3) the accelerometer's specific force (m/s^2, IMU frame),
        for the flight phases (None: always in contact). With a velocity model, ``acc``, ``gyro`` (M, 3) and the
        sensed joint angles and speeds ``q``, ``dq`` (M, 29) are its inputs too and must be given."""
        # all robots: slices (no fancy-index copies)
        ids = slice(None) if ids is None else np.atleast_1d(np.asarray(ids))
        R = quat_to_matrix_wxyz(np.asarray(quat_wxyz, dtype=np.float64))
        feet_w = np.asarray(feet_b, dtype=np.float64) @ R.transpose(0, 2, 1)
        z = feet_w[..., 2]
        e = np.exp((z.min(-1, keepdims=True) - z) / self.sigma)
        w = e / e.sum(-1, keepdims=True)
        imu_yaw = yaw_from_wxyz(quat_wxyz)
        new = self.fresh[ids]
        if new.any():
            fi = np.arange(self.n)[ids][new]
            self.yaw_offset[fi] = self.start_pose[fi, 3] - imu_yaw[new]
            self.prev_feet[fi] = feet_w[new]
            # the stance point is on the floor: the height of the pelvis above it at the start calibrates z
            self.z_offset[fi] = self.start_pose[fi, 2] + np.sum(w[new] * z[new], -1)
        d = feet_w - self.prev_feet[ids]
        sx, sy = -np.sum(w * d[..., 0], -1), -np.sum(w * d[..., 1], -1)
        # from the IMU's world frame into the estimate's (the start pose's): rotate by the yaw offset
        step = heading_rotate(np.stack([sx, sy], -1), self.yaw_offset[ids])
        if self.velocity is not None or self.keep_features:
            if acc is None or gyro is None or q is None or dq is None:
                raise ValueError("the learned velocity estimate needs acc, gyro, q and dq on every update")
            f = velocity_features(np.stack([sx, sy], -1), w, feet_w, self.prev_feet[ids], R, imu_yaw,
                                  np.asarray(gyro, dtype=np.float64), np.asarray(acc, dtype=np.float64),
                                  np.asarray(q, dtype=np.float64), np.asarray(dq, dtype=np.float64), self.dt)
            self.last_features = f
        if self.velocity is not None:
            win = self.window[ids]
            win[new] = f[new, None, :]              # a fresh window repeats its first tick
            win = np.concatenate([win[:, 1:], f[:, None]], 1)
            self.window[ids] = win
            step = heading_rotate(self.velocity(win), imu_yaw + self.yaw_offset[ids]) * self.dt
        elif acc is not None:
            lo, hi = self.flight_g
            k = np.clip((np.linalg.norm(acc, axis=-1) / 9.81 - lo) / (hi - lo), 0.0, 1.0)[:, None]
            step = k * step + (1.0 - k) * self.vel[ids, :2] * self.dt
        step[new] = 0.0
        self.pos[ids, :2] += step
        z_new = self.z_offset[ids] - np.sum(w * z, -1)
        self.vel[ids, :2] = step / self.dt
        self.vel[ids, 2] = np.where(new, 0.0, (z_new - self.pos[ids, 2]) / self.dt)
        self.pos[ids, 2] = z_new
        self.prev_feet[ids] = feet_w
        self.yaw[ids] = (imu_yaw + self.yaw_offset[ids] + np.pi) % (2 * np.pi) - np.pi
        self.fresh[ids] = False
