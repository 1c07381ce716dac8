"""The URDF and TF tree written from the MJCF put every link where MuJoCo puts it, and the URDF parses."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from g1_robot import JOINT_NAMES, NUM_JOINTS, robot_table
from g1_robot.model import ModelConfig, build_model
from g1_robot.urdf import kinematic_tree, link_poses, urdf


def test_the_tf_tree_matches_mujoco_forward_kinematics():
    m = build_model(ModelConfig())
    d = mujoco.MjData(m)
    table = robot_table()
    rng = np.random.default_rng(0)
    q = table.lower + rng.uniform(0.2, 0.8, NUM_JOINTS) * (table.upper - table.lower)
    base_pos, base_quat = np.array([0.3, -0.2, 0.9]), np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3])
    d.qpos[:3], d.qpos[3:7] = base_pos, base_quat
    for i, name in enumerate(JOINT_NAMES):
        d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = q[i]
    mujoco.mj_kinematics(m, d)
    poses = link_poses(base_pos, base_quat, q)
    assert len(poses) == m.nbody - 1  # every body but the world
    for name, (p, r) in poses.items():
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        assert np.allclose(p, d.xpos[b], atol=1e-6), name
        assert min(np.abs(r - d.xquat[b]).max(), np.abs(r + d.xquat[b]).max()) < 1e-6, name


def test_the_urdf_has_every_joint_with_the_table_limits_and_existing_meshes():
    doc = ET.fromstring(urdf())
    joints = {j.get("name"): j for j in doc.findall("joint") if j.get("type") == "revolute"}
    assert set(joints) == set(JOINT_NAMES)
    table = robot_table()
    for i, name in enumerate(JOINT_NAMES):
        lim = joints[name].find("limit")
        assert abs(float(lim.get("lower")) - table.lower[i]) < 1e-3 and abs(float(lim.get("upper")) - table.upper[i]) < 1e-3
    links = {lk.get("name") for lk in doc.findall("link")}
    assert links == {lk.name for lk in kinematic_tree()}
    meshes = [m.get("filename") for m in doc.iter("mesh")]
    assert len(meshes) >= 30 and all(f.startswith("file:///") for f in meshes)
    from pathlib import Path

    assert all(Path(f[len("file://"):]).is_file() for f in meshes)
