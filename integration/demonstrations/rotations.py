"""The rotations the generator draws and interpolates, on :class:`scipy.spatial.transform.Rotation`.

Quaternions are unit, scalar last ``(qx, qy, qz, qw)`` (scipy's
:meth:`~scipy.spatial.transform.Rotation.as_quat` order, the project's
convention), body to world. Everything else (rotation vectors, products,
rotating vectors) the generator does with :class:`Rotation` directly, except
one hot path: products over every sample of a log (the tracked frame and hand
target of :class:`~integration.demonstrations.bodies.ObjectModel`, the sensors'
noise and calibration) use the hand-written Hamilton product
:func:`knowledge.trajectories.quaternion.multiply`, which
``tests/test_quaternion.py`` holds against :class:`Rotation`. scipy's
``Rotation.__mul__`` costs about 1 microsecond per sample (scipy 1.17), ten
times as much; with it a 600 s log of 20 objects took 1.1 s instead of 0.75 s.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

__all__ = ["random_rotation", "slerp", "yaw_rotation"]


def yaw_rotation(yaw: float | np.ndarray) -> Rotation:
    """Rotations about the world vertical.

    Parameters
    ----------
    yaw : float or ndarray, shape (T,)
        Angles about +z, radians (any range).

    Returns
    -------
    Rotation
        One rotation for a scalar ``yaw``, else T; ``as_quat()`` gives
        ``(0, 0, sin(yaw / 2), cos(yaw / 2))``.
    """
    yaw = np.asarray(yaw, dtype=float)
    return Rotation.from_euler("z", float(yaw) if yaw.ndim == 0 else yaw[:, None])


def slerp(q0: np.ndarray, q1: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Spherical interpolation from ``q0`` to ``q1``, the shorter way round.

    Parameters
    ----------
    q0, q1 : ndarray, shape (4,)
        Unit quaternions, xyzw.
    fraction : ndarray, shape (T,)
        In ``[0, 1]``: 0 gives ``q0``, 1 gives ``q1``.

    Returns
    -------
    ndarray, shape (T, 4)
        Unit quaternions, xyzw.
    """
    keys = Rotation.from_quat(np.stack([np.asarray(q0, float), np.asarray(q1, float)]))
    # a smoothstep can overshoot 1 by an ulp, which Slerp refuses
    return Slerp([0.0, 1.0], keys)(np.clip(np.asarray(fraction, dtype=float), 0.0, 1.0)).as_quat()


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation drawn uniformly from SO(3).

    Parameters
    ----------
    rng : numpy.random.Generator
        Four standard normal draws are taken from it.

    Returns
    -------
    ndarray, shape (4,)
        Unit quaternion, xyzw, ``qw >= 0``.
    """
    return Rotation.random(None, rng).as_quat(canonical=True)
