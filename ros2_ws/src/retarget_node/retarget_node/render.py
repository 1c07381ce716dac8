"""Render the human skeleton beside the retargeted G1 (MuJoCo offscreen), as GIF or MP4.

    python -m retarget_node.render --bvh CLIP.bvh --out clip.gif [--reference cached.npz] [--fps 15]

Offscreen GL: MUJOCO_GL=egl (Mesa's EGL works without a GPU, packages libegl1 + libegl-mesa0) is the default;
MUJOCO_GL=osmesa (libosmesa6) also works. MP4 needs ffmpeg (requirements/apt.txt).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from human_motion.skeleton import SMPL22_PARENTS  # noqa: E402

HUMAN_OFFSET = np.array([0.0, 1.0, 0.0])  # the skeleton is drawn 1 m to the robot's left


def _add_capsule(scene, a, b, radius, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, np.asarray(a, dtype=np.float64),
                         np.asarray(b, dtype=np.float64))
    scene.ngeom += 1


def render_frames(ref, human: np.ndarray | None = None, width: int = 480, height: int = 320, every: int = 2):
    from g1_robot import JOINT_NAMES
    from g1_robot.model import ModelConfig, build_model

    model = build_model(ModelConfig())
    data = mujoco.MjData(model)
    qadr = np.array([model.joint(j).qposadr[0] for j in JOINT_NAMES])
    renderer = mujoco.Renderer(model, height, width)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.elevation, cam.azimuth = 3.2, -12.0, 150.0
    frames = []
    names = list(ref.joint_names)
    idx = [names.index(n) for n in JOINT_NAMES]
    for t in range(0, ref.num_frames, every):
        data.qpos[:3] = ref.root_position[t]
        x, y, z, w = ref.root_orientation[t]
        data.qpos[3:7] = (w, x, y, z)
        data.qpos[qadr] = ref.joint_positions[t][idx]
        mujoco.mj_kinematics(model, data)
        cam.lookat[:] = ref.root_position[t] + 0.5 * HUMAN_OFFSET
        cam.lookat[2] = 0.6
        renderer.update_scene(data, camera=cam)
        if human is not None:
            p = human[min(t, len(human) - 1)] + HUMAN_OFFSET
            for j, par in enumerate(SMPL22_PARENTS):
                if par >= 0:
                    _add_capsule(renderer.scene, p[par], p[j], 0.025, (0.85, 0.45, 0.2, 1.0))
        frames.append(renderer.render().copy())
    renderer.close()
    return frames


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bvh", type=Path, help="source clip (retargeted now unless --reference is given)")
    ap.add_argument("--reference", type=Path, help="a cached reference .npz (from retarget_node.batch)")
    ap.add_argument("--out", type=Path, required=True, help=".gif or .mp4")
    ap.add_argument("--fps", type=float, default=15.0, help="output frame rate (every other 30 Hz frame by default)")
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=320)
    a = ap.parse_args(argv)
    import imageio.v2 as imageio

    from g1_robot.reference import G1Reference

    from .core import retarget
    from .human_input import load_bvh_rep103

    if a.reference:
        ref = G1Reference.load(a.reference)
    elif a.bvh:
        j, fps = load_bvh_rep103(a.bvh)
        ref = retarget(j, fps, check_feasibility=False)
    else:
        ap.error("give --bvh or --reference")
    human = ref.extras.get("human_joints_raw")
    every = max(1, int(round(ref.fps / a.fps)))
    frames = render_frames(ref, None if human is None else np.asarray(human, dtype=np.float64), a.width, a.height, every)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    if a.out.suffix.lower() == ".gif":
        imageio.mimsave(a.out, frames, duration=1.0 / (ref.fps / every), loop=0)
    else:
        imageio.mimsave(a.out, frames, fps=ref.fps / every)
    print(f"wrote {a.out} ({len(frames)} frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
