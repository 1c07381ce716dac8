"""Canonical 22-joint SMPL / HumanML3D skeleton and per-data-set joint mappings.

Everything downstream (263-dim features, ``J(.)``, metrics, retargeting) indexes joints by
the SMPL-22 order below, so the order, the parent table and the special index sets that the
HumanML3D reference keeps as notebook globals live here, once, as named constants.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

#: SMPL-22 joint names in HumanML3D order (index = position in the 22x3 joint arrays).
SMPL22_JOINT_NAMES: tuple[str, ...] = (
    "pelvis",  # 0
    "left_hip",  # 1
    "right_hip",  # 2
    "spine1",  # 3
    "left_knee",  # 4
    "right_knee",  # 5
    "spine2",  # 6
    "left_ankle",  # 7
    "right_ankle",  # 8
    "spine3",  # 9
    "left_foot",  # 10
    "right_foot",  # 11
    "neck",  # 12
    "left_collar",  # 13
    "right_collar",  # 14
    "head",  # 15
    "left_shoulder",  # 16
    "right_shoulder",  # 17
    "left_elbow",  # 18
    "right_elbow",  # 19
    "left_wrist",  # 20
    "right_wrist",  # 21
)
NUM_JOINTS: int = len(SMPL22_JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(SMPL22_JOINT_NAMES)}

#: Parent of every joint (-1 for the pelvis root).
SMPL22_PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)

#: HumanML3D kinematic chains (right leg, left leg, spine/head, right arm, left arm). The
#: naive IK walks these chains; the arm chains start at spine3 but accumulate their rotation
#: from the root, exactly like the reference, so the 6-D rotation block matches it.
KINEMATIC_CHAINS: tuple[tuple[int, ...], ...] = (
    (0, 2, 5, 8, 11),
    (0, 1, 4, 7, 10),
    (0, 3, 6, 9, 12, 15),
    (9, 14, 17, 19, 21),
    (9, 13, 16, 18, 20),
)

#: Rest direction of the bone ending at each joint (HumanML3D's "raw offsets", y up, the body
#: facing +Z, its left side on +X; arms hang down). The naive IK measures rotations from these.
RAW_OFFSETS: np.ndarray = np.array(
    [
        [0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, -1, 0],
        [0, 1, 0], [0, -1, 0], [0, -1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1],
        [0, 1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, -1, 0], [0, -1, 0],
        [0, -1, 0], [0, -1, 0], [0, -1, 0], [0, -1, 0],
    ],
    dtype=np.float64,
)

#: Foot joints used for contact labels: (ankle, foot) per side, as in HumanML3D.
FOOT_LEFT: tuple[int, int] = (7, 10)
FOOT_RIGHT: tuple[int, int] = (8, 11)
#: Toe-level "foot" joints (the lowest joints), used by the FSF / skating metrics by default.
FEET: tuple[int, int] = (10, 11)
#: Facing joints in HumanML3D order: right hip, left hip, right shoulder, left shoulder.
FACE_JOINTS: tuple[int, int, int, int] = (2, 1, 17, 16)
#: Bones whose lengths set HumanML3D's uniform-skeleton scale ratio (right knee, right ankle).
LEG_SCALE_JOINTS: tuple[int, int] = (5, 8)


@dataclass(frozen=True)
class JointMapping:
    """How one data set's skeleton maps onto SMPL-22.

    ``sources[k]`` lists ``(source_joint_name, weight)`` pairs whose weighted sum (weights sum
    to 1) gives SMPL joint ``k``'s position. A plain rename is one pair with weight 1; a joint
    the source lacks is an interpolation between source joints.
    """

    dataset: str
    sources: tuple[tuple[tuple[str, float], ...], ...]
    notes: str = ""

    def __post_init__(self) -> None:
        if len(self.sources) != NUM_JOINTS:
            raise ValueError(f"{self.dataset}: mapping needs {NUM_JOINTS} entries, got {len(self.sources)}")
        for k, terms in enumerate(self.sources):
            total = sum(w for _, w in terms)
            if not terms or abs(total - 1.0) > 1e-9:
                raise ValueError(f"{self.dataset}: weights of {SMPL22_JOINT_NAMES[k]} sum to {total}, not 1")

    def source_joints(self) -> set[str]:
        """All source joint names the mapping reads."""
        return {name for terms in self.sources for name, _ in terms}

    def apply(self, positions: np.ndarray, joint_names: Sequence[str]) -> np.ndarray:
        """Map source world positions ``(T, J_src, 3)`` to SMPL-22 ``(T, 22, 3)`` by name."""
        index = {n: i for i, n in enumerate(joint_names)}
        missing = sorted(self.source_joints() - set(index))
        if missing:
            raise KeyError(f"{self.dataset}: source skeleton lacks joints {missing}")
        out = np.zeros(positions.shape[:-2] + (NUM_JOINTS, 3), dtype=np.float64)
        for k, terms in enumerate(self.sources):
            for name, w in terms:
                out[..., k, :] += w * positions[..., index[name], :]
        return out


def _one(name: str) -> tuple[tuple[str, float], ...]:
    return ((name, 1.0),)


#: Bandai-Namco Research Motiondataset (both parts share one skeleton).
#: The source has only Hips -> Spine -> Chest -> Neck for the trunk, SMPL has
#: pelvis -> spine1 -> spine2 -> spine3 -> neck. Choice: spine1 = Spine, spine3 = Chest (the
#: collars/arms hang off Chest, as they hang off spine3 in SMPL, so the arm chains keep their
#: real parent), and spine2 = midpoint of Spine and Chest (a point on the rigid Spine->Chest
#: bone, so its bone lengths stay constant over time and the naive IK stays well defined).
#: Head = the Head joint (the base of the head, like SMPL's), not its End Site; feet = Toes.
BANDAI_NAMCO_MAPPING = JointMapping(
    dataset="bandai_namco",
    sources=(
        _one("Hips"),
        _one("UpperLeg_L"),
        _one("UpperLeg_R"),
        _one("Spine"),
        _one("LowerLeg_L"),
        _one("LowerLeg_R"),
        (("Spine", 0.5), ("Chest", 0.5)),
        _one("Foot_L"),
        _one("Foot_R"),
        _one("Chest"),
        _one("Toes_L"),
        _one("Toes_R"),
        _one("Neck"),
        _one("Shoulder_L"),
        _one("Shoulder_R"),
        _one("Head"),
        _one("UpperArm_L"),
        _one("UpperArm_R"),
        _one("LowerArm_L"),
        _one("LowerArm_R"),
        _one("Hand_L"),
        _one("Hand_R"),
    ),
    notes="spine1=Spine, spine2=mid(Spine,Chest), spine3=Chest; joint_Root is ignored (it only moves "
    "the whole body, which the Hips world position already includes).",
)

#: Mappings by data-set key, so callers pick one by name from config.
def _chain(dataset: str, notes: str, *, hips: str, hip: str, knee: str, ankle: str, foot: str, spine: tuple,
           neck: str, head: str, collar: str, shoulder: str, elbow: str, wrist: str) -> JointMapping:
    """A mapping from per-side joint name patterns (``{s}`` = the side's word) and a 3-entry trunk (names, or
    ``(name, weight)`` tuples for an interpolated SMPL spine joint)."""
    def side(pattern: str, s: str) -> tuple[tuple[str, float], ...]:
        return _one(pattern.format(s=s))

    def trunk(x):
        return _one(x) if isinstance(x, str) else tuple(x)

    L, R = "Left", "Right"
    return JointMapping(dataset=dataset, notes=notes, sources=(
        _one(hips), side(hip, L), side(hip, R), trunk(spine[0]), side(knee, L), side(knee, R), trunk(spine[1]),
        side(ankle, L), side(ankle, R), trunk(spine[2]), side(foot, L), side(foot, R), _one(neck),
        side(collar, L), side(collar, R), _one(head), side(shoulder, L), side(shoulder, R), side(elbow, L),
        side(elbow, R), side(wrist, L), side(wrist, R)))


#: Mixamo (Adobe) rigs: "mixamorig:" prefixed names, three spine joints.
MIXAMO_MAPPING = _chain(
    "mixamo", "mixamorig:Spine/Spine1/Spine2 = SMPL spine1/2/3; LeftShoulder = collar, LeftArm = shoulder",
    hips="mixamorig:Hips", hip="mixamorig:{s}UpLeg", knee="mixamorig:{s}Leg", ankle="mixamorig:{s}Foot",
    foot="mixamorig:{s}ToeBase", spine=("mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"),
    neck="mixamorig:Neck", head="mixamorig:Head", collar="mixamorig:{s}Shoulder", shoulder="mixamorig:{s}Arm",
    elbow="mixamorig:{s}ForeArm", wrist="mixamorig:{s}Hand")
#: Ubisoft LAFAN1: Mixamo-like names without the prefix, toes called "Toe".
LAFAN1_MAPPING = _chain(
    "lafan1", "Spine/Spine1/Spine2 = SMPL spine1/2/3", hips="Hips", hip="{s}UpLeg", knee="{s}Leg", ankle="{s}Foot",
    foot="{s}Toe", spine=("Spine", "Spine1", "Spine2"), neck="Neck", head="Head", collar="{s}Shoulder",
    shoulder="{s}Arm", elbow="{s}ForeArm", wrist="{s}Hand")
#: CMU mocap in the common BVH conversion (LowerBack -> Spine -> Spine1, Neck -> Neck1 -> Head).
CMU_MAPPING = _chain(
    "cmu", "two spine joints: spine1 = Spine, spine2 = midpoint of Spine and Spine1, spine3 = Spine1",
    hips="Hips", hip="{s}UpLeg", knee="{s}Leg", ankle="{s}Foot", foot="{s}ToeBase",
    spine=("Spine", (("Spine", 0.5), ("Spine1", 0.5)), "Spine1"), neck="Neck", head="Head",
    collar="{s}Shoulder", shoulder="{s}Arm", elbow="{s}ForeArm", wrist="{s}Hand")
#: 100STYLE (Mason et al.): Chest..Chest4 trunk, anatomical joint names.
STYLE100_MAPPING = _chain(
    "100style", "Chest/Chest2/Chest3 = SMPL spine1/2/3 (Chest4 unused)", hips="Hips", hip="{s}Hip", knee="{s}Knee",
    ankle="{s}Ankle", foot="{s}Toe", spine=("Chest", "Chest2", "Chest3"), neck="Neck", head="Head",
    collar="{s}Collar", shoulder="{s}Shoulder", elbow="{s}Elbow", wrist="{s}Wrist")

#: Skeletons recognised by their joint names (the first whose joints are all present is used).
MAPPINGS: Mapping[str, JointMapping] = {"bandai_namco": BANDAI_NAMCO_MAPPING, "mixamo": MIXAMO_MAPPING,
                                        "cmu": CMU_MAPPING, "lafan1": LAFAN1_MAPPING, "100style": STYLE100_MAPPING}


def mapping_from_json(data: Mapping, dataset: str = "user") -> JointMapping:
    """A user joint map: ``{"pelvis": "Root", "spine2": [["Spine", 0.5], ["Chest", 0.5]], ...}`` — every one of
    the 22 SMPL joint names, each a source joint name or weighted source joints (weights summing to 1)."""
    missing = [n for n in SMPL22_JOINT_NAMES if n not in data]
    if missing:
        raise ValueError(f"joint map lacks SMPL-22 joints {missing}")
    unknown = sorted(set(data) - set(SMPL22_JOINT_NAMES))
    if unknown:
        raise ValueError(f"joint map names unknown SMPL-22 joints {unknown}")
    sources = []
    for n in SMPL22_JOINT_NAMES:
        v = data[n]
        sources.append(_one(v) if isinstance(v, str) else tuple((str(a), float(w)) for a, w in v))
    return JointMapping(dataset=dataset, sources=tuple(sources), notes="user joint map")


#: Bone lengths (m, the bone ending at each joint, SMPL-22 order) of the data sets' rig: every clip of
#: ``../shared/data`` (both data sets, 499 takes) has exactly these after the mapping to SMPL-22. The skeleton that
#: non-human motion (the G1's, ``retarget_node.to_skeleton``) is re-posed on before the judges read it.
DATA_RIG_BONE_LENGTHS: np.ndarray = np.array([
    0.0, 0.0683, 0.0683, 0.1574, 0.3908, 0.3908, 0.045, 0.4099, 0.4099, 0.045, 0.1175, 0.1175,
    0.1638, 0.1392, 0.1392, 0.0646, 0.0535, 0.0535, 0.2433, 0.2433, 0.2229, 0.2229])


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """Length of the bone ending at each joint (root: 0), for ``(..., 22, 3)`` positions."""
    parents = np.array(SMPL22_PARENTS)
    d = joints[..., 1:, :] - joints[..., parents[1:], :]
    lengths = np.linalg.norm(d, axis=-1)
    return np.concatenate([np.zeros(lengths.shape[:-1] + (1,)), lengths], axis=-1)


def skeleton_offsets(joints_frame: np.ndarray) -> np.ndarray:
    """HumanML3D-style offsets ``(22, 3)``: raw rest direction times the bone length of one frame."""
    return RAW_OFFSETS * bone_lengths(np.asarray(joints_frame, dtype=np.float64))[:, None]


def mirror_permutation(names: tuple[str, ...] = SMPL22_JOINT_NAMES) -> tuple[int, ...]:
    """Index of each joint's left/right counterpart (itself on the midline): with the lateral axis negated, a
    motion mirrored through the sagittal plane."""
    def other(n: str) -> str:
        return n.replace("left", "@").replace("right", "left").replace("@", "right")
    return tuple(names.index(other(n)) for n in names)


def mirror_label(name: str) -> str:
    """``walk-left`` <-> ``walk-right``, ``wave-left-hand`` <-> ``wave-right-hand``; others unchanged."""
    return name.replace("left", "@").replace("right", "left").replace("@", "right")
