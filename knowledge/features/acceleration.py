"""Maximal acceleration of an action (m/s^2): the measurement behind the acceleration classes.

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

from knowledge.errors import ConfigurationError
from knowledge.features import ragged
from knowledge.features.preprocessing import moving_average
from knowledge.features.ragged import RaggedTrajectories, Ranges, range_reduce
from knowledge.trajectories.trajectory import Trajectory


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


def max_acceleration_batch(samples: RaggedTrajectories, params: AccelerationParams,
                           sample_periods: np.ndarray,
                           smoothed_position: np.ndarray | None = None) -> np.ndarray:
    """:func:`max_acceleration` of every action, m/s^2, shape (n,).

    Parameters
    ----------
    samples : RaggedTrajectories
        n actions (preprocessed), N samples.
    params : AccelerationParams
    sample_periods : ndarray, shape (n,)
        Each action's :attr:`Trajectory.sample_period`, seconds.
    smoothed_position : ndarray, shape (3, N), optional
        The positions as columns, smoothed over each action's
        ``round(smoothing_s / period)`` samples
        (:func:`knowledge.features.ragged.moving_average_columns`); computed
        when not given.

    Returns
    -------
    ndarray, shape (n,)
        The per-action values: the same second differences of the same
        (smoothed) positions, their squared magnitudes summed in another order
        (a few units of rounding).
    """
    n = samples.lengths
    out = np.zeros(len(n))
    ok = n >= 3
    if not ok.any():
        return out
    offsets, t = samples.offsets, samples.t
    dt = np.where(ok, sample_periods, 1.0)
    p = samples.position_columns
    edge = np.zeros(len(n), dtype=np.intp)
    if params.smoothing_s > 0:
        w = np.rint(params.smoothing_s / dt).astype(np.intp)
        if (w[ok] > 1).any():
            p = (ragged.moving_average_columns(p, offsets, w) if smoothed_position is None
                 else smoothed_position)
        edge = np.where(w > 1, w // 2, 0)
    k = np.maximum(1, np.rint(params.window_s / dt).astype(np.intp))
    k = np.where(n <= 2 * k, np.maximum(1, (n - 1) // 2), k)
    for step in np.unique(k[ok]).tolist():
        mine = np.flatnonzero(ok & (k == step))
        # Velocities over `step` samples; the two of a second difference are `step` apart.
        # Differences across two actions are meaningless (and may divide by 0): never read.
        v = p[:, step:] - p[:, :-step]
        with np.errstate(divide="ignore", invalid="ignore"):
            v /= t[step:] - t[:-step]
            a = v[:, step:] - v[:, :-step]
            a /= 0.5 * (t[2 * step:] - t[:-2 * step])
            a *= a
        mag = a[0]
        mag += a[1]
        mag += a[2]
        m = n[mine] - 2 * step
        e = edge[mine]
        e = np.where((e > 0) & (m > 2 * e + 1), e, 0)
        first = offsets[mine]
        # sqrt is monotonic: the root of the largest square is the largest magnitude.
        out[mine] = np.sqrt(range_reduce(np.maximum, mag, Ranges(first + e, first + m - e)))
    return out
