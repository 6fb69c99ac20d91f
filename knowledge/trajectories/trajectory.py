"""The 6-DoF object trajectory and its input checks.

A trajectory is a time series of poses of one rigid body in the world frame
(right-handed, z up unless a scene says otherwise):

* ``t`` : shape (T,), seconds, strictly increasing (the recording's own clock);
* ``position`` : shape (T, 3), metres;
* ``orientation`` : shape (T, 4), unit quaternions, scalar last ``(qx, qy, qz, qw)``.
"""

from __future__ import annotations

import numpy as np

from knowledge.errors import TrajectoryError
from knowledge.statistics import median

#: Quaternions whose norm differs from 1 by at most this are normalised; others rejected.
QUATERNION_NORM_TOLERANCE = 1e-2


def check_trajectory(
    t,
    position,
    orientation,
    *,
    name: str = "trajectory",
    min_samples: int = 2,
    quaternion_tolerance: float = QUATERNION_NORM_TOLERANCE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate and normalise the arrays of a trajectory.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times in seconds, strictly increasing.
    position : array_like, shape (T, 3)
        Positions in metres.
    orientation : array_like, shape (T, 4)
        Quaternions, xyzw. Near-unit ones (``|norm - 1| <= quaternion_tolerance``)
        are normalised; any other norm is rejected.
    name : str
        Names the trajectory in error messages (e.g. the object).
    min_samples : int
        Fewest samples accepted.
    quaternion_tolerance : float
        See ``orientation``.

    Returns
    -------
    t : ndarray, shape (T,), float64
    position : ndarray, shape (T, 3), float64
    orientation : ndarray, shape (T, 4), float64, unit norm

    Raises
    ------
    TrajectoryError
        Saying what was expected, what came, and at which sample index.
    """
    t = np.asarray(t, dtype=float)
    position = np.asarray(position, dtype=float)
    orientation = np.asarray(orientation, dtype=float)
    if t.ndim != 1:
        raise TrajectoryError(f"{name}: expected t of shape (T,), got shape {t.shape}")
    n = t.shape[0]
    if position.shape != (n, 3):
        raise TrajectoryError(
            f"{name}: expected position of shape ({n}, 3) to match t, got shape {position.shape}"
        )
    if orientation.shape != (n, 4):
        raise TrajectoryError(
            f"{name}: expected orientation of shape ({n}, 4) (qx, qy, qz, qw) to match t, "
            f"got shape {orientation.shape}"
        )
    if n < min_samples:
        raise TrajectoryError(f"{name}: expected at least {min_samples} samples, got {n}")
    for label, arr in (("t", t), ("position", position), ("orientation", orientation)):
        bad = ~np.isfinite(arr)
        if bad.any():
            idx = int(np.argwhere(bad.reshape(n, -1).any(axis=1))[0, 0])
            raise TrajectoryError(
                f"{name}: non-finite {label} at sample {idx} (t index {idx}): {arr[idx]!r}"
            )
    dt = np.diff(t)
    if (dt <= 0).any():
        idx = int(np.argmax(dt <= 0)) + 1
        raise TrajectoryError(
            f"{name}: time must strictly increase; sample {idx} has t={t[idx]!r} "
            f"after t={t[idx - 1]!r}"
        )
    norm = np.linalg.norm(orientation, axis=1)
    bad = np.abs(norm - 1.0) > quaternion_tolerance
    if bad.any():
        idx = int(np.argmax(bad))
        kind = "zero" if norm[idx] == 0 else f"non-unit (norm {norm[idx]:.6g})"
        raise TrajectoryError(
            f"{name}: {kind} quaternion at sample {idx}: {orientation[idx].tolist()}; "
            f"expected a unit quaternion (qx, qy, qz, qw) within {quaternion_tolerance} of norm 1"
        )
    orientation = orientation / norm[:, None]
    return t, position, orientation


class Trajectory:
    """A validated 6-DoF trajectory of one rigid body.

    Parameters
    ----------
    t : array_like, shape (T,)
        Seconds, strictly increasing.
    position : array_like, shape (T, 3)
        Metres, world frame.
    orientation : array_like, shape (T, 4)
        Unit quaternions xyzw, body to world.
    name : str
        The body's name, used in error messages.
    min_samples : int
        Fewest samples accepted (default 2).

    Raises
    ------
    TrajectoryError
        See :func:`check_trajectory`.

    Notes
    -----
    The arrays are read-only; derived trajectories are new objects.
    """

    __slots__ = ("t", "position", "orientation", "name", "_sample_period")

    def __init__(self, t, position, orientation, *, name: str = "trajectory", min_samples: int = 2):
        t, position, orientation = check_trajectory(
            t, position, orientation, name=name, min_samples=min_samples
        )
        self._set(t, position, orientation, name)

    def _set(self, t, position, orientation, name):
        for arr in (t, position, orientation):
            arr.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "position", position)
        object.__setattr__(self, "orientation", orientation)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "_sample_period", None)

    @classmethod
    def trusted(cls, t: np.ndarray, position: np.ndarray, orientation: np.ndarray,
                name: str = "trajectory") -> Trajectory:
        """Build from arrays already known to be valid (skips the checks).

        For internal use on arrays derived from a validated trajectory
        (slices, resampling). The arrays are not copied.
        """
        self = cls.__new__(cls)
        self._set(np.asarray(t, float), np.asarray(position, float),
                  np.asarray(orientation, float), name)
        return self

    def __setattr__(self, key, value):
        raise AttributeError("Trajectory is immutable")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        return (f"Trajectory(name={self.name!r}, samples={len(self)}, "
                f"t=[{self.t[0]:.3f}, {self.t[-1]:.3f}] s)")

    @property
    def duration(self) -> float:
        """Time from the first to the last sample, seconds."""
        return float(self.t[-1] - self.t[0])

    @property
    def sample_period(self) -> float:
        """Median time between samples, seconds (computed once; 0 for one sample)."""
        if self._sample_period is None:
            t = self.t
            period = median(t[1:] - t[:-1]) if len(t) > 1 else 0.0
            object.__setattr__(self, "_sample_period", period)
        return self._sample_period

    def slice(self, start: int, stop: int) -> Trajectory:
        """Samples ``start .. stop - 1`` as a new trajectory (views, no copy)."""
        # Views of read-only arrays are read-only: no checks, no flags to set.
        out = Trajectory.__new__(Trajectory)
        setattr_ = object.__setattr__
        setattr_(out, "t", self.t[start:stop])
        setattr_(out, "position", self.position[start:stop])
        setattr_(out, "orientation", self.orientation[start:stop])
        setattr_(out, "name", self.name)
        setattr_(out, "_sample_period", None)
        return out

    def between(self, t_start: float, t_end: float) -> Trajectory:
        """Samples with ``t_start <= t <= t_end`` (seconds)."""
        i0 = int(np.searchsorted(self.t, t_start, side="left"))
        i1 = int(np.searchsorted(self.t, t_end, side="right"))
        return self.slice(i0, i1)
