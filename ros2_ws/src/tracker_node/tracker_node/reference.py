"""G1 references as the tracker sees them: time-indexed, interpolated, with a 1 s / 10-instant preview.

A `ReferenceBank` holds many references padded to one length so that a batch of training environments,
each on its own reference and time, samples all previews in one vectorised call; the node uses a bank
of one. Inputs are anything with the RobotReference field names (the retargeter's G1Reference, an .npz of
it, or the message's arrays reshaped).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from g1_robot import NUM_JOINTS

PREVIEW_INSTANTS = 10
PREVIEW_HORIZON_S = 1.0
# per instant: root height, roll, pitch, root-frame linear velocity (3), yaw rate, 29 joint positions
PREVIEW_FEATURES = 1 + 2 + 3 + 1 + NUM_JOINTS


def quat_xyzw_to_rpy(q: np.ndarray) -> np.ndarray:
    """(..., 4) x y z w -> (..., 3) roll, pitch, yaw (ZYX)."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


@dataclass
class ReferenceArrays:
    """One reference, arrays with time on axis 0 (REP-103 world, quaternions x y z w)."""

    fps: float
    root_position: np.ndarray          # (T,3)
    root_orientation: np.ndarray       # (T,4)
    joint_positions: np.ndarray        # (T,29)
    joint_velocities: np.ndarray       # (T,29)
    root_linear_velocity_b: np.ndarray   # (T,3)
    root_angular_velocity_b: np.ndarray  # (T,3)
    foot_contacts: np.ndarray          # (T,2)
    end_effector_positions: np.ndarray  # (T,K,3)
    name: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.joint_positions.shape[0])

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / self.fps

    @staticmethod
    def from_object(ref, name: str = "") -> "ReferenceArrays":
        get = (lambda k: np.asarray(ref[k])) if isinstance(ref, (dict, np.lib.npyio.NpzFile)) else \
            (lambda k: np.asarray(getattr(ref, k)))
        fps = float(np.asarray(get("fps")).reshape(-1)[0])
        out = ReferenceArrays(
            fps=fps,
            root_position=get("root_position").astype(np.float64).reshape(-1, 3),
            root_orientation=get("root_orientation").astype(np.float64).reshape(-1, 4),
            joint_positions=get("joint_positions").astype(np.float64).reshape(-1, NUM_JOINTS),
            joint_velocities=get("joint_velocities").astype(np.float64).reshape(-1, NUM_JOINTS),
            root_linear_velocity_b=get("root_linear_velocity_b").astype(np.float64).reshape(-1, 3),
            root_angular_velocity_b=get("root_angular_velocity_b").astype(np.float64).reshape(-1, 3),
            foot_contacts=get("foot_contacts").astype(np.float64).reshape(-1, 2),
            end_effector_positions=get("end_effector_positions").astype(np.float64),
            name=name or str(getattr(ref, "reference_id", "") or ""),
        )
        T = out.num_frames
        if T < 2:
            raise ValueError(f"reference {name!r} has {T} frame(s); need at least 2")
        for k in ("root_position", "root_orientation", "joint_velocities", "root_linear_velocity_b",
                  "root_angular_velocity_b", "foot_contacts"):
            if getattr(out, k).shape[0] != T:
                raise ValueError(f"reference {name!r}: {k} has {getattr(out, k).shape[0]} frames, expected {T}")
        out.end_effector_positions = out.end_effector_positions.reshape(T, -1, 3)
        for k, v in vars(out).items():
            if isinstance(v, np.ndarray) and not np.isfinite(v).all():
                raise ValueError(f"reference {name!r}: {k} contains NaN or Inf")
        return out

    @staticmethod
    def load(path: Path) -> "ReferenceArrays":
        """An .npz with the RobotReference array names; fps either as an array or in a JSON `meta` entry
        (the retargeter's cache format)."""
        import json

        with np.load(path, allow_pickle=False) as z:
            d = dict(z)
        meta = json.loads(str(d.pop("meta"))) if "meta" in d else {}
        if "fps" not in d:
            d["fps"] = np.asarray(meta.get("fps", 30.0))
        return ReferenceArrays.from_object(d, name=meta.get("reference_id") or Path(path).stem)

    @staticmethod
    def feasible(path: Path) -> tuple[bool, list[str]]:
        """The retargeter's feasibility verdict stored with a cached reference (True if none stored)."""
        import json

        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                return True, []
            feas = json.loads(str(z["meta"])).get("feasibility") or {}
        return bool(feas.get("feasible", True)), list(feas.get("reasons", []))


class ReferenceBank:
    """Many references padded (by holding the last frame) to a common length, sampled by (index, time)."""

    def __init__(self, refs: list[ReferenceArrays]):
        if not refs:
            raise ValueError("empty reference bank")
        fps = {r.fps for r in refs}
        if len(fps) != 1:
            raise ValueError(f"references must share one frame rate, got {sorted(fps)}")
        self.fps = fps.pop()
        self.refs = refs
        self.names = [r.name for r in refs]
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

        rpy = [quat_xyzw_to_rpy(r.root_orientation) for r in refs]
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

    def __len__(self) -> int:
        return len(self.refs)

    def _frac(self, t: np.ndarray):
        f = np.clip(np.asarray(t, dtype=np.float64) * self.fps, 0.0, self.q.shape[1] - 1.001)
        i0 = np.floor(f).astype(np.int64)
        return i0, (f - i0)

    def sample(self, field: str, idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Linearly interpolated `field` of references `idx` at times `t` (same leading shape)."""
        a = getattr(self, field)
        i0, w = self._frac(t)
        lo, hi = a[idx, i0], a[idx, i0 + 1]
        w = w.reshape(w.shape + (1,) * (lo.ndim - w.ndim))
        return lo * (1 - w) + hi * w

    def preview(self, idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(N, 10, 36) preview features at t + 0.1 .. 1.0 s for N environments."""
        offsets = np.linspace(PREVIEW_HORIZON_S / PREVIEW_INSTANTS, PREVIEW_HORIZON_S, PREVIEW_INSTANTS)
        tt = np.asarray(t)[:, None] + offsets[None, :]
        ii = np.repeat(np.asarray(idx)[:, None], PREVIEW_INSTANTS, axis=1)
        h = self.sample("root_pos", ii, tt)[..., 2:3]
        rp = self.sample("rpy", ii, tt)[..., :2]
        v = self.sample("v_b", ii, tt)
        yaw_rate = self.sample("w_b", ii, tt)[..., 2:3]
        q = self.sample("q", ii, tt)
        return np.concatenate([h, rp, v, yaw_rate, q], axis=-1)
