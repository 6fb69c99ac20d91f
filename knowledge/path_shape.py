"""Arbitrary movement vs movement with a constrained trajectory (Section II-C-2-b).

The paper runs a PCA on windows of 4.8 s with 2.4 s overlap and looks at the
third (smallest) principal component: a window is *arbitrary* when that
component is "high", i.e. when the first is at most ``ratio_factor`` (15) times
the third, or the normalised third exceeds ``third_threshold`` (0.06). A
constrained movement (a line, a planar curve) has a small third component.

Here a component's magnitude is the standard deviation of the positions along
it (square root of the covariance eigenvalue); "normalised" divides the three
magnitudes by their Euclidean norm. The paper leaves the exact normalisation
open; with this one its two tests agree (``s3 / |s| > 0.06`` is about
``s1 / s3 < 16``), which is what its choice of 15 and 0.06 suggests.

The ``default`` preset adds two guards the paper's relative test lacks, both in
metres so that sensor noise cannot fake a third dimension: a window counts only
when its third component exceeds ``min_third_m``, and the action is arbitrary
only when at least ``min_arbitrary_fraction`` of its windows are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.preprocessing import moving_average
from knowledge.trajectory import Trajectory


@dataclass(frozen=True)
class PathParams:
    """Parameters of :func:`classify_path`.

    Attributes
    ----------
    window_s, step_s : float
        PCA window length and step, seconds (paper: 4.8 and 2.4).
    ratio_factor : float
        Arbitrary when ``s1 <= ratio_factor * s3`` (paper: 15); 0 disables.
    third_threshold : float
        Arbitrary when the normalised ``s3`` exceeds it (paper: 0.06); 0 disables.
    min_third_m : float
        A window is arbitrary only when ``s3`` is above this, metres (0 = the paper).
    min_arbitrary_fraction : float
        Share of windows that must be arbitrary; any window (the paper) when 0.
    smoothing_s : float
        Moving average over positions before the PCA, seconds (0 = none).
    """

    window_s: float = 4.8
    step_s: float = 2.4
    ratio_factor: float = 15.0
    third_threshold: float = 0.06
    min_third_m: float = 0.0
    min_arbitrary_fraction: float = 0.0
    smoothing_s: float = 0.0

    def __post_init__(self):
        if self.window_s <= 0 or self.step_s <= 0:
            raise ConfigurationError("path window_s and step_s must be > 0")


@dataclass(frozen=True)
class PathResult:
    """Outcome of :func:`classify_path`.

    Attributes
    ----------
    path : {"constrained", "arbitrary"}
    components : ndarray, shape (W, 3)
        Per window the principal-component magnitudes ``s1 >= s2 >= s3``, metres.
    arbitrary_windows : ndarray of bool, shape (W,)
    """

    path: str
    components: np.ndarray
    arbitrary_windows: np.ndarray


def window_starts(t: np.ndarray, window_s: float, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample-index windows ``[start, stop)`` of ``window_s`` every ``step_s`` seconds.

    Parameters
    ----------
    t : ndarray, shape (T,)

    Returns
    -------
    starts, stops : ndarray of int, shape (W,)
        At least one window; a trajectory shorter than one window is one window.
        The last window ends at the last sample.
    """
    t0, t1 = float(t[0]), float(t[-1])
    if t1 - t0 <= window_s:
        return np.array([0]), np.array([len(t)])
    n_win = int(np.floor((t1 - t0 - window_s) / step_s + 1e-9)) + 1
    begins = t0 + step_s * np.arange(n_win)
    gap = t1 - (begins[-1] + window_s)
    if gap > 0.5 * step_s:
        begins = np.append(begins, t1 - window_s)
    elif gap > 0:
        begins[-1] = t1 - window_s
    starts = np.searchsorted(t, begins, side="left")
    stops = np.searchsorted(t, begins + window_s, side="right")
    return starts, stops


def principal_magnitudes(position: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Standard deviations along the principal axes of each window.

    Parameters
    ----------
    position : ndarray, shape (T, 3)
    starts, stops : ndarray of int, shape (W,)

    Returns
    -------
    ndarray, shape (W, 3)
        Descending, metres.
    """
    csum = np.zeros((len(position) + 1, 3))
    np.cumsum(position, axis=0, out=csum[1:])
    outer = position[:, :, None] * position[:, None, :]
    osum = np.zeros((len(position) + 1, 3, 3))
    np.cumsum(outer, axis=0, out=osum[1:])
    n = (stops - starts).astype(float)
    mean = (csum[stops] - csum[starts]) / n[:, None]
    cov = (osum[stops] - osum[starts]) / n[:, None, None] - mean[:, :, None] * mean[:, None, :]
    eig = np.linalg.eigvalsh(cov)[:, ::-1]
    return np.sqrt(np.clip(eig, 0.0, None))


def classify_path(trajectory: Trajectory, params: PathParams) -> PathResult:
    """Classify an action's path as constrained or arbitrary.

    Parameters
    ----------
    trajectory : Trajectory, shape (T,)
    params : PathParams

    Returns
    -------
    PathResult
    """
    p = trajectory.position
    if params.smoothing_s > 0 and len(p) > 2:
        w = int(round(params.smoothing_s / trajectory.sample_period))
        if w > 1:
            p = moving_average(p, w)
    starts, stops = window_starts(trajectory.t, params.window_s, params.step_s)
    s = principal_magnitudes(p - p.mean(axis=0), starts, stops)
    norm = np.linalg.norm(s, axis=1)
    norm[norm == 0] = 1.0
    s3 = s[:, 2]
    high = np.zeros(len(s), dtype=bool)
    if params.ratio_factor > 0:
        high |= s[:, 0] <= params.ratio_factor * s3
    if params.third_threshold > 0:
        high |= s3 / norm > params.third_threshold
    if params.min_third_m > 0:
        high &= s3 > params.min_third_m
    if params.min_arbitrary_fraction > 0:
        arbitrary = bool(high.mean() >= params.min_arbitrary_fraction)
    else:
        arbitrary = bool(high.any())
    return PathResult("arbitrary" if arbitrary else "constrained", s, high)
