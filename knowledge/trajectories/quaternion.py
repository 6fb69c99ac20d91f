"""Unit-quaternion helpers, scalar-last ``(qx, qy, qz, qw)`` throughout.

All functions are vectorised over a leading axis of ``T`` samples. A quaternion
``q`` maps body-frame vectors into the world frame: ``v_world = R(q) @ v_body``.
"""

from __future__ import annotations

import numpy as np


def as_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions.

    Parameters
    ----------
    q : ndarray, shape (T, 4) or (4,)
        Unit quaternions, xyzw.

    Returns
    -------
    ndarray, shape (T, 3, 3) or (3, 3)
        ``R`` with columns the body axes expressed in the world frame.
    """
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (yy + zz)
    m[..., 0, 1] = 2 * (xy - wz)
    m[..., 0, 2] = 2 * (xz + wy)
    m[..., 1, 0] = 2 * (xy + wz)
    m[..., 1, 1] = 1 - 2 * (xx + zz)
    m[..., 1, 2] = 2 * (yz - wx)
    m[..., 2, 0] = 2 * (xz - wy)
    m[..., 2, 1] = 2 * (yz + wx)
    m[..., 2, 2] = 1 - 2 * (xx + yy)
    return m


def from_axis_angle(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Quaternions of rotations by ``angle_rad`` about ``axis``.

    Parameters
    ----------
    axis : ndarray, shape (3,) or (T, 3)
        Rotation axes (need not be unit length; must be non-zero).
    angle_rad : float or ndarray, shape (T,)
        Rotation angles in radians.

    Returns
    -------
    ndarray, shape (T, 4) or (4,)
        Unit quaternions, xyzw.
    """
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle_rad, dtype=float)
    s = np.sin(half)[..., None]
    return np.concatenate([axis * s, np.cos(half)[..., None]], axis=-1)


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``).

    Parameters
    ----------
    a, b : ndarray, shape (..., 4)
        Quaternions, xyzw; broadcast against each other.

    Returns
    -------
    ndarray, shape (..., 4)
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate body-frame vectors into the world frame.

    Parameters
    ----------
    q : ndarray, shape (T, 4)
        Unit quaternions, xyzw.
    v : ndarray, shape (3,) or (T, 3)
        Vectors in the body frame.

    Returns
    -------
    ndarray, shape (T, 3)
        ``R(q) @ v`` per sample.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


#: Cyclic permutations of (x, y, z): ``a[_YZX] * b[_ZXY] - a[_ZXY] * b[_YZX]`` is ``a x b``.
_YZX = np.array([1, 2, 0])
_ZXY = np.array([2, 0, 1])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (broadcasting), without ``np.cross``'s overhead.

    Component ``i`` is ``a[i+1] b[i+2] - a[i+2] b[i+1]`` (indices mod 3), computed
    for all three components at once on cyclically permuted copies.
    """
    a, b = np.asarray(a), np.asarray(b)
    return a.take(_YZX, axis=-1) * b.take(_ZXY, axis=-1) - a.take(_ZXY, axis=-1) * b.take(_YZX, axis=-1)


def inverse_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Express world-frame vectors in the body frame: ``R(q).T @ v``.

    Parameters
    ----------
    q : ndarray, shape (T, 4)
        Unit quaternions, xyzw.
    v : ndarray, shape (3,) or (T, 3)
        Vectors in the world frame.

    Returns
    -------
    ndarray, shape (T, 3)
    """
    q = np.asarray(q, dtype=float)
    conj = q * np.array([-1.0, -1.0, -1.0, 1.0])
    return rotate(conj, v)


def align_signs(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs so consecutive samples lie in the same hemisphere.

    ``q`` and ``-q`` are the same rotation; averaging needs a consistent sign.

    Parameters
    ----------
    q : ndarray, shape (T, 4)

    Returns
    -------
    ndarray, shape (T, 4)
        A copy with ``dot(q[i], q[i-1]) >= 0`` for every ``i``.
    """
    q = np.array(q, dtype=float, copy=True)
    if len(q) < 2:
        return q
    flips = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0
    sign = np.ones(len(q))
    sign[1:] = np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)
    return q * sign[:, None]
