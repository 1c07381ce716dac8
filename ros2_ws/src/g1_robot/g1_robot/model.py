"""Build the MuJoCo model of the G1 that the bridge, tracker training and evaluation all simulate.

One builder, so that the PD law (MuJoCo position actuators: tau = kp (q* - q) - kd dq, clipped to the
motor's effort limit), armature, contacts and solver are identical wherever the robot is simulated. Only
the timestep and the foot collision model are options: training may run 200 Hz with one box per foot,
validated against the bridge's 1 kHz capsule feet.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from g1_robot import FOOT_BODIES, JOINT_NAMES, mjcf_path, robot_table

FootModel = Literal["capsules", "box"]
Jacobian = Literal["auto", "dense", "sparse"]
_JACOBIAN = {"auto": mujoco.mjtJacobian.mjJAC_AUTO, "dense": mujoco.mjtJacobian.mjJAC_DENSE,
             "sparse": mujoco.mjtJacobian.mjJAC_SPARSE}

FLOOR_GEOM = "floor"
# Bounding box of the seven foot capsules of the MJCF (foot frame): centre and half sizes, metres.
_FOOT_BOX_POS = (0.039, 0.0, -0.025)
_FOOT_BOX_HALF = (0.0965, 0.036, 0.01)
FOOT_FRICTION = 0.6  # the foot geoms have priority 1, so this is the foot-floor friction


@dataclass(frozen=True)
class ModelConfig:
    """What may differ between the bridge's model and a training model."""

    timestep: float = 0.001          # s; the bridge runs its PD loop at 1 kHz
    gain_set: str = "stiff"          # initial actuator gains (targets may override per command)
    foot: FootModel = "capsules"     # "box": one box per foot, ~2x cheaper contacts (training)
    self_collision: bool = True
    solver_iterations: int = 10
    ls_iterations: int = 20
    visual_meshes: bool = True       # False drops the STL visuals (faster compile, nothing to render)
    # The constraint Jacobian's storage: the same equations, another linear algebra. "auto" picks dense for
    # the G1's 35 dofs; sparse makes the 200 Hz box-foot training step ~19 % cheaper (nefc ~45) and the 1 kHz
    # capsule step ~8 % (nefc ~140), with trajectories equal to 1e-14 after 100 steps (round-off, then the
    # chaos of contacts). The bridge and evaluation keep "auto" so their figures stay comparable.
    jacobian: Jacobian = "auto"


def actuator_name(joint: str) -> str:
    return joint.removesuffix("_joint")


def build_spec(cfg: ModelConfig = ModelConfig()) -> mujoco.MjSpec:
    table = robot_table()
    spec = mujoco.MjSpec.from_file(str(mjcf_path()))
    spec.option.timestep = cfg.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.iterations = cfg.solver_iterations
    spec.option.ls_iterations = cfg.ls_iterations
    spec.option.jacobian = _JACOBIAN[cfg.jacobian]

    # Ground plane and light.
    spec.worldbody.add_geom(
        name=FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05],
        contype=1, conaffinity=1, condim=3, friction=[1.0, 0.005, 0.0001], rgba=[0.55, 0.6, 0.65, 1.0],
    )
    spec.worldbody.add_light(pos=[0.0, 0.0, 4.0], dir=[0.0, 0.0, -1.0], diffuse=[0.8, 0.8, 0.8])

    # Collision geoms: feet condim 3 with priority over the floor; everything else frictionless (condim 1).
    foot_bodies = set(FOOT_BODIES)
    for geom in list(spec.geoms):
        name = geom.name or ""
        if not name.endswith("_collision"):
            if not cfg.visual_meshes and geom.type == mujoco.mjtGeom.mjGEOM_MESH:
                spec.delete(geom)
            continue
        is_foot = name.startswith(("left_foot", "right_foot"))
        geom.contype = 1 if cfg.self_collision else 0
        geom.conaffinity = 1
        geom.condim = 3 if is_foot else 1
        geom.priority = 1 if is_foot else 0
        if is_foot:
            geom.friction = [FOOT_FRICTION, 0.005, 0.0001]
        if is_foot and cfg.foot == "box":
            spec.delete(geom)
    if cfg.foot == "box":
        for side, body_name in zip(("left", "right"), FOOT_BODIES):
            assert body_name in foot_bodies
            spec.body(body_name).add_geom(
                name=f"{side}_footbox_collision", type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=list(_FOOT_BOX_POS), size=list(_FOOT_BOX_HALF), contype=1 if cfg.self_collision else 0,
                conaffinity=1, condim=3, priority=1, friction=[FOOT_FRICTION, 0.005, 0.0001],
                group=3, rgba=[0.2, 0.6, 0.2, 0.3], density=0.0,
            )
    if not cfg.visual_meshes:
        for mesh in list(spec.meshes):
            spec.delete(mesh)

    # Motors: armature on the joint, PD as a position actuator with the effort limit as force range.
    kp, kd = table.gains(cfg.gain_set)
    for i, joint in enumerate(JOINT_NAMES):
        spec.joint(joint).armature = float(table.armature[i])
        act = spec.add_actuator()
        act.name = actuator_name(joint)
        act.target = joint
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        gain = np.zeros(10)
        gain[0] = kp[i]
        bias = np.zeros(10)
        bias[1], bias[2] = -kp[i], -kd[i]
        act.gainprm = gain
        act.biasprm = bias
        act.forcelimited = True
        act.forcerange = [-float(table.effort_limit[i]), float(table.effort_limit[i])]
        act.ctrllimited = False
    return spec


def build_model(cfg: ModelConfig = ModelConfig()) -> mujoco.MjModel:
    return build_spec(cfg).compile()


@dataclass(frozen=True)
class ModelIndex:
    """Addresses of the things the cores read and write, resolved by name (never by position)."""

    qpos_adr: np.ndarray      # (29,) joint qpos addresses in table order
    dof_adr: np.ndarray       # (29,) joint dof addresses in table order
    actuator_ids: np.ndarray  # (29,) actuator ids in table order
    root_body: int
    torso_body: int
    foot_bodies: np.ndarray   # (2,)
    floor_geom: int
    foot_geoms: tuple[np.ndarray, np.ndarray]  # collision geoms of the left / right foot
    gyro_adr: int
    acc_adr: int
    imu_site: int

    @staticmethod
    def of(model: mujoco.MjModel) -> "ModelIndex":
        from g1_robot import IMU_SITE, ROOT_BODY, TORSO_BODY

        qadr = np.array([model.joint(j).qposadr[0] for j in JOINT_NAMES])
        dadr = np.array([model.joint(j).dofadr[0] for j in JOINT_NAMES])
        act = np.array([model.actuator(actuator_name(j)).id for j in JOINT_NAMES])
        feet = np.array([model.body(b).id for b in FOOT_BODIES])
        foot_geoms = []
        for b in feet:
            ids = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b and model.geom_contype[g] | model.geom_conaffinity[g]]
            foot_geoms.append(np.array(ids, dtype=np.int64))
        return ModelIndex(
            qpos_adr=qadr, dof_adr=dadr, actuator_ids=act,
            root_body=model.body(ROOT_BODY).id, torso_body=model.body(TORSO_BODY).id, foot_bodies=feet,
            floor_geom=model.geom(FLOOR_GEOM).id, foot_geoms=(foot_geoms[0], foot_geoms[1]),
            gyro_adr=int(model.sensor("imu_ang_vel").adr[0]), acc_adr=int(model.sensor("imu_lin_acc").adr[0]),
            imu_site=model.site(IMU_SITE).id,
        )
