"""The G1 reference: the one type for a robot motion, from the retargeter to the tracker, the bridge,
training, evaluation and bag analysis, with its file format.

Arrays have time on axis 0; positions in the REP-103 world (metres, z up), quaternions ``x y z w`` as in
style_msgs/RobotReference (whose conversion lives in ``styleg1_ros.messages``). A reference is checked
once, where it is made or read (:meth:`G1Reference.checked`): at least two frames, the robot table's 29
joints, one length for every array, finite values; every consumer can then trust it.

File format (``.npz``): the arrays under their field names, ``extra_<name>`` diagnostics, and a JSON
``meta`` entry (fps, names, ids, info, feasibility). A file without ``meta`` but with an ``fps`` array
(hand-made references) is read too.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from styleg1_common.geometry import quat_rotate, xyzw_to_wxyz

from .robot import END_EFFECTOR_BODIES, JOINT_NAMES, NUM_JOINTS


@dataclass
class FeasibilityResult:
    """The fields of style_msgs/FeasibilityReport, plus machine-readable reason codes."""

    feasible: bool = True
    reasons: list[str] = field(default_factory=list)
    joint_limit_violations: int = 0
    max_joint_speed_ratio: float = 0.0
    max_joint_speed_joint: str = ""
    self_collision_frames: int = 0
    max_unbalanced_duration_s: float = 0.0
    max_ik_residual_m: float = 0.0
    max_foot_penetration_m: float = 0.0
    codes: list[str] = field(default_factory=list)
    collision_pairs: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "FeasibilityResult":
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


ARRAY_FIELDS = ("root_position", "root_orientation", "joint_positions", "joint_velocities", "root_linear_velocity_b",
                "root_angular_velocity_b", "foot_contacts", "end_effector_positions", "yaw_rate")
# per-frame width of each array (end effectors: K x 3, K from the names or the data)
WIDTHS = {"root_position": 3, "root_orientation": 4, "joint_positions": NUM_JOINTS, "joint_velocities": NUM_JOINTS,
          "root_linear_velocity_b": 3, "root_angular_velocity_b": 3, "foot_contacts": 2}


@dataclass
class FramePose:
    """One frame of a reference as a simulator pose (MuJoCo conventions: w x y z, world linear velocity,
    body angular velocity)."""

    root_pos: np.ndarray
    root_quat_wxyz: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    root_lin_vel: np.ndarray   # world frame
    root_ang_vel: np.ndarray   # body frame (MuJoCo free-joint convention)


@dataclass
class G1Reference:
    """A G1 reference (see the module docstring for frames and checks)."""

    fps: float
    root_position: np.ndarray            # (T,3)
    root_orientation: np.ndarray         # (T,4) x y z w
    joint_positions: np.ndarray          # (T,29) robot table order
    joint_velocities: np.ndarray         # (T,29)
    root_linear_velocity_b: np.ndarray   # (T,3)
    root_angular_velocity_b: np.ndarray  # (T,3), z = yaw rate in the root frame
    foot_contacts: np.ndarray            # (T,2) [left, right], 1 = in contact
    end_effector_positions: np.ndarray   # (T,K,3)
    joint_names: tuple[str, ...] = JOINT_NAMES
    end_effector_names: tuple[str, ...] = END_EFFECTOR_BODIES
    yaw_rate: np.ndarray | None = None   # (T,) world heading rate, rad/s
    reference_id: str = ""
    source_motion_id: str = ""
    feasibility: FeasibilityResult | None = None
    extras: dict = field(default_factory=dict)  # diagnostics: foot sites, sole heights, CoM, IK residuals, ...
    info: dict = field(default_factory=dict)    # scaling, timings, limit violations

    @property
    def num_frames(self) -> int:
        return int(self.joint_positions.shape[0])

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / self.fps

    def frame_pose(self, frame: int) -> FramePose:
        """Frame ``frame`` as the pose a reset puts the simulated robot in (root velocities included)."""
        if not 0 <= frame < self.num_frames:
            raise ValueError(f"frame {frame} outside the reference's {self.num_frames} frames")
        q = xyzw_to_wxyz(self.root_orientation[frame])
        q = q / np.linalg.norm(q)
        return FramePose(root_pos=np.asarray(self.root_position[frame], dtype=np.float64), root_quat_wxyz=q,
                         joint_pos=np.asarray(self.joint_positions[frame], dtype=np.float64),
                         joint_vel=np.asarray(self.joint_velocities[frame], dtype=np.float64),
                         root_lin_vel=quat_rotate(q, np.asarray(self.root_linear_velocity_b[frame], dtype=np.float64)),
                         root_ang_vel=np.asarray(self.root_angular_velocity_b[frame], dtype=np.float64))

    # ------------------------------------------------------------------ checks
    def checked(self, min_frames: int = 2) -> "G1Reference":
        """This reference with float64 arrays of the right shapes; ValueError naming what is wrong
        (``min_frames`` 1 for a reset pose, 2 for anything played in time)."""
        name = self.reference_id
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"reference {name!r}: fps {self.fps} is not positive")
        if tuple(self.joint_names) != tuple(JOINT_NAMES):
            unknown = [n for n in self.joint_names if n not in JOINT_NAMES]
            raise ValueError(f"reference {name!r}: joints must be the robot table's {NUM_JOINTS} in order "
                             f"(unknown: {unknown[:3]})")
        out = {}
        T = int(np.asarray(self.joint_positions).size // NUM_JOINTS)
        if T < min_frames:
            raise ValueError(f"reference {name!r} has {T} frame(s); need at least {min_frames}")
        for k, w in WIDTHS.items():
            a = np.asarray(getattr(self, k), dtype=np.float64)
            if a.size != T * w:
                raise ValueError(f"reference {name!r}: {k} has {a.size} values, expected {T} frames x {w}")
            out[k] = a.reshape(T, w)
        ee = np.asarray(self.end_effector_positions, dtype=np.float64)
        if ee.size % (T * 3):
            raise ValueError(f"reference {name!r}: end_effector_positions is not {T} x K x 3")
        out["end_effector_positions"] = ee.reshape(T, -1, 3)
        K = out["end_effector_positions"].shape[1]
        ee_names = tuple(self.end_effector_names)
        if len(ee_names) != K:  # hand-made references: name the K bodies as the robot table orders them
            ee_names = tuple(END_EFFECTOR_BODIES[:K]) if K <= len(END_EFFECTOR_BODIES) else \
                tuple(f"end_effector_{i}" for i in range(K))
        if self.yaw_rate is not None:
            out["yaw_rate"] = np.asarray(self.yaw_rate, dtype=np.float64).reshape(T)
        for k, v in out.items():
            if not np.isfinite(v).all():
                raise ValueError(f"reference {name!r}: {k} contains NaN or Inf")
        return replace(self, fps=float(self.fps), joint_names=tuple(self.joint_names), end_effector_names=ee_names,
                       **out)

    def held_last_frame(self, duration_s: float) -> "G1Reference":
        """The last frame held still for ``duration_s`` (velocities zero, both feet down): what the policy
        tracks while it settles the robot after a trial."""
        T = max(2, int(round(duration_s * self.fps)))
        rep = lambda a: np.repeat(np.asarray(a)[-1:], T, axis=0)  # noqa: E731
        return G1Reference(fps=self.fps, root_position=rep(self.root_position),
                           root_orientation=rep(self.root_orientation), joint_positions=rep(self.joint_positions),
                           joint_velocities=np.zeros((T, self.joint_velocities.shape[1])),
                           root_linear_velocity_b=np.zeros((T, 3)), root_angular_velocity_b=np.zeros((T, 3)),
                           foot_contacts=np.ones((T, 2)), end_effector_positions=rep(self.end_effector_positions),
                           end_effector_names=self.end_effector_names, reference_id=f"{self.reference_id}:settle")

    # ------------------------------------------------------------------ files
    def save(self, path) -> None:
        arrays = {k: getattr(self, k) for k in ARRAY_FIELDS if getattr(self, k) is not None}
        arrays.update({f"extra_{k}": v for k, v in self.extras.items()})
        meta = {"fps": self.fps, "joint_names": list(self.joint_names), "end_effector_names": list(self.end_effector_names),
                "reference_id": self.reference_id, "source_motion_id": self.source_motion_id, "info": self.info,
                "feasibility": self.feasibility.as_dict() if self.feasibility is not None else None}
        np.savez_compressed(path, meta=np.array(json.dumps(meta, default=_json_default)), **arrays)

    @classmethod
    def load(cls, path) -> "G1Reference":
        """Read and check a reference file (ValueError naming the file and what is wrong)."""
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
            arrays = {k: z[k] for k in ARRAY_FIELDS if k in z.files}
            extras = {k[len("extra_"):]: z[k] for k in z.files if k.startswith("extra_")}
            fps = meta.get("fps", float(np.asarray(z["fps"]).reshape(-1)[0]) if "fps" in z.files else 30.0)
        missing = [k for k in ARRAY_FIELDS if k != "yaw_rate" and k not in arrays]
        if missing:
            raise ValueError(f"{path}: not a G1 reference (missing {missing})")
        feas = FeasibilityResult.from_dict(meta["feasibility"]) if meta.get("feasibility") else None
        ref = cls(fps=float(fps), joint_names=tuple(meta.get("joint_names", JOINT_NAMES)),
                  end_effector_names=tuple(meta.get("end_effector_names", END_EFFECTOR_BODIES)),
                  reference_id=meta.get("reference_id") or Path(path).stem,
                  source_motion_id=meta.get("source_motion_id", ""), feasibility=feas, extras=extras,
                  info=meta.get("info", {}), **arrays)
        try:
            return ref.checked()
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None

    @staticmethod
    def stored_feasibility(path) -> tuple[bool, list[str]]:
        """The feasibility verdict stored with a reference file (True if none stored), without loading it."""
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                return True, []
            feas = json.loads(str(z["meta"])).get("feasibility") or {}
        return bool(feas.get("feasible", True)), list(feas.get("reasons", []))


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(type(o))
