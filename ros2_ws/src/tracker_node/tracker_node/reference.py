"""G1 references as the tracker sees them: time-indexed, interpolated, with a 1 s / 10-instant preview.

A `ReferenceBank` holds many checked references (``g1_robot.reference.G1Reference``) padded to one length so
that a batch of training environments, each on its own reference and time, samples all previews in one
vectorised call; the node uses a bank of one.
"""
from __future__ import annotations

import numpy as np

from g1_robot import NUM_JOINTS
from g1_robot.reference import G1Reference
from styleg1_common.geometry import rpy_from_xyzw

PREVIEW_INSTANTS = 10
PREVIEW_HORIZON_S = 1.0
# per instant: root height, roll, pitch, root-frame linear velocity (3), yaw rate, 29 joint positions
PREVIEW_FEATURES = 1 + 2 + 3 + 1 + NUM_JOINTS
# anchor observation (BeyondMimic's anchor position / orientation, heading-frame form): for now and each preview
# instant, the reference pelvis' (x, y) from the robot's in the robot's heading frame and the heading difference
ANCHOR_INSTANTS = PREVIEW_INSTANTS + 1
ANCHOR_FEATURES = 3
ANCHOR_CLIP_M = 4.0  # a 1 s preview of the fastest run in the data stays inside


class ReferenceBank:
    """Many references padded (by holding the last frame) to a common length, sampled by (index, time)."""

    def __init__(self, refs: list[G1Reference]):
        if not refs:
            raise ValueError("empty reference bank")
        fps = {r.fps for r in refs}
        if len(fps) != 1:
            raise ValueError(f"references must share one frame rate, got {sorted(fps)}")
        self.fps = fps.pop()
        self.refs = refs
        self.names = [r.reference_id for r in refs]
        self.lengths = np.array([r.num_frames for r in refs])
        self.durations = (self.lengths - 1) / self.fps
        T = int(self.lengths.max()) + int(np.ceil(PREVIEW_HORIZON_S * self.fps)) + 2
        K = refs[0].end_effector_positions.shape[1]

        def pad(arrays: list[np.ndarray], width_shape) -> np.ndarray:
            out = np.zeros((len(arrays), T, *width_shape))
            for i, a in enumerate(arrays):
                out[i, :len(a)] = a
                out[i, len(a):] = a[-1]
            return out

        rpy = [rpy_from_xyzw(r.root_orientation) for r in refs]
        for r, e in zip(refs, rpy):
            e[:, 2] = np.unwrap(e[:, 2])
        self.root_pos = pad([r.root_position for r in refs], (3,))
        self.root_quat = pad([r.root_orientation for r in refs], (4,))
        self.rpy = pad(rpy, (3,))
        self.q = pad([r.joint_positions for r in refs], (NUM_JOINTS,))
        self.dq = pad([r.joint_velocities for r in refs], (NUM_JOINTS,))
        self.v_b = pad([r.root_linear_velocity_b for r in refs], (3,))
        self.w_b = pad([r.root_angular_velocity_b for r in refs], (3,))
        self.contacts = pad([r.foot_contacts for r in refs], (2,))
        self.ee = pad([r.end_effector_positions for r in refs], (K, 3))
        # velocities are zero once a reference has ended (it holds its last pose)
        for i, n in enumerate(self.lengths):
            self.dq[i, n:] = 0.0
            self.v_b[i, n:] = 0.0
            self.w_b[i, n:] = 0.0
        # what the preview and the anchor read, packed per frame, so that each is one gather and one interpolation
        # (interpolation is per channel: the same values as sampling each field apart)
        self.preview_table = np.concatenate([self.root_pos[..., 2:3], self.rpy[..., :2], self.v_b, self.w_b[..., 2:3],
                                             self.q], axis=-1)
        self.anchor_table = np.concatenate([self.root_pos[..., :2], self.rpy[..., 2:3]], axis=-1)

    def __len__(self) -> int:
        return len(self.refs)

    def _frac(self, t: np.ndarray):
        f = np.clip(np.asarray(t, dtype=np.float64) * self.fps, 0.0, self.q.shape[1] - 1.001)
        i0 = np.floor(f).astype(np.int64)
        return i0, (f - i0)

    def sample(self, field: str, idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Linearly interpolated `field` of references `idx` at times `t` (same leading shape)."""
        return self._interp(getattr(self, field), idx, t)

    def _interp(self, a: np.ndarray, idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        i0, w = self._frac(t)
        lo, hi = a[idx, i0], a[idx, i0 + 1]
        w = w.reshape(w.shape + (1,) * (lo.ndim - w.ndim))
        return lo * (1 - w) + hi * w

    def preview(self, idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(N, 10, 36) preview features at t + 0.1 .. 1.0 s for N environments."""
        offsets = np.linspace(PREVIEW_HORIZON_S / PREVIEW_INSTANTS, PREVIEW_HORIZON_S, PREVIEW_INSTANTS)
        tt = np.asarray(t)[:, None] + offsets[None, :]
        ii = np.repeat(np.asarray(idx)[:, None], PREVIEW_INSTANTS, axis=1)
        return self._interp(self.preview_table, ii, tt)  # root height, roll, pitch, v_b, yaw rate, q

    def anchor(self, idx: np.ndarray, t: np.ndarray, xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """(N, 11, 3) where the reference's pelvis is, and faces, from where the robot is and faces: for the instant
        ``t`` itself and the 10 preview instants, the reference's pelvis position minus the robot's (x, y), in the
        robot's heading frame, and the reference's heading minus the robot's (rad, wrapped). ``xy`` (N, 2) and
        ``yaw`` (N,) are the robot's estimate (``tracker_node.estimator``). The first instant is the tracking error
        of the path; the others are the path ahead, relative to the robot, so that an error cannot integrate."""
        offsets = np.linspace(0.0, PREVIEW_HORIZON_S, PREVIEW_INSTANTS + 1)
        tt = np.asarray(t)[:, None] + offsets[None, :]
        ii = np.repeat(np.asarray(idx)[:, None], PREVIEW_INSTANTS + 1, axis=1)
        ref = self._interp(self.anchor_table, ii, tt)  # pelvis x, y, heading
        d = ref[..., :2] - np.asarray(xy)[:, None, :]
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)
        dyaw = np.angle(np.exp(1j * (ref[..., 2] - np.asarray(yaw)[:, None])))
        return np.concatenate([np.clip(local, -ANCHOR_CLIP_M, ANCHOR_CLIP_M), dyaw[..., None]], -1)
