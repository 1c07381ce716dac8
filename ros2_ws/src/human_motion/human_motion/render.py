"""Look at motion: stick-figure GIF/MP4 of one clip or of 2-3 side by side, and a contact plot.

From Python::

    from human_motion.render import load_motion, render_animation, plot_contacts_trajectory
    render_animation([content, exemplar, result], "cmp.gif", titles=["content", "exemplar", "result"])

From a shell::

    python -m human_motion.render a.bvh [b.npy c.npy] --out x.gif [--plot x.png] [--mp4]

Inputs: a BVH (any mapped skeleton, read with :func:`bvh.load_bvh_smpl22`), or a ``.npy``
holding SMPL-22 joints ``(T, 22, 3)`` (generator frame: y up, metres) or 263-dim features
``(T, 263)`` (raw; pass ``stats`` / ``--stats`` if they are normalised), which go through ``J(.)``.
The figure is drawn with an orthographic camera that follows the pelvis; the ground grid
and the pelvis path show the travel. MP4 needs an ``ffmpeg`` binary (Debian package
``ffmpeg``, listed in requirements/apt.txt) or the imageio-ffmpeg package.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
from pathlib import Path
from typing import Sequence

import numpy as np

from .features import FEATURE_DIM, FeatureStats, joints_from_features
from .metrics import contact_frames, fsf
from .skeleton import FEET, NUM_JOINTS, SMPL22_JOINT_NAMES, SMPL22_PARENTS

_LEFT = {i for i, n in enumerate(SMPL22_JOINT_NAMES) if n.startswith("left")}
_RIGHT = {i for i, n in enumerate(SMPL22_JOINT_NAMES) if n.startswith("right")}
_COLORS = {"left": "#1f77b4", "right": "#d62728", "mid": "#222222"}


class RenderError(ValueError):
    """Input that cannot be rendered (unknown file type, wrong array shape, NaN)."""


def load_motion(path: str | os.PathLike, stats: FeatureStats | str | os.PathLike | None = None) -> np.ndarray:
    """BVH / .npy (joints or features) -> joints ``(T, 22, 3)`` (y up, metres)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: file not found")
    suffix = p.suffix.lower()
    if suffix == ".bvh":
        from .bvh import load_bvh_smpl22
        return load_bvh_smpl22(p)
    if suffix != ".npy":
        raise RenderError(f"{p}: unsupported file type {suffix!r} (use .bvh or .npy)")
    try:
        arr = np.load(p, allow_pickle=False)
    except ValueError as e:
        raise RenderError(f"{p}: not a plain numeric .npy ({e})") from None
    if isinstance(stats, (str, os.PathLike)):
        stats = FeatureStats.load(stats)
    return as_joints(arr, stats, name=str(p))


def as_joints(arr: np.ndarray, stats: FeatureStats | None = None, name: str = "motion") -> np.ndarray:
    """Joints ``(T, 22, 3)`` / ``(T, 66)`` or features ``(T, 263)`` -> joints ``(T, 22, 3)``."""
    a = np.asarray(arr, dtype=np.float64)
    if a.ndim == 3 and a.shape[1:] == (NUM_JOINTS, 3):
        j = a
    elif a.ndim == 2 and a.shape[1] == NUM_JOINTS * 3:
        j = a.reshape(len(a), NUM_JOINTS, 3)
    elif a.ndim == 2 and a.shape[1] == FEATURE_DIM:
        if stats is not None:
            a = stats.denormalize(a)
        j = joints_from_features(a)
    else:
        raise RenderError(f"{name}: expected joints (T, 22, 3) or features (T, 263), got shape {a.shape}")
    if len(j) < 1:
        raise RenderError(f"{name}: no frames")
    if not np.all(np.isfinite(j)):
        raise RenderError(f"{name}: NaN or infinite values")
    return j


def _camera(azim_deg: float, elev_deg: float) -> tuple[np.ndarray, np.ndarray]:
    a, e = np.deg2rad(azim_deg), np.deg2rad(elev_deg)
    c = np.array([np.cos(e) * np.sin(a), np.sin(e), np.cos(e) * np.cos(a)])  # towards the camera
    f = -c
    right = np.cross(f, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    return right, up


def _bone_color(j: int) -> str:
    return _COLORS["left"] if j in _LEFT else _COLORS["right"] if j in _RIGHT else _COLORS["mid"]


def render_frames(motions: Sequence[np.ndarray] | np.ndarray, titles: Sequence[str] | None = None, stride: int = 1,
                  max_frames: int | None = None, azim: float = 30.0, elev: float = 15.0, panel_px: int = 240,
                  fps: float = 20.0) -> list[np.ndarray]:
    """RGB frames ``(H, W, 3)`` uint8 of the clips side by side (shorter clips hold their last pose)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if isinstance(motions, np.ndarray) and motions.ndim == 3:
        motions = [motions]
    clips = [as_joints(m, name=f"clip {i}") for i, m in enumerate(motions)]
    if not clips:
        raise RenderError("nothing to render")
    if titles is not None and len(titles) != len(clips):
        raise RenderError(f"{len(titles)} titles for {len(clips)} clips")
    T = max(len(c) for c in clips)
    idx = list(range(0, T, max(1, int(stride))))
    if max_frames is not None:
        idx = idx[:max(1, int(max_frames))]
    right, up = _camera(azim, elev)
    n = len(clips)
    dpi = 80
    fig, axes = plt.subplots(1, n, figsize=(panel_px * n / dpi, panel_px * 1.15 / dpi), dpi=dpi, squeeze=False)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.9, wspace=0.02)
    artists = []
    grid = np.arange(-3.0, 3.01, 0.5)
    for k, (ax, clip) in enumerate(zip(axes[0], clips)):
        ax.set_aspect("equal")
        ax.set_xticks([]); ax.set_yticks([])
        ax.set_xlim(-0.95, 0.95)
        ax.set_ylim(-0.35, 1.85)
        if titles is not None:
            ax.set_title(titles[k], fontsize=10)
        grid_lines = [ax.plot([], [], color="#cccccc", lw=0.6, zorder=0)[0] for _ in range(2 * len(grid))]
        path_line, = ax.plot([], [], color="#2ca02c", lw=1.0, alpha=0.7, zorder=1)
        bones = [ax.plot([], [], color=_bone_color(j), lw=2.2, solid_capstyle="round", zorder=3)[0]
                 for j in range(1, NUM_JOINTS)]
        feet = ax.scatter(np.zeros(2), np.zeros(2), s=18, zorder=4, c="#ff7f0e")
        label = ax.text(0.02, 0.02, "", transform=ax.transAxes, fontsize=8, color="#555555")
        contacts = contact_frames(clip[:, list(FEET)], up_axis="y")
        artists.append((clip, grid_lines, path_line, bones, feet, label, contacts))

    frames = []
    for t in idx:
        for clip, grid_lines, path_line, bones, feet, label, contacts in artists:
            ti = min(t, len(clip) - 1)
            pose = clip[ti]
            centre = np.array([pose[0, 0], 0.0, pose[0, 2]])
            def proj(p):  # noqa: E306 - local helper over the current centre
                q = np.asarray(p) - centre
                return q @ right, q @ up
            gx0, gz0 = np.floor(centre[0] * 2) / 2, np.floor(centre[2] * 2) / 2
            for g, line in zip(grid, grid_lines[:len(grid)]):
                u, v = proj(np.array([[gx0 + g, 0, gz0 - 3], [gx0 + g, 0, gz0 + 3]]))
                line.set_data(u, v)
            for g, line in zip(grid, grid_lines[len(grid):]):
                u, v = proj(np.array([[gx0 - 3, 0, gz0 + g], [gx0 + 3, 0, gz0 + g]]))
                line.set_data(u, v)
            trail = clip[: ti + 1, 0] * np.array([1.0, 0.0, 1.0])
            u, v = proj(trail)
            path_line.set_data(u, v)
            pu, pv = proj(pose)
            for j, line in zip(range(1, NUM_JOINTS), bones):
                p = SMPL22_PARENTS[j]
                line.set_data([pu[p], pu[j]], [pv[p], pv[j]])
            fu, fv = proj(pose[list(FEET)])
            feet.set_offsets(np.stack([fu, fv], -1))
            feet.set_color(["#ff7f0e" if contacts[ti, i] else "none" for i in range(2)])
            label.set_text(f"{ti / fps:5.2f} s")
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        frames.append(buf)
    plt.close(fig)
    return frames


def _write_mp4(frames: list[np.ndarray], out: Path, fps: float) -> None:
    h, w = frames[0].shape[:2]
    h2, w2 = h - h % 2, w - w % 2  # yuv420p needs even sizes
    exe = shutil.which("ffmpeg")
    if exe is None:
        try:
            import imageio_ffmpeg  # type: ignore
            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except ImportError:
            raise RuntimeError("MP4 needs ffmpeg: apt-get install ffmpeg (requirements/apt.txt) "
                               "or pip install imageio-ffmpeg; GIF output works without it") from None
    cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w2}x{h2}",
           "-r", f"{fps:g}", "-i", "-", "-pix_fmt", "yuv420p", "-vcodec", "libx264", str(out)]
    data = b"".join(np.ascontiguousarray(f[:h2, :w2]).tobytes() for f in frames)
    proc = subprocess.run(cmd, input=data, capture_output=True)
    if proc.returncode != 0:
        raise RuntimeError(f"ffmpeg failed writing {out}: {proc.stderr.decode(errors='replace')[-400:]}")


def render_animation(motions: Sequence[np.ndarray] | np.ndarray, out: str | os.PathLike,
                     titles: Sequence[str] | None = None, fps: float = 20.0, stride: int = 1,
                     max_frames: int | None = None, **kw) -> Path:
    """Write a GIF (``.gif``) or MP4 (``.mp4``) of one clip or several side by side; returns the path."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise RenderError(f"{out}: output must end in .gif or .mp4")
    frames = render_frames(motions, titles, stride, max_frames, fps=fps, **kw)
    out.parent.mkdir(parents=True, exist_ok=True)
    play_fps = fps / max(1, int(stride))
    if suffix == ".gif":
        import imageio.v3 as iio
        iio.imwrite(out, np.stack(frames), extension=".gif", duration=1000.0 / play_fps, loop=0)
    else:
        _write_mp4(frames, out, play_fps)
    return out


def plot_contacts_trajectory(joints: np.ndarray, out: str | os.PathLike, fps: float = 20.0,
                             title: str | None = None) -> Path:
    """PNG: top-view pelvis/feet paths with contact frames, foot heights with the contact rule, foot speeds."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    j = as_joints(joints)
    feet = j[:, list(FEET)]
    c = contact_frames(feet, up_axis="y")
    t = np.arange(len(j)) / fps
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    ax[0].plot(j[:, 0, 0], j[:, 0, 2], color="#2ca02c", label="pelvis")
    for k, (name, col) in enumerate((("left foot", _COLORS["left"]), ("right foot", _COLORS["right"]))):
        ax[0].plot(feet[:, k, 0], feet[:, k, 2], color=col, lw=0.8, alpha=0.6, label=name)
        ax[0].scatter(feet[c[:, k], k, 0], feet[c[:, k], k, 2], s=6, color=col)
        ax[1].plot(t, feet[:, k, 1], color=col, label=name)
        ax[1].fill_between(t, 0, 1, where=c[:, k], transform=ax[1].get_xaxis_transform(), color=col, alpha=0.12,
                           step="mid")
        sp = np.r_[np.nan, np.linalg.norm(np.diff(feet[:, k], axis=0), axis=-1)]
        ax[2].plot(t, sp, color=col, label=name)
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].set_xlabel("x (m)"); ax[0].set_ylabel("z (m)"); ax[0].set_title("top view (dots: contact frames)")
    ax[0].legend(fontsize=8)
    ax[1].axhline(0.05, color="k", ls="--", lw=0.8, label="0.05 m")
    ax[1].set_xlabel("time (s)"); ax[1].set_ylabel("foot height (m)"); ax[1].set_title("height (shaded: contact)")
    ax[1].legend(fontsize=8)
    ax[2].axhline(0.02, color="k", ls="--", lw=0.8, label="0.02 m/frame")
    ax[2].set_xlabel("time (s)"); ax[2].set_ylabel("displacement (m/frame)"); ax[2].set_title("foot displacement")
    ax[2].legend(fontsize=8)
    head = title + ": " if title else ""
    fig.suptitle(f"{head}FSF {fsf(j, fps):.5f} m/frame, contact frames L {c[:, 0].mean():.0%} R {c[:, 1].mean():.0%}")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Render motion clips (BVH or .npy joints/features) as a stick figure.")
    p.add_argument("inputs", nargs="+", help="1-3 clips: .bvh, or .npy with (T, 22, 3) joints or (T, 263) features")
    p.add_argument("--out", required=True, help="output .gif or .mp4")
    p.add_argument("--titles", nargs="*", default=None, help="one title per clip (default: file names)")
    p.add_argument("--fps", type=float, default=20.0, help="frame rate of .npy inputs and of the playback")
    p.add_argument("--stride", type=int, default=1, help="draw every k-th frame")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--stats", default=None, help="FeatureStats .npz, if .npy features are normalised")
    p.add_argument("--mp4", action="store_true", help="also write an .mp4 beside a .gif")
    p.add_argument("--plot", default=None, help="also write the contact/trajectory plot of the first clip (.png)")
    a = p.parse_args(argv)
    try:
        clips = [load_motion(x, a.stats) for x in a.inputs]
        titles = a.titles if a.titles else [Path(x).stem for x in a.inputs]
        out = render_animation(clips, a.out, titles, fps=a.fps, stride=a.stride, max_frames=a.max_frames)
        print(f"wrote {out}")
        if a.mp4 and out.suffix.lower() == ".gif":
            print(f"wrote {render_animation(clips, out.with_suffix('.mp4'), titles, fps=a.fps, stride=a.stride, max_frames=a.max_frames)}")
        if a.plot:
            print(f"wrote {plot_contacts_trajectory(clips[0], a.plot, a.fps, titles[0])}")
    except (RenderError, FileNotFoundError, RuntimeError, ValueError) as e:
        print(f"error: {e}")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


write_mp4 = _write_mp4  # public name: the one MP4 writer of the project (analysis videos use it too)
