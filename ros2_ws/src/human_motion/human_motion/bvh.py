"""BVH reading, forward kinematics, frame conversions and resampling.

Arbitrary BVH input is the most requested feature of motion-style tools, so the reader is
strict: any malformed file raises :class:`BVHError` naming the file and the problem, instead
of producing silently wrong joints further down the pipeline.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from .skeleton import MAPPINGS, SMPL22_JOINT_NAMES, JointMapping

DEFAULT_MAX_BYTES: int = 64 * 1024 * 1024
_POS_CHANNELS = ("Xposition", "Yposition", "Zposition")
_ROT_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")


class BVHError(ValueError):
    """A BVH file could not be read; the message names the file and the problem."""


@dataclass
class BVHMotion:
    """Parsed BVH: skeleton (joints in file order, parents before children) and raw channels."""

    path: str
    joint_names: list[str]
    parents: list[int]
    offsets: np.ndarray  # (J, 3) in file units
    channels: list[list[str]]  # per joint, in file order
    frame_time: float
    motion: np.ndarray  # (F, sum(len(c) for c in channels)) raw values
    end_sites: list[tuple[int, np.ndarray]] = field(default_factory=list)  # (parent joint, offset)

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])

    def channel_slices(self) -> list[slice]:
        """Column range of each joint's channels in ``motion``."""
        out, start = [], 0
        for ch in self.channels:
            out.append(slice(start, start + len(ch)))
            start += len(ch)
        return out


class _Tokens:
    """Whitespace token stream with line numbers, so errors can point at the line."""

    def __init__(self, lines: list[str], path: str) -> None:
        self.items: list[tuple[str, int]] = [(t, n + 1) for n, line in enumerate(lines) for t in line.split()]
        self.pos = 0
        self.path = path

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise BVHError(f"{self.path}: truncated hierarchy: end of file while expecting {what}")
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def expect(self, value: str) -> int:
        tok, line = self.next(repr(value))
        if tok != value:
            raise BVHError(f"{self.path}: line {line}: expected {value!r}, found {tok!r}")
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            val = float(tok)
        except ValueError:
            raise BVHError(f"{self.path}: line {line}: non-numeric {what} {tok!r}") from None
        if not math.isfinite(val):
            raise BVHError(f"{self.path}: line {line}: {what} is {tok} (NaN/inf)")
        return val


def _parse_joint(tk: _Tokens, name: str, parent: int, m: dict) -> None:
    idx = len(m["names"])
    m["names"].append(name)
    m["parents"].append(parent)
    tk.expect("{")
    tk.expect("OFFSET")
    m["offsets"].append([tk.number("OFFSET value") for _ in range(3)])
    tk.expect("CHANNELS")
    tok, line = tk.next("channel count")
    if not tok.isdigit():
        raise BVHError(f"{tk.path}: line {line}: bad channel count {tok!r} for joint {name}")
    chans = []
    for _ in range(int(tok)):
        c, cl = tk.next("channel name")
        if c not in _POS_CHANNELS + _ROT_CHANNELS:
            raise BVHError(f"{tk.path}: line {cl}: unknown channel {c!r} for joint {name}")
        chans.append(c)
    m["channels"].append(chans)
    while True:
        tok, line = tk.next(f"JOINT, End Site or '}}' in joint {name}")
        if tok == "}":
            return
        if tok == "JOINT":
            child, _ = tk.next("joint name")
            _parse_joint(tk, child, idx, m)
        elif tok == "End":
            tk.expect("Site")
            tk.expect("{")
            tk.expect("OFFSET")
            off = np.array([tk.number("End Site OFFSET value") for _ in range(3)])
            tk.expect("}")
            m["end_sites"].append((idx, off))
        else:
            raise BVHError(f"{tk.path}: line {line}: unexpected {tok!r} in joint {name}")


def read_bvh(path: str | os.PathLike, max_bytes: int = DEFAULT_MAX_BYTES, min_frames: int = 2) -> BVHMotion:
    """Parse a BVH file (any channel order, Euler angles in degrees).

    ``max_bytes`` guards against accidentally feeding a huge file to a node; ``min_frames``
    rejects clips too short for velocities/features.
    """
    p = str(path)
    if not os.path.isfile(p):
        raise BVHError(f"{p}: file not found")
    size = os.path.getsize(p)
    if size == 0:
        raise BVHError(f"{p}: empty file")
    if size > max_bytes:
        raise BVHError(f"{p}: file is {size} bytes, over the limit of {max_bytes} bytes")
    try:
        text = Path(p).read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise BVHError(f"{p}: not a BVH file (not text)") from None
    lines = text.splitlines()
    if not text.strip():
        raise BVHError(f"{p}: empty file")
    # Split at MOTION so the hierarchy parser never eats frame data.
    motion_line = next((i for i, ln in enumerate(lines) if ln.strip() == "MOTION"), None)
    head = lines if motion_line is None else lines[:motion_line]
    first = text.split(None, 1)[0]
    if first != "HIERARCHY":
        raise BVHError(f"{p}: not a BVH file (starts with {first[:40]!r}, expected 'HIERARCHY')")
    tk = _Tokens(head, p)
    tk.expect("HIERARCHY")
    tk.expect("ROOT")
    root, _ = tk.next("root joint name")
    m: dict = {"names": [], "parents": [], "offsets": [], "channels": [], "end_sites": []}
    _parse_joint(tk, root, -1, m)
    if tk.pos != len(tk.items):
        tok, line = tk.items[tk.pos]
        raise BVHError(f"{p}: line {line}: unexpected {tok!r} after the hierarchy")
    if motion_line is None:
        raise BVHError(f"{p}: truncated file: no MOTION section")

    body = [ln for ln in lines[motion_line + 1:]]
    frames, frame_time = None, None
    k = 0
    while k < len(body) and (frames is None or frame_time is None):
        ln = body[k].strip()
        k += 1
        if not ln:
            continue
        if ln.startswith("Frames:") and frames is None:
            val = ln[len("Frames:"):].strip()
            if not val.isdigit():
                raise BVHError(f"{p}: bad frame count {val!r}")
            frames = int(val)
        elif ln.startswith("Frame Time:") and frame_time is None:
            val = ln[len("Frame Time:"):].strip()
            try:
                frame_time = float(val)
            except ValueError:
                raise BVHError(f"{p}: non-numeric Frame Time {val!r}") from None
            if not (math.isfinite(frame_time) and frame_time > 0):
                raise BVHError(f"{p}: Frame Time must be positive and finite, got {val!r}")
        else:
            raise BVHError(f"{p}: truncated motion header: expected 'Frames:' and 'Frame Time:', found {ln[:40]!r}")
    if frames is None or frame_time is None:
        raise BVHError(f"{p}: truncated motion header: missing 'Frames:' or 'Frame Time:'")
    n_ch = sum(len(c) for c in m["channels"])
    rows = [(motion_line + 2 + k + i, ln) for i, ln in enumerate(body[k:]) if ln.strip()]
    if len(rows) < frames:
        raise BVHError(f"{p}: truncated motion: header says {frames} frames, file has {len(rows)}")
    if len(rows) > frames:
        raise BVHError(f"{p}: frame count mismatch: header says {frames} frames, file has {len(rows)}")
    if frames < min_frames:
        raise BVHError(f"{p}: too few frames ({frames}, need at least {min_frames})")
    data = np.empty((frames, n_ch), dtype=np.float64)
    for i, (lineno, ln) in enumerate(rows):
        parts = ln.split()
        if len(parts) != n_ch:
            raise BVHError(f"{p}: line {lineno}: {len(parts)} values, expected {n_ch} channels")
        try:
            data[i] = [float(v) for v in parts]
        except ValueError:
            bad = next(v for v in parts if not _is_float(v))
            raise BVHError(f"{p}: line {lineno}: non-numeric value {bad!r}") from None
    if not np.all(np.isfinite(data)):
        r = int(np.argwhere(~np.isfinite(data))[0, 0])
        raise BVHError(f"{p}: line {rows[r][0]}: NaN or infinite value in motion data")
    return BVHMotion(
        path=p,
        joint_names=m["names"],
        parents=m["parents"],
        offsets=np.array(m["offsets"], dtype=np.float64),
        channels=m["channels"],
        frame_time=frame_time,
        motion=data,
        end_sites=m["end_sites"],
    )


def _is_float(v: str) -> bool:
    try:
        float(v)
        return True
    except ValueError:
        return False


def _axis_rotation(axis: str, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(F, 3, 3)`` about one principal axis."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    o, z = np.ones_like(c), np.zeros_like(c)
    if axis == "X":
        m = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "Y":
        m = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        m = [[c, -s, z], [s, c, z], [z, z, o]]
    return np.stack([np.stack(r, axis=-1) for r in m], axis=-2)


def local_transforms(bvh: BVHMotion) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint local rotations ``(F, J, 3, 3)`` and translations ``(F, J, 3)``.

    Rotation = product of the axis rotations in channel order (the BVH convention, e.g.
    ``Zrotation Xrotation Yrotation`` -> Rz Rx Ry). Position channels replace the OFFSET on
    their axes (which is what exporters that write them mean: for Bandai-Namco the Hips
    OFFSET is stale and only the channels are right).
    """
    F, J = bvh.num_frames, len(bvh.joint_names)
    rot = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
    trans = np.broadcast_to(bvh.offsets, (F, J, 3)).copy()
    for j, (chans, sl) in enumerate(zip(bvh.channels, bvh.channel_slices())):
        vals = bvh.motion[:, sl]
        for c, name in enumerate(chans):
            if name in _POS_CHANNELS:
                trans[:, j, "XYZ".index(name[0])] = vals[:, c]
            else:
                rot[:, j] = rot[:, j] @ _axis_rotation(name[0], np.deg2rad(vals[:, c]))
    return rot, trans


def forward_kinematics(bvh: BVHMotion, include_end_sites: bool = False) -> np.ndarray:
    """World joint positions ``(F, J, 3)`` (file units/axes), vectorised over frames.

    With ``include_end_sites`` the End Sites are appended after the joints, in file order.
    """
    rot, trans = local_transforms(bvh)
    F, J = rot.shape[:2]
    g_rot = np.empty_like(rot)
    g_pos = np.empty((F, J, 3))
    for j, p in enumerate(bvh.parents):
        if p < 0:
            g_rot[:, j], g_pos[:, j] = rot[:, j], trans[:, j]
        else:
            g_rot[:, j] = g_rot[:, p] @ rot[:, j]
            g_pos[:, j] = g_pos[:, p] + np.einsum("fij,fj->fi", g_rot[:, p], trans[:, j])
    if not include_end_sites or not bvh.end_sites:
        return g_pos
    ends = [g_pos[:, p] + g_rot[:, p] @ off for p, off in bvh.end_sites]
    return np.concatenate([g_pos, np.stack(ends, axis=1)], axis=1)


def to_generator_frame(
    positions: np.ndarray, unit_scale: float = 0.01, up_axis: str = "y", put_on_floor: bool = True
) -> np.ndarray:
    """Convert world positions to the generator frame (HumanML3D: y up, metres, floor y=0).

    ``unit_scale`` converts file units to metres (0.01 for centimetres). A z-up source is
    rotated (x, y, z) -> (x, z, -y), a proper rotation, so handedness is kept. The floor is
    the lowest point over the whole clip (HumanML3D's rule).
    """
    p = np.asarray(positions, dtype=np.float64) * unit_scale
    if up_axis == "z":
        p = np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)
    elif up_axis != "y":
        raise ValueError(f"up_axis must be 'y' or 'z', got {up_axis!r}")
    if put_on_floor:
        p = p.copy()
        p[..., 1] -= p[..., 1].min()
    return p


def generator_to_rep103(positions: np.ndarray) -> np.ndarray:
    """Generator frame (x left, y up, z forward for a body facing +Z) -> REP-103 (x fwd, y left, z up).

    A cyclic axis permutation, hence a proper rotation: x_rep = z, y_rep = x, z_rep = y.
    """
    p = np.asarray(positions)
    return p[..., [2, 0, 1]]


def rep103_to_generator(positions: np.ndarray) -> np.ndarray:
    """Inverse of :func:`generator_to_rep103`."""
    p = np.asarray(positions)
    return p[..., [1, 2, 0]]


def resample(positions: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Resample a ``(T, ...)`` sequence from ``src_fps`` to ``dst_fps`` by linear interpolation.

    Output frame k sits at time k/dst_fps; frames stop at the last source instant, so the
    clip is never extrapolated. 30 -> 20 fps is not an integer step, hence interpolation
    rather than HumanML3D's frame skipping.
    """
    x = np.asarray(positions, dtype=np.float64)
    if src_fps <= 0 or dst_fps <= 0:
        raise ValueError("fps must be positive")
    T = x.shape[0]
    if T < 2:
        return x.copy()
    duration = (T - 1) / src_fps
    n = int(math.floor(duration * dst_fps + 1e-9)) + 1
    t = np.arange(n) * (src_fps / dst_fps)  # in source-frame units
    i0 = np.clip(np.floor(t).astype(int), 0, T - 2)
    w = (t - i0).reshape((-1,) + (1,) * (x.ndim - 1))
    return x[i0] * (1.0 - w) + x[i0 + 1] * w


# file unit -> metres candidates for a skeleton of unknown unit (CMU's common BVH conversion uses its own unit)
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "inch": 0.0254, "mm": 0.001, "cmu": 0.056444}
HEAD_TO_ANKLE_M = (0.9, 2.2)  # plausible standing head-to-ankle height of a person, metres


def pick_mapping(bvh: BVHMotion, user_map: Path | None = None) -> JointMapping:
    """The joint mapping for ``bvh``: a user JSON joint map if given, else the first known skeleton whose joint
    names are all present. ValueError naming the closest known skeleton and the joints it misses."""
    import json

    from .skeleton import mapping_from_json

    if user_map is not None:
        m = mapping_from_json(json.loads(Path(user_map).read_text()), dataset=f"user map {Path(user_map).name}")
        missing = sorted(m.source_joints() - set(bvh.joint_names))
        if missing:
            raise ValueError(f"joint map {Path(user_map).name} names joints the BVH lacks: {missing}")
        return m
    for m in MAPPINGS.values():
        if joint_names_present(bvh, m.source_joints()):
            return m
    have = set(bvh.joint_names)
    best = max(MAPPINGS.values(), key=lambda m: len(m.source_joints() & have))
    missing = sorted(best.source_joints() - have)
    raise ValueError(f"skeleton not recognised: none of {list(MAPPINGS)} matches its joint names (closest: "
                     f"{best.dataset}, missing {missing}); give a joint map (SMPL-22 name -> joint name) as JSON")


def detect_units_and_up(bvh: BVHMotion, mapping: JointMapping) -> tuple[float, str]:
    """(file unit -> metres, up axis) from the motion itself (rest poses are often not upright, the Bandai-Namco
    one lies along x): the up axis is the one the head sits above the ankles along over the clip (median); the
    unit is the candidate (``UNIT_SCALES``) that gives a person's head-to-ankle height. ValueError when neither is
    plausible (a lying actor, an x-up skeleton, a giant or a doll)."""
    smpl = mapping.apply(forward_kinematics(bvh), bvh.joint_names)
    head = smpl[:, SMPL22_JOINT_NAMES.index("head")]
    ankles = smpl[:, [SMPL22_JOINT_NAMES.index("left_ankle"), SMPL22_JOINT_NAMES.index("right_ankle")]].mean(1)
    d = np.median(head - ankles, axis=0)
    axis = int(np.argmax(np.abs(d)))
    if axis == 0 or d[axis] <= 0:
        raise ValueError(f"cannot tell the up axis: over the clip the head is off the ankles by {d.round(3).tolist()}"
                         " (file units); expected +y or +z")
    height = float(np.linalg.norm(d))
    fits = {u: k for u, k in UNIT_SCALES.items() if HEAD_TO_ANKLE_M[0] <= height * k <= HEAD_TO_ANKLE_M[1]}
    if not fits:
        raise ValueError(f"cannot tell the unit: head-to-ankle height {height:.4g} file units is no person's in "
                         f"{list(UNIT_SCALES)}")
    unit = min(fits, key=lambda u: abs(height * fits[u] - 1.45))
    return fits[unit], "yz"[axis - 1]


def load_bvh_smpl22(
    path: str | os.PathLike,
    mapping: JointMapping | str = "bandai_namco",
    target_fps: float = 20.0,
    unit_scale: float | None = 0.01,
    up_axis: str | None = "y",
    max_bytes: int = DEFAULT_MAX_BYTES,
) -> np.ndarray:
    """BVH file -> SMPL-22 joint positions ``(T, 22, 3)`` in the generator frame at ``target_fps``.

    ``unit_scale`` / ``up_axis`` None: detected from the skeleton (:func:`detect_units_and_up`); the defaults are
    the Bandai-Namco data's (centimetres, y up)."""
    bvh = read_bvh(path, max_bytes=max_bytes)
    m = MAPPINGS[mapping] if isinstance(mapping, str) else mapping
    if unit_scale is None or up_axis is None:
        k, up = detect_units_and_up(bvh, m)
        unit_scale = k if unit_scale is None else unit_scale
        up_axis = up if up_axis is None else up_axis
    world = forward_kinematics(bvh)
    joints = m.apply(world, bvh.joint_names)
    joints = resample(to_generator_frame(joints, unit_scale, up_axis, put_on_floor=False), bvh.fps, target_fps)
    joints[..., 1] -= joints[..., 1].min()  # floor after resampling, so the lowest kept frame touches y=0
    return joints


def joint_names_present(bvh: BVHMotion, names: Sequence[str]) -> bool:
    """True if every name in ``names`` is a joint of ``bvh`` (for picking a mapping)."""
    return set(names) <= set(bvh.joint_names)
