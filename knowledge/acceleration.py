"""Maximal acceleration of an action and the acceleration classes of the Object Container.

The paper (Section II-C-1-a) approximates the acceleration by the difference of
two consecutive velocity samples, each the difference of two consecutive
positions; its experiments use an 8 ms (tracking) and 16 ms (vision) window. A
window shorter than one sample period means consecutive samples.

Raw second differences amplify sensor noise by ``~2.4 / dt^2`` (1 mm of tracker
noise at 50 Hz is ~6 m/s^2), so the ``default`` preset smooths the positions
first and differentiates over a longer window: see :class:`AccelerationParams`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from knowledge.errors import ConfigurationError, NotFittedError
from knowledge.preprocessing import moving_average
from knowledge.trajectory import Trajectory


@dataclass(frozen=True)
class AccelerationParams:
    """Parameters of :func:`max_acceleration` and of the classes.

    Attributes
    ----------
    window_s : float
        Time step of the second difference, seconds; rounded to whole samples,
        at least one.
    smoothing_s : float
        Moving-average window applied to the positions before differencing,
        seconds (0 = none).
    n_classes : int
        Number of acceleration classes (the paper: 3).
    """

    window_s: float = 0.15
    smoothing_s: float = 0.25
    n_classes: int = 3

    def __post_init__(self):
        if self.window_s < 0 or self.smoothing_s < 0:
            raise ConfigurationError("acceleration windows must be >= 0 s")
        if self.n_classes < 1:
            raise ConfigurationError(f"n_classes must be >= 1, got {self.n_classes}")


def acceleration_magnitudes(trajectory: Trajectory, params: AccelerationParams,
                            smoothed_position: np.ndarray | None = None) -> np.ndarray:
    """Acceleration magnitude per interior sample from second differences.

    Parameters
    ----------
    trajectory : Trajectory, shape (T,)
    params : AccelerationParams
    smoothed_position : ndarray, shape (T, 3), optional
        The positions already smoothed over ``params.smoothing_s`` (shared
        between extractors to save work).

    Returns
    -------
    ndarray, shape (T - 2k - 2e,)
        ``|a|`` in m/s^2 with ``k = max(1, round(window_s / dt))``, leaving out
        ``e`` = half the smoothing window at each end; uses the real sample times,
        so dropouts do not distort it. Empty when ``T < 3``.
    """
    t = trajectory.t
    p = trajectory.position
    n = len(t)
    if n < 3:
        return np.zeros(0)
    dt = trajectory.sample_period
    edge = 0
    if params.smoothing_s > 0:
        w = int(round(params.smoothing_s / dt))
        if w > 1:
            p = moving_average(p, w) if smoothed_position is None else smoothed_position
            edge = w // 2  # the shrinking window at the ends biases curvature there
    k = max(1, int(round(params.window_s / dt)))
    if n <= 2 * k:
        k = max(1, (n - 1) // 2)
    # Velocities over k samples; the two of a second difference are k apart.
    v = p[k:] - p[:-k]
    v /= (t[k:] - t[:-k])[:, None]
    a = v[k:] - v[:-k]
    a /= (0.5 * (t[2 * k :] - t[: -2 * k]))[:, None]
    mag = np.einsum("ij,ij->i", a, a)
    if edge and len(mag) > 2 * edge + 1:
        mag = mag[edge:-edge]
    return np.sqrt(mag, out=mag)


def max_acceleration(trajectory: Trajectory, params: AccelerationParams,
                     smoothed_position: np.ndarray | None = None) -> float:
    """Maximal acceleration magnitude during an action, m/s^2 (0 for < 3 samples)."""
    a = acceleration_magnitudes(trajectory, params, smoothed_position)
    return float(a.max()) if a.size else 0.0


class AccelerationClasses:
    """Acceleration classes with equal-count boundaries (the paper's Table III).

    Parameters
    ----------
    n_classes : int
        Number of classes; each holds about the same share of the values seen in
        ``fit``. Class 1 is the gentlest.

    Attributes
    ----------
    boundaries_ : ndarray, shape (n_classes - 1,)
        Upper bounds of classes 1 .. n-1, m/s^2.
    """

    def __init__(self, n_classes: int = 3):
        self.n_classes = n_classes

    def fit(self, max_accelerations) -> AccelerationClasses:
        """Learn the boundaries from observed maximal accelerations.

        Parameters
        ----------
        max_accelerations : array_like, shape (N,)
            m/s^2, N >= 1.
        """
        a = np.asarray(max_accelerations, dtype=float).reshape(-1)
        if a.size == 0 or not np.isfinite(a).all():
            raise ConfigurationError("acceleration classes need at least one finite value to fit")
        if self.n_classes < 1:
            raise ConfigurationError(f"n_classes must be >= 1, got {self.n_classes}")
        qs = np.arange(1, self.n_classes) / self.n_classes
        self.boundaries_ = np.quantile(a, qs) if qs.size else np.zeros(0)
        return self

    def predict(self, max_accelerations) -> np.ndarray:
        """Class (1 .. n_classes) of each value.

        Parameters
        ----------
        max_accelerations : array_like, shape (N,)

        Returns
        -------
        ndarray of int, shape (N,)
        """
        if not hasattr(self, "boundaries_"):
            raise NotFittedError("AccelerationClasses.predict called before fit")
        a = np.asarray(max_accelerations, dtype=float).reshape(-1)
        return np.searchsorted(self.boundaries_, a, side="left").astype(int) + 1

    def to_dict(self) -> dict:
        """JSON-safe parameters and boundaries."""
        if not hasattr(self, "boundaries_"):
            raise NotFittedError("AccelerationClasses.to_dict called before fit")
        return {"n_classes": self.n_classes, "boundaries": self.boundaries_.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> AccelerationClasses:
        """Inverse of :meth:`to_dict`."""
        try:
            self = cls(int(d["n_classes"]))
            b = np.asarray(d["boundaries"], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigurationError(f"acceleration classes: bad field ({exc})") from exc
        if b.shape != (self.n_classes - 1,) or (np.diff(b) < 0).any():
            raise ConfigurationError(
                f"acceleration classes: boundaries must be {self.n_classes - 1} increasing numbers"
            )
        self.boundaries_ = b
        return self
