"""The G1 as a URDF and as a TF tree, both read from the same MJCF the simulator builds its model from.

RViz and Foxglove show a robot from ``/robot_description`` (URDF) and ``/tf``; a URDF kept beside the MJCF would
drift from it, so the URDF is written from the MJCF's body tree: one link per body (its visual meshes, with the
MJCF materials' colours), one revolute joint per hinge (axis, limits, origin = the child body's pos / quat in its
parent). The pelvis is the root; the floating base is the ``world -> pelvis`` transform.

``joint_transforms(q)`` gives the parent -> child transform of every joint at joint angles ``q`` (robot table
order) -- what robot_state_publisher would compute from /joint_states; ``prefix`` names a second tree (the
reference "ghost": ``reference/pelvis`` ...), which RViz's RobotModel ("TF prefix") and Foxglove's URDF layer
("frame prefix") draw with the same description.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from g1_robot.robot import JOINT_NAMES, mjcf_path
from styleg1_common.geometry import quat_mul

ROOT_LINK = "pelvis"


@dataclass(frozen=True)
class Visual:
    mesh_file: Path
    xyz: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Link:
    name: str
    parent: str | None                      # None for the root
    joint: str | None                       # the hinge that moves it (None: fixed to its parent)
    xyz: tuple[float, float, float]         # origin in the parent's frame
    quat_wxyz: tuple[float, float, float, float]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    limits: tuple[float, float] = (0.0, 0.0)
    visuals: tuple[Visual, ...] = ()


def _floats(text: str | None, default: tuple) -> tuple:
    return tuple(float(v) for v in text.split()) if text else default


@lru_cache(maxsize=1)
def kinematic_tree(mjcf: str | None = None) -> tuple[Link, ...]:
    """Every body under the world of the MJCF, parents before children."""
    path = Path(mjcf) if mjcf else mjcf_path()
    root = ET.parse(path).getroot()
    meshdir = path.parent / (root.find("compiler").get("meshdir", "") if root.find("compiler") is not None else "")
    meshes = {m.get("name"): meshdir / m.get("file") for m in root.iter("mesh") if m.get("file")}
    materials = {m.get("name"): _floats(m.get("rgba"), (0.7, 0.7, 0.7, 1.0)) for m in root.iter("material")}
    links: list[Link] = []

    def walk(body, parent: str | None) -> None:
        name = body.get("name")
        hinge = next((j for j in body.findall("joint") if j.get("type", "hinge") == "hinge"), None)
        visuals = tuple(
            Visual(meshes[g.get("mesh")], _floats(g.get("pos"), (0.0, 0.0, 0.0)),
                   _floats(g.get("quat"), (1.0, 0.0, 0.0, 0.0)),
                   materials.get(g.get("material"), (0.7, 0.7, 0.7, 1.0)))
            for g in body.findall("geom")
            if g.get("mesh") in meshes and g.get("class", "visual") == "visual")
        links.append(Link(
            name, parent, hinge.get("name") if hinge is not None else None,
            _floats(body.get("pos"), (0.0, 0.0, 0.0)) if parent else (0.0, 0.0, 0.0),
            _floats(body.get("quat"), (1.0, 0.0, 0.0, 0.0)) if parent else (1.0, 0.0, 0.0, 0.0),
            _floats(hinge.get("axis"), (0.0, 0.0, 1.0)) if hinge is not None else (0.0, 0.0, 1.0),
            _floats(hinge.get("range"), (0.0, 0.0)) if hinge is not None else (0.0, 0.0),
            visuals))
        for child in body.findall("body"):
            walk(child, name)

    for top in root.find("worldbody").findall("body"):
        walk(top, None)
    moved = {lk.joint for lk in links if lk.joint}
    missing = [j for j in JOINT_NAMES if j not in moved]
    if missing:
        raise ValueError(f"{path}: the robot table's joints {missing} are not hinges of the MJCF")
    return tuple(links)


def _rpy(quat_wxyz) -> str:
    w, x, y, z = quat_wxyz
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return f"{roll:.9g} {pitch:.9g} {yaw:.9g}"


def _xyz(v) -> str:
    return " ".join(f"{float(c):.9g}" for c in v)


def urdf(mesh_uri_prefix: str = "file://", name: str = "g1_29dof", prefix: str = "",
         rgba: tuple[float, float, float, float] | None = None) -> str:
    """The URDF text. Meshes are ``<mesh_uri_prefix><absolute path>`` (file:// resolves in RViz and Foxglove
    desktop on this machine; a ``package://`` prefix suits a robot PC with the meshes installed). ``prefix``
    names every link (the reference ghost: "reference/", drawn by any viewer without a prefix setting), ``rgba``
    one colour for every mesh (the ghost's translucent one)."""
    out = ['<?xml version="1.0"?>', f'<robot name="{name}">']
    colours: dict[tuple, str] = {}
    for lk in kinematic_tree():
        for v in lk.visuals:
            colours.setdefault(rgba or v.rgba, f"c{len(colours)}")
    for rgba, cname in colours.items():
        out.append(f'  <material name="{cname}"><color rgba="{_xyz(rgba)}"/></material>')
    for lk in kinematic_tree():
        out.append(f'  <link name="{prefix}{lk.name}">')
        for v in lk.visuals:
            uri = mesh_uri_prefix + str(v.mesh_file.resolve())
            out.append(f'    <visual><origin xyz="{_xyz(v.xyz)}" rpy="{_rpy(v.quat_wxyz)}"/>'
                       f'<geometry><mesh filename="{uri}"/></geometry>'
                       f'<material name="{colours[rgba or v.rgba]}"/></visual>')
        out.append("  </link>")
        if lk.parent is None:
            continue
        kind = "revolute" if lk.joint else "fixed"
        jname = prefix + (lk.joint or f"{lk.parent}_to_{lk.name}")
        out.append(f'  <joint name="{jname}" type="{kind}"><parent link="{prefix}{lk.parent}"/>'
                   f'<child link="{prefix}{lk.name}"/>'
                   f'<origin xyz="{_xyz(lk.xyz)}" rpy="{_rpy(lk.quat_wxyz)}"/>'
                   + (f'<axis xyz="{_xyz(lk.axis)}"/><limit lower="{lk.limits[0]:.9g}" upper="{lk.limits[1]:.9g}" '
                      f'effort="1000" velocity="100"/>' if lk.joint else "") + "</joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


@lru_cache(maxsize=1)
def _joint_arrays() -> tuple:
    """The non-root links as arrays (parents, children, origins, rotations, axes, table index or -1)."""
    index = {n: i for i, n in enumerate(JOINT_NAMES)}
    links = [lk for lk in kinematic_tree() if lk.parent is not None]
    axes = np.array([lk.axis for lk in links], dtype=np.float64)
    axes /= np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-12)
    return ([lk.parent for lk in links], [lk.name for lk in links],
            np.array([lk.xyz for lk in links], dtype=np.float64), np.array([lk.quat_wxyz for lk in links], dtype=np.float64),
            axes, np.array([index.get(lk.joint, -1) for lk in links]))


def joint_transforms(q, prefix: str = "") -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(parent frame, child frame, xyz, quat_wxyz) of every non-root link at joint angles ``q`` (table order)."""
    parents, children, xyz, origin_rot, axes, ix = _joint_arrays()
    q = np.asarray(q, dtype=np.float64)
    angle = np.where(ix >= 0, q[np.maximum(ix, 0)], 0.0)
    turn = np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * axes], axis=1)
    rot = quat_mul(origin_rot, turn)  # all links at once (0.6 ms one by one)
    return [(prefix + p, prefix + c, xyz[i], rot[i]) for i, (p, c) in enumerate(zip(parents, children))]


def link_poses(base_pos, base_quat_wxyz, q) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World (position, quat_wxyz) of every link: the floating base chained with ``joint_transforms(q)`` -- what a
    TF listener computes from /tf (viewers, videos and tests use this one chain)."""
    from styleg1_common.geometry import quat_rotate

    poses = {ROOT_LINK: (np.asarray(base_pos, dtype=np.float64), np.asarray(base_quat_wxyz, dtype=np.float64))}
    for parent, child, xyz, rot in joint_transforms(q):
        p, r = poses[parent]
        poses[child] = (p + quat_rotate(r, xyz), quat_mul(r, rot))
    return poses
