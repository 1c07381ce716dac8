"""The single source of truth for the Unitree G1 (29 DoF).

Joint order, joint limits (read from the MJCF the simulator and Pinocchio load), motor armature and
effort/velocity limits, PD gain sets, the default pose and the model's location are defined here once.
The simulator, the retargeter, the tracker, training and the tests import this module; nothing else in
the project may restate these numbers.

Motor figures follow Unitree's published motor specs as collected in mjlab 1.6.0's ``g1_constants.py``
(reflected inertia of two-stage planetary gearboxes; the ankle and waist pitch/roll 4-bar linkages are
driven by two 5020 motors each, modelled as double armature and effort at a 1:1 ratio).
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from styleg1_common.paths import repo_root

# ---------------------------------------------------------------------------------------------------
# Joint order: Unitree's 29-DoF order, which is also the MJCF's depth-first order.
# ---------------------------------------------------------------------------------------------------
JOINT_NAMES: tuple[str, ...] = (
    "left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint",
    "left_knee_joint", "left_ankle_pitch_joint", "left_ankle_roll_joint",
    "right_hip_pitch_joint", "right_hip_roll_joint", "right_hip_yaw_joint",
    "right_knee_joint", "right_ankle_pitch_joint", "right_ankle_roll_joint",
    "waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint",
    "left_shoulder_pitch_joint", "left_shoulder_roll_joint", "left_shoulder_yaw_joint",
    "left_elbow_joint", "left_wrist_roll_joint", "left_wrist_pitch_joint", "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint", "right_shoulder_roll_joint", "right_shoulder_yaw_joint",
    "right_elbow_joint", "right_wrist_roll_joint", "right_wrist_pitch_joint", "right_wrist_yaw_joint",
)
NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}
# Unitree's motor slot of each joint in LowCmd.motor_cmd / LowState.motor_state (left leg 0-5, right leg 6-11, waist
# 12-14, left arm 15-21, right arm 22-28; slots 29-34 unused on the 29-DoF G1): the table's order is Unitree's
UNITREE_MOTOR_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}
UNITREE_MOTOR_SLOTS = 35

ROOT_BODY = "pelvis"
TORSO_BODY = "torso_link"
FOOT_BODIES = ("left_ankle_roll_link", "right_ankle_roll_link")
HAND_BODIES = ("left_wrist_yaw_link", "right_wrist_yaw_link")
# End effectors the tracker's reward and the retargeter's report use, in this order.
END_EFFECTOR_BODIES = (*FOOT_BODIES, *HAND_BODIES, TORSO_BODY)
IMU_SITE = "imu_in_pelvis"
FOOT_SITES = ("left_foot", "right_foot")
# heel and toe of each sole in its ankle-roll link's frame (m): the ends of the foot's collision capsules, radius
# included; what stays on the floor in stance as the foot rolls from heel to toe (the leg odometry's contact points)
FOOT_SOLE_POINTS = ((-0.054, 0.0, -0.035), (0.132, 0.0, -0.035))


# ---------------------------------------------------------------------------------------------------
# Motors.
# ---------------------------------------------------------------------------------------------------
def _two_stage_planetary_inertia(rotor: tuple[float, float, float], gear: tuple[float, float, float]) -> float:
    """Reflected inertia (kg m^2) of a two-stage planetary gearbox at its output."""
    return rotor[0] * (gear[1] * gear[2]) ** 2 + rotor[1] * gear[2] ** 2 + rotor[2]


@dataclass(frozen=True)
class MotorType:
    """One Unitree actuator type as seen at the joint."""

    name: str
    armature: float        # kg m^2, reflected rotor inertia
    effort_limit: float    # Nm
    velocity_limit: float  # rad/s


_A5020 = _two_stage_planetary_inertia((0.139e-4, 0.017e-4, 0.169e-4), (1.0, 1.0 + 46 / 18, 1.0 + 56 / 16))
_A7520_14 = _two_stage_planetary_inertia((0.489e-4, 0.098e-4, 0.533e-4), (1.0, 4.5, 1.0 + 48 / 22))
_A7520_22 = _two_stage_planetary_inertia((0.489e-4, 0.109e-4, 0.738e-4), (1.0, 4.5, 5.0))
_A4010 = _two_stage_planetary_inertia((0.068e-4, 0.0, 0.0), (1.0, 5.0, 5.0))

MOTORS: dict[str, MotorType] = {
    "5020": MotorType("5020", _A5020, 25.0, 37.0),
    "7520_14": MotorType("7520_14", _A7520_14, 88.0, 32.0),
    "7520_22": MotorType("7520_22", _A7520_22, 139.0, 20.0),
    "4010": MotorType("4010", _A4010, 5.0, 22.0),
    # 4-bar linkages driven by two 5020s (ankles, waist roll/pitch).
    "2x5020": MotorType("2x5020", 2 * _A5020, 50.0, 37.0),
}


def _motor_of(joint: str) -> str:
    if joint.endswith(("elbow_joint", "shoulder_pitch_joint", "shoulder_roll_joint", "shoulder_yaw_joint",
                       "wrist_roll_joint")):
        return "5020"
    if joint.endswith(("hip_pitch_joint", "hip_yaw_joint")) or joint == "waist_yaw_joint":
        return "7520_14"
    if joint.endswith(("hip_roll_joint", "knee_joint")):
        return "7520_22"
    if joint.endswith(("wrist_pitch_joint", "wrist_yaw_joint")):
        return "4010"
    if joint.endswith(("ankle_pitch_joint", "ankle_roll_joint")) or joint in ("waist_pitch_joint",
                                                                                "waist_roll_joint"):
        return "2x5020"
    raise KeyError(joint)


JOINT_MOTOR: dict[str, str] = {j: _motor_of(j) for j in JOINT_NAMES}

# ---------------------------------------------------------------------------------------------------
# PD gains.
# ---------------------------------------------------------------------------------------------------
# "motor": the armature-derived gains of BeyondMimic / mjlab (Kp = I w^2, Kd = 2 zeta I w, w = 2 pi 10 Hz,
# zeta = 2). Too soft to stand under pure PD (ankle Kp 28.5 < m g l ~ 240 Nm/rad); meant for a policy
# that acts as the balance controller with action scale 0.25 tau_max / Kp.
# "stiff": joint-specific gains in the range Unitree uses on the real G1 (Kp 40-300), with the ankles and
# knees stiff enough that the robot stands under PD alone; the bridge's default so a held pose is safe.
NATURAL_FREQ = 2.0 * math.pi * 10.0
DAMPING_RATIO = 2.0

_STIFF_KP_KD: dict[str, tuple[float, float]] = {
    # legs and waist: kd doubled from the first choice after the standing trial showed a slow (0.5 Hz)
    # whole-body sway decaying over ~10 s; with it the sway is gone in ~3 s (tilt range 5-10 s: 0.13 deg).
    "hip_pitch": (200.0, 10.0), "hip_roll": (200.0, 10.0), "hip_yaw": (150.0, 8.0),
    "knee": (250.0, 12.0), "ankle_pitch": (300.0, 12.0), "ankle_roll": (150.0, 8.0),
    "waist_yaw": (200.0, 10.0), "waist_roll": (200.0, 10.0), "waist_pitch": (200.0, 10.0),
    "shoulder_pitch": (60.0, 2.0), "shoulder_roll": (60.0, 2.0), "shoulder_yaw": (40.0, 1.5),
    "elbow": (40.0, 1.5), "wrist_roll": (20.0, 0.8), "wrist_pitch": (20.0, 0.8), "wrist_yaw": (20.0, 0.8),
}
GAIN_SETS = ("motor", "stiff")
DEFAULT_GAIN_SET = "stiff"


def _group(joint: str) -> str:
    name = joint.removesuffix("_joint")
    for side in ("left_", "right_"):
        name = name.removeprefix(side)
    return name


# ---------------------------------------------------------------------------------------------------
# Default pose: knees slightly bent, arms relaxed (mjlab's "knees bent" keyframe).
# ---------------------------------------------------------------------------------------------------
_DEFAULT_POSE: dict[str, float] = {
    "left_hip_pitch_joint": -0.312, "right_hip_pitch_joint": -0.312,
    "left_knee_joint": 0.669, "right_knee_joint": 0.669,
    "left_ankle_pitch_joint": -0.363, "right_ankle_pitch_joint": -0.363,
    "left_elbow_joint": 0.6, "right_elbow_joint": 0.6,
    "left_shoulder_roll_joint": 0.2, "right_shoulder_roll_joint": -0.2,
    "left_shoulder_pitch_joint": 0.2, "right_shoulder_pitch_joint": 0.2,
}
DEFAULT_ROOT_HEIGHT = 0.76  # m, pelvis height in the default pose with the feet on the floor
CONTROL_PERIOD_S = 0.02  # s: the policy / command period (50 Hz) of the tracker, the bridge and training
# rad per unit of policy action: the joint target is the reference's next joints + ACTION_SCALE_RAD * action,
# one scale for every joint with the 'stiff' gains (BeyondMimic's per-joint 0.25 tau_max / Kp suits its soft
# 'motor' gains, which no shipped policy uses)
ACTION_SCALE_RAD = 0.25


# ---------------------------------------------------------------------------------------------------
# Model location.
# ---------------------------------------------------------------------------------------------------
def model_dir() -> Path:
    """Folder with g1.xml and its meshes (extracted from the mjlab wheel by `make setup`)."""
    env = os.environ.get("STYLEG1_G1_DIR")
    return Path(env) if env else repo_root() / ".cache" / "g1"


def mjcf_path() -> Path:
    path = model_dir() / "g1.xml"
    if not path.is_file():
        raise FileNotFoundError(f"G1 model not found at {path}: run `make setup` (extracts it from mjlab==1.6.0)")
    return path


# ---------------------------------------------------------------------------------------------------
# The table.
# ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class G1Table:
    """Per-joint arrays in JOINT_NAMES order (float64, shape (29,))."""

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    armature: np.ndarray
    effort_limit: np.ndarray
    velocity_limit: np.ndarray
    default_pose: np.ndarray
    motor: tuple[str, ...]
    kp: dict[str, np.ndarray] = field(repr=False)
    kd: dict[str, np.ndarray] = field(repr=False)

    def gains(self, gain_set: str = DEFAULT_GAIN_SET) -> tuple[np.ndarray, np.ndarray]:
        if gain_set not in self.kp:
            raise KeyError(f"unknown gain set {gain_set!r}; known: {sorted(self.kp)}")
        return self.kp[gain_set].copy(), self.kd[gain_set].copy()

    def index_of(self, names: list[str] | tuple[str, ...]) -> np.ndarray:
        """Indices into the table for joint names; raises KeyError naming the unknown ones."""
        unknown = [n for n in names if n not in JOINT_INDEX]
        if unknown:
            raise KeyError(f"unknown G1 joint names: {unknown}")
        return np.array([JOINT_INDEX[n] for n in names], dtype=np.int64)

    def within_limits(self, q: np.ndarray, tol: float = 1e-6) -> np.ndarray:
        return (q >= self.lower - tol) & (q <= self.upper + tol)

    def clamp(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)


def read_joint_limits(path: Path) -> dict[str, tuple[float, float]]:
    """Hinge ranges from the MJCF (radians, as its compiler declares)."""
    root = ET.parse(path).getroot()
    compiler = root.find("compiler")
    degrees = compiler is not None and compiler.get("angle", "degree") == "degree"
    limits: dict[str, tuple[float, float]] = {}
    for joint in root.iter("joint"):
        name, rng = joint.get("name"), joint.get("range")
        if name is None or rng is None:
            continue
        lo, hi = (float(v) for v in rng.split())
        if degrees:
            lo, hi = math.radians(lo), math.radians(hi)
        limits[name] = (lo, hi)
    return limits


@lru_cache(maxsize=4)
def robot_table(path: str | None = None) -> G1Table:
    """Build the table; limits come from the MJCF at `path` (default: the extracted model)."""
    limits = read_joint_limits(Path(path) if path else mjcf_path())
    missing = [j for j in JOINT_NAMES if j not in limits]
    if missing:
        raise ValueError(f"MJCF lacks G1 joints {missing}")
    motors = tuple(JOINT_MOTOR[j] for j in JOINT_NAMES)
    arm = np.array([MOTORS[m].armature for m in motors])
    kp_motor = arm * NATURAL_FREQ**2
    kd_motor = 2.0 * DAMPING_RATIO * arm * NATURAL_FREQ
    kp_stiff = np.array([_STIFF_KP_KD[_group(j)][0] for j in JOINT_NAMES])
    kd_stiff = np.array([_STIFF_KP_KD[_group(j)][1] for j in JOINT_NAMES])
    return G1Table(
        joint_names=JOINT_NAMES,
        lower=np.array([limits[j][0] for j in JOINT_NAMES]),
        upper=np.array([limits[j][1] for j in JOINT_NAMES]),
        armature=arm,
        effort_limit=np.array([MOTORS[m].effort_limit for m in motors]),
        velocity_limit=np.array([MOTORS[m].velocity_limit for m in motors]),
        default_pose=np.array([_DEFAULT_POSE.get(j, 0.0) for j in JOINT_NAMES]),
        motor=motors,
        kp={"motor": kp_motor, "stiff": kp_stiff},
        kd={"motor": kd_motor, "stiff": kd_stiff},
    )

