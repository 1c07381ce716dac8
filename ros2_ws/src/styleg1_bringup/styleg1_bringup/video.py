"""The trial as a video people can read: the executed G1 beside its reference, on a floor with a grid.

1280x720 by default, MuJoCo offscreen (EGL / OSMesa: no GPU needed): the executed robot in its own colours, the
reference it tracked as a translucent blue ghost in the same place (the frame the tracker was following at each
state, from ``/tracker/status``), a camera that follows the pelvis from the side, a lit floor with a 0.5 m grid,
and an overlay with the request (content, style, lambda, seed), the time and the tracking error. The frames are
split between ``workers`` processes (each renders its part into its own MP4 segment; ffmpeg joins them without
re-encoding), so both cores render.
"""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

GHOST_RGBA = (0.35, 0.7, 1.0, 0.35)


@dataclass
class VideoJob:
    """Everything a worker needs (plain arrays: it is pickled to the worker process)."""

    t: np.ndarray                      # (T,) s, executed states
    root_pos: np.ndarray               # (T,3)
    root_quat_xyzw: np.ndarray         # (T,4)
    joints: np.ndarray                 # (T,29) robot table order
    ghost_root_pos: np.ndarray | None = None   # (T,3) the reference frame followed at each state
    ghost_root_quat_xyzw: np.ndarray | None = None
    ghost_joints: np.ndarray | None = None
    error: np.ndarray | None = None    # (T,) tracking error at each state
    title: str = ""
    width: int = 1280
    height: int = 720
    fps: float = 25.0
    frames: list[int] = field(default_factory=list)  # which of the T states to render


def _model(width: int, height: int):
    import mujoco

    from g1_robot.model import FLOOR_GEOM, ModelConfig, build_spec

    spec = build_spec(ModelConfig())
    tex = spec.add_texture(name="floor_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=512, height=512,
                           rgb1=[0.42, 0.45, 0.5], rgb2=[0.38, 0.41, 0.46], mark=mujoco.mjtMark.mjMARK_EDGE,
                           markrgb=[0.75, 0.78, 0.82])
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     width=512, height=3072, rgb1=[0.55, 0.65, 0.78], rgb2=[0.12, 0.14, 0.18])
    mat = spec.add_material(name="floor_grid", texrepeat=[2.0, 2.0], texuniform=True, reflectance=0.05)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    floor = next(g for g in spec.geoms if g.name == FLOOR_GEOM)
    floor.material, floor.rgba = mat.name, [1.0, 1.0, 1.0, 1.0]
    spec.worldbody.add_light(pos=[2.0, -3.0, 4.0], dir=[-0.4, 0.6, -0.7], diffuse=[0.5, 0.5, 0.5],
                             castshadow=False)
    spec.visual.global_.offwidth, spec.visual.global_.offheight = width, height
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.55, 0.55, 0.55]
    return spec.compile()


def _set_pose(model, data, qadr, pos, quat_xyzw, joints) -> None:
    import mujoco

    data.qpos[:3] = pos
    x, y, z, w = quat_xyzw
    data.qpos[3:7] = (w, x, y, z)
    data.qpos[qadr] = joints
    mujoco.mj_kinematics(model, data)


def _overlay(img: np.ndarray, lines: list[str]) -> np.ndarray:
    from PIL import Image, ImageDraw, ImageFont

    im = Image.fromarray(img)
    d = ImageDraw.Draw(im, "RGBA")
    size = max(14, img.shape[0] // 32)
    try:
        font = ImageFont.truetype("DejaVuSans.ttf", size)
    except OSError:
        font = ImageFont.load_default()
    pad, step = size // 2, int(size * 1.35)
    box_h = pad * 2 + step * len(lines)
    box_w = pad * 2 + max(int(d.textlength(s, font=font)) for s in lines)
    d.rectangle([0, 0, box_w, box_h], fill=(0, 0, 0, 140))
    for i, s in enumerate(lines):
        d.text((pad, pad + i * step), s, fill=(255, 255, 255, 255), font=font)
    return np.asarray(im)


def render_segment(job: VideoJob, out: str) -> str:
    """Render ``job.frames`` into the MP4 ``out`` (one worker's share)."""
    import mujoco

    from g1_robot import JOINT_NAMES
    from human_motion.render import write_mp4

    model = _model(job.width, job.height)
    data, ghost = mujoco.MjData(model), mujoco.MjData(model)
    qadr = np.array([model.joint(j).qposadr[0] for j in JOINT_NAMES])
    renderer = mujoco.Renderer(model, job.height, job.width)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.elevation, cam.azimuth = 3.6, -14.0, 120.0
    opt, pert = mujoco.MjvOption(), mujoco.MjvPerturb()
    frames = []
    for k in job.frames:
        _set_pose(model, data, qadr, job.root_pos[k], job.root_quat_xyzw[k], job.joints[k])
        cam.lookat[:] = [job.root_pos[k][0], job.root_pos[k][1], 0.65]
        renderer.update_scene(data, camera=cam)
        scene = renderer.scene
        if job.ghost_joints is not None:
            _set_pose(model, ghost, qadr, job.ghost_root_pos[k], job.ghost_root_quat_xyzw[k], job.ghost_joints[k])
            first = scene.ngeom
            mujoco.mjv_addGeoms(model, ghost, opt, pert, mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)
            for g in range(first, scene.ngeom):
                scene.geoms[g].rgba[:] = GHOST_RGBA
        img = renderer.render().copy()
        lines = [job.title, f"t {job.t[k] - job.t[0]:5.2f} s"
                 + (f"   tracking error {job.error[k]:.3f} rad" if job.error is not None else "")]
        if job.ghost_joints is not None:
            lines.append("grey: executed G1    blue: reference")
        frames.append(_overlay(img, lines))
    renderer.close()
    write_mp4(frames, Path(out), job.fps)
    return out


def render_trial_video(job: VideoJob, out: Path, fps_state: float, workers: int = 2) -> Path:
    """The MP4 of a trial; ``fps_state`` the states' rate (every n-th is rendered for ``job.fps``)."""
    every = max(1, int(round(fps_state / job.fps)))
    idx = list(range(0, len(job.t), every))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    workers = max(1, min(workers, len(idx) // 10 or 1))
    parts = [idx[i * len(idx) // workers:(i + 1) * len(idx) // workers] for i in range(workers)]
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        tmp = str(Path(tmp).resolve())  # absolute: ffmpeg's concat list resolves relative names against itself
        segs = [str(Path(tmp) / f"part{i}.mp4") for i in range(workers)]
        jobs = [VideoJob(**{**job.__dict__, "frames": p}) for p in parts]
        if workers == 1:
            render_segment(jobs[0], segs[0])
        else:
            # one fresh interpreter per worker (its own GL context; multiprocessing's spawn would re-run the
            # caller's main script, which a program fed on stdin does not have)
            procs = []
            for i, (j, seg) in enumerate(zip(jobs, segs)):
                f = Path(tmp) / f"job{i}.pkl"
                f.write_bytes(pickle.dumps(j))
                procs.append(subprocess.Popen([sys.executable, "-m", "styleg1_bringup.video", str(f), seg]))
            codes = [p.wait() for p in procs]
            if any(codes):
                raise RuntimeError(f"video workers failed with exit codes {codes}")
        listing = Path(tmp) / "parts.txt"
        listing.write_text("".join(f"file '{s}'\n" for s in segs))
        subprocess.run(["ffmpeg", "-y", "-loglevel", "error", "-f", "concat", "-safe", "0", "-i", str(listing),
                        "-c", "copy", str(out)], check=True)
    return out


if __name__ == "__main__":  # a worker: python -m styleg1_bringup.video JOB.pkl OUT.mp4
    render_segment(pickle.loads(Path(sys.argv[1]).read_bytes()), sys.argv[2])
