"""Rotation helpers the generator needs beyond :mod:`knowledge.trajectories.quaternion`.

Quaternions are unit, scalar last ``(qx, qy, qz, qw)``, body to world; all
functions are vectorised over a leading axis of ``T`` samples. Rotation vectors
are axis times angle, radians, in the world frame unless stated otherwise.
"""

from __future__ import annotations

import numpy as np

from knowledge.trajectories.quaternion import from_axis_angle, multiply

_Z = np.array([0.0, 0.0, 1.0])


def exp_map(w: np.ndarray) -> np.ndarray:
    """Quaternions of rotation vectors (safe at zero angle).

    Parameters
    ----------
    w : ndarray, shape (T, 3) or (3,)
        Rotation vectors (axis times angle), radians.

    Returns
    -------
    ndarray, shape (T, 4) or (4,)
        Unit quaternions, xyzw.
    """
    w = np.asarray(w, dtype=float)
    angle = np.linalg.norm(w, axis=-1)
    half = 0.5 * angle
    # sin(half) / angle == 0.5 * sinc(half / pi), finite at angle 0
    k = 0.5 * np.sinc(half / np.pi)
    return np.concatenate([w * k[..., None], np.cos(half)[..., None]], axis=-1)


def log_map(q: np.ndarray) -> np.ndarray:
    """Rotation vectors of unit quaternions (the shorter way round).

    Parameters
    ----------
    q : ndarray, shape (T, 4) or (4,)
        Unit quaternions, xyzw.

    Returns
    -------
    ndarray, shape (T, 3) or (3,)
        Axis times angle, radians, angle in ``[0, pi]``.
    """
    q = canonical(q)
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 3])
    k = np.where(s > 1e-12, angle / np.maximum(s, 1e-12), 2.0)
    return v * k[..., None]


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse rotations of unit quaternions, same shape as ``q``."""
    return np.asarray(q, dtype=float) * np.array([-1.0, -1.0, -1.0, 1.0])


def canonical(q: np.ndarray) -> np.ndarray:
    """The sign of each quaternion with ``qw >= 0`` (same rotation), same shape as ``q``."""
    q = np.asarray(q, dtype=float)
    return np.where(q[..., 3:4] < 0, -q, q)


def yaw_quaternion(yaw: np.ndarray) -> np.ndarray:
    """Rotations about the world vertical.

    Parameters
    ----------
    yaw : float or ndarray, shape (T,)
        Angles about +z, radians.

    Returns
    -------
    ndarray, shape (4,) or (T, 4)
    """
    return from_axis_angle(_Z, np.asarray(yaw, dtype=float))


def slerp(q0: np.ndarray, q1: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Spherical interpolation from ``q0`` to ``q1``.

    Parameters
    ----------
    q0, q1 : ndarray, shape (4,) or (T, 4)
        Unit quaternions, xyzw.
    fraction : ndarray, shape (T,)
        0 gives ``q0``, 1 gives ``q1``.

    Returns
    -------
    ndarray, shape (T, 4)
    """
    fraction = np.asarray(fraction, dtype=float)
    rel = log_map(multiply(conjugate(q0), q1))
    return multiply(q0, exp_map(np.atleast_2d(rel) * fraction[:, None]))


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation drawn uniformly from SO(3), shape (4,), xyzw, ``qw >= 0``."""
    q = rng.standard_normal(4)
    return canonical(q / np.linalg.norm(q))

