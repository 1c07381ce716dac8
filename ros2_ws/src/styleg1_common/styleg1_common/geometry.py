"""Quaternions, rotations and heading/tilt angles: the one home for them in StyleG1.

Two quaternion orders meet in this project: ROS messages and the retargeter use REP-103 ``x y z w``;
MuJoCo, the simulator core, the policy's observations and HumanML3D's features use ``w x y z``. Functions
say which in their names (``*_wxyz`` / ``*_xyzw``) and take arrays of any leading shape ``(..., 4)``, so
one implementation serves a single state, a trajectory and a batch of training environments.
"""
from __future__ import annotations

import numpy as np


def xyzw_to_wxyz(q) -> np.ndarray:
    return np.asarray(q, dtype=np.float64)[..., [3, 0, 1, 2]]


def wxyz_to_xyzw(q) -> np.ndarray:
    return np.asarray(q, dtype=np.float64)[..., [1, 2, 3, 0]]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (..., 4) w x y z quaternions."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (= inverse of a unit quaternion), w x y z."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) vectors by unit (..., 4) w x y z quaternions."""
    qv = q[..., 1:]
    uv = np.cross(qv, v)
    uuv = np.cross(qv, uv)
    return v + 2.0 * (q[..., :1] * uv + uuv)


def quat_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Shortest-arc rotation (w x y z) taking direction u onto direction v."""
    axis = np.cross(u, v)
    w = np.sqrt((u ** 2).sum(-1) * (v ** 2).sum(-1)) + (u * v).sum(-1)
    q = np.concatenate([w[..., None], axis], axis=-1)
    return q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-12)


def quat_to_matrix_wxyz(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit w x y z -> (..., 3, 3) rotation matrices."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def quat_to_cont6d_wxyz(q: np.ndarray) -> np.ndarray:
    """The first two columns of the rotation matrix, concatenated (HumanML3D's 6-D rotation layout)."""
    r = quat_to_matrix_wxyz(q)
    return np.concatenate([r[..., :, 0], r[..., :, 1]], axis=-1)


def rpy_from_wxyz(q: np.ndarray) -> np.ndarray:
    """(..., 4) w x y z -> (..., 3) roll, pitch, yaw (intrinsic Z-Y-X, as REP-103 rpy)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def rpy_from_xyzw(q: np.ndarray) -> np.ndarray:
    return rpy_from_wxyz(xyzw_to_wxyz(q))


def yaw_from_wxyz(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def yaw_from_xyzw(q: np.ndarray) -> np.ndarray:
    return yaw_from_wxyz(xyzw_to_wxyz(q))


def rot_z(yaw: np.ndarray) -> np.ndarray:
    """(...,) angles -> (..., 3, 3) rotations about z."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    r = np.zeros(yaw.shape + (3, 3))
    r[..., 0, 0], r[..., 0, 1], r[..., 1, 0], r[..., 1, 1], r[..., 2, 2] = c, -s, s, c, 1.0
    return r


def rot_y(pitch: np.ndarray) -> np.ndarray:
    """(...,) angles -> (..., 3, 3) rotations about y."""
    pitch = np.asarray(pitch, dtype=np.float64)
    c, s = np.cos(pitch), np.sin(pitch)
    r = np.zeros(pitch.shape + (3, 3))
    r[..., 0, 0], r[..., 0, 2], r[..., 2, 0], r[..., 2, 2], r[..., 1, 1] = c, s, -s, c, 1.0
    return r


def yaw_frame_wxyz(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation about z by the heading of q (w x y z): the gravity-aligned body frame."""
    return rot_z(yaw_from_wxyz(q))


def tilt_wxyz(q: np.ndarray) -> np.ndarray:
    """Angle (rad) between the body z axis and the world z axis."""
    _, x, y, _ = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))


def gravity_in_base_wxyz(q: np.ndarray) -> np.ndarray:
    """(..., 4) base orientation (w x y z) -> (..., 3) unit gravity vector in the base frame (R^T (0,0,-1))."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([-2 * (x * z - w * y), -2 * (y * z + w * x), -(1 - 2 * (x * x + y * y))], axis=-1)


def random_small_rotation(rng: np.random.Generator, n: int, std: float) -> np.ndarray:
    """(n, 4) w x y z rotations about random axes by N(0, std) rad (orientation sensor noise)."""
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * rng.normal(0.0, std, n)
    return np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis], -1)


def smoothstep(u: np.ndarray) -> np.ndarray:
    """3u^2 - 2u^3 on u clipped to [0, 1]: a weight from 0 to 1 with zero slope at both ends (cross-fades, splices)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)
