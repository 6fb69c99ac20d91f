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

The paper's relative test has two weaknesses that the ``default`` preset's
method (``method="reversals"``) avoids. It reads isotropic sensor noise on a
slow or paused object as "large in all directions", and a goal-directed curved
transport that also lifts the object (a bow sideways plus a lift is a genuinely
three-dimensional path) has a third component of several percent. What makes a
movement *arbitrary* is that it has no goal direction: the object goes back and
forth along every direction. So the ``reversals`` method, on the whole action's
principal axes, declares a movement arbitrary when

* its total variation along the first principal axis is at least
  ``reversal_ratio`` times the range along that axis (a transport from A to B
  progresses monotonically: ratio ~1; a movement back and forth: >= 2), and
* it extends at least ``min_extent_m`` along its third principal axis (a
  repeated wiping line or a planar figure is constrained, however often it
  reverses).

Both quantities are in metres or ratios of metres, measured after smoothing,
so the sensor's noise floor does not enter. The windowed PCA figures are still
computed and reported for every action.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.features.preprocessing import moving_average
from knowledge.features.ragged import Ranges, frozen_instance, range_reduce
from knowledge.trajectories.trajectory import Trajectory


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
    method : {"pca", "reversals"}
        ``pca``: the paper's windowed test; ``reversals``: see the module notes.
    reversal_ratio : float
        ``reversals``: total variation over range along the first principal axis
        at or above which the movement goes back and forth.
    min_extent_m : float
        ``reversals``: range along the third principal axis, metres, below which
        the movement is confined to a plane and so constrained.
    """

    window_s: float = 4.8
    step_s: float = 2.4
    ratio_factor: float = 15.0
    third_threshold: float = 0.06
    min_third_m: float = 0.0
    min_arbitrary_fraction: float = 0.0
    smoothing_s: float = 0.0
    method: str = "pca"
    reversal_ratio: float = 1.8
    min_extent_m: float = 0.04

    def __post_init__(self):
        if self.window_s <= 0 or self.step_s <= 0:
            raise ConfigurationError("path window_s and step_s must be > 0")
        if self.method not in ("pca", "reversals"):
            raise ConfigurationError(f"path method must be 'pca' or 'reversals', got {self.method!r}")


@dataclass(frozen=True)
class PathResult:
    """Outcome of :func:`classify_path`.

    Attributes
    ----------
    path : {"constrained", "arbitrary"}
    components : ndarray, shape (W, 3)
        Per window the principal-component magnitudes ``s1 >= s2 >= s3``, metres
        (``reversals``: one row, the whole action).
    arbitrary_windows : ndarray of bool, shape (W,)
        Windows the test calls arbitrary (``reversals``: the whole action).
    reversal_ratio : float
        Total variation over range along the whole action's first principal axis.
    extents : ndarray, shape (3,)
        Range along the whole action's principal axes, metres.
    """

    path: str
    components: np.ndarray
    arbitrary_windows: np.ndarray
    reversal_ratio: float = float("nan")
    extents: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))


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


def classify_path(trajectory: Trajectory, params: PathParams,
                  smoothed_position: np.ndarray | None = None) -> PathResult:
    """Classify an action's path as constrained or arbitrary.

    Parameters
    ----------
    trajectory : Trajectory, shape (T,)
    params : PathParams
    smoothed_position : ndarray, shape (T, 3), optional
        Positions already smoothed over ``params.smoothing_s``.

    Returns
    -------
    PathResult
    """
    p = trajectory.position
    if smoothed_position is not None:
        p = smoothed_position
    elif params.smoothing_s > 0 and len(p) > 2:
        w = int(round(params.smoothing_s / trajectory.sample_period))
        if w > 1:
            p = moving_average(p, w)
    ratio, extents, whole = reversal_measures(p)
    return _path_result(trajectory.t, p, params, ratio, extents, whole)


def _path_result(t: np.ndarray, p: np.ndarray, params: PathParams, ratio: float,
                 extents: np.ndarray, whole: np.ndarray) -> PathResult:
    """:func:`classify_path` given the whole path's :func:`reversal_measures`."""
    if params.method == "reversals":
        arbitrary = bool(ratio >= params.reversal_ratio and extents[2] >= params.min_extent_m)
        return PathResult("arbitrary" if arbitrary else "constrained", whole[None, :],
                          np.array([arbitrary]), ratio, extents)
    starts, stops = window_starts(t, params.window_s, params.step_s)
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
    return PathResult("arbitrary" if arbitrary else "constrained", s, high, ratio, extents)


def reversal_measures(position: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Back-and-forth ratio, extents and spreads of a path on its principal axes.

    Parameters
    ----------
    position : ndarray, shape (T, 3)
        Metres (smoothed by the caller).

    Returns
    -------
    ratio : float
        Total variation along the first principal axis divided by the range along
        it (1 for a monotonic path; 1 for a path too short to say).
    extents : ndarray, shape (3,)
        Range along the three principal axes (descending variance), metres.
    spreads : ndarray, shape (3,)
        Standard deviation along them, metres.
    """
    n = len(position)
    if n < 3:
        return 1.0, np.zeros(3), np.zeros(3)
    # Reduce over the samples on (3, T) arrays: reducing a (T, 3) array over its
    # first axis costs a loop step per sample. The cumulative sum adds in the
    # order of ``position.mean(axis=0)``, so the mean is the same.
    mean = position.T.cumsum(axis=1)[:, -1]
    mean /= n
    c = position - mean
    eig, vecs = np.linalg.eigh(c.T @ c)
    proj = (c @ vecs[:, ::-1]).T.copy()  # (3, T)
    extents = proj.max(axis=1)
    extents -= proj.min(axis=1)
    first = proj[0]
    d = first[1:] - first[:-1]
    tv = float(np.abs(d, out=d).sum())
    ratio = tv / extents[0] if extents[0] > 0 else 1.0
    spreads = np.sqrt(np.maximum(eig[::-1], 0.0) / n)
    return ratio, extents, spreads


#: The entries (row, column) of a symmetric 3x3 matrix on and above the diagonal.
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def reversal_measures_batch(position: np.ndarray,
                            offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`reversal_measures` of every path stored end to end.

    Parameters
    ----------
    position : ndarray, shape (3, N)
        Positions as columns, metres; path ``i`` is samples
        ``offsets[i] .. offsets[i + 1] - 1``, at least 3.
    offsets : ndarray of int, shape (n + 1,)

    Returns
    -------
    ratio : ndarray, shape (n,)
    extents, spreads : ndarray, shape (n, 3)
        Metres. Equal to the per-path values to rounding (each path's sums and
        3x3 scatter matrix are added in another order).
    """
    n = np.diff(offsets)
    ranges = Ranges.of_offsets(offsets)
    mean = range_reduce(np.add, position, ranges)
    mean /= n
    c = position - np.repeat(mean, n, axis=1)
    # The six distinct entries of each path's scatter matrix c @ c.T.
    products = np.empty((6, c.shape[1]))
    for k, (a, b) in enumerate(_UPPER):
        np.multiply(c[a], c[b], out=products[k])
    scatter = range_reduce(np.add, products, ranges)
    mats = np.empty((len(n), 3, 3))
    for k, (a, b) in enumerate(_UPPER):
        mats[:, a, b] = mats[:, b, a] = scatter[k]
    eig, vecs = np.linalg.eigh(mats)
    axes = vecs[:, :, ::-1].transpose(0, 2, 1).copy()  # rows: principal axes, largest first
    proj = np.empty_like(c)
    bounds = offsets.tolist()
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        np.matmul(axes[k], c[:, a:b], out=proj[:, a:b])
    extents = range_reduce(np.maximum, proj, ranges)
    extents -= range_reduce(np.minimum, proj, ranges)
    extents = extents.T.copy()
    first = proj[0]
    d = first[1:] - first[:-1]
    tv = range_reduce(np.add, np.abs(d, out=d), Ranges(offsets[:-1], offsets[1:] - 1))
    ratio = np.ones(len(n))
    moving = extents[:, 0] > 0
    ratio[moving] = tv[moving] / extents[moving, 0]
    spreads = np.sqrt(np.maximum(eig[:, ::-1], 0.0) / n[:, None])
    return ratio, extents, spreads


def classify_path_batch(t: np.ndarray, position: np.ndarray, offsets: np.ndarray,
                        params: PathParams) -> list[PathResult]:
    """:func:`classify_path` of every action.

    Parameters
    ----------
    t : ndarray, shape (N,)
        The actions' sample times end to end, seconds.
    position : ndarray, shape (3, N)
        Their positions as columns, already smoothed as ``params`` says, metres;
        at least 3 per action.
    offsets : ndarray of int, shape (n + 1,)
    params : PathParams

    Returns
    -------
    list of PathResult, length n
        The ``reversals`` method is batched; the windowed PCA of the ``pca``
        method runs action by action on the per-action code.
    """
    ratio, extents, spreads = reversal_measures_batch(position, offsets)
    if params.method == "reversals":
        arbitrary = (ratio >= params.reversal_ratio) & (extents[:, 2] >= params.min_extent_m)
        return [frozen_instance(PathResult, path="arbitrary" if a else "constrained",
                                components=spreads[k:k + 1], arbitrary_windows=arbitrary[k:k + 1],
                                reversal_ratio=r, extents=extents[k])
                for k, (a, r) in enumerate(zip(arbitrary.tolist(), ratio.tolist(), strict=True))]
    bounds = offsets.tolist()
    rows = position.T
    return [_path_result(t[a:b], np.ascontiguousarray(rows[a:b]), params, r, extents[k], spreads[k])
            for k, (a, b, r) in enumerate(zip(bounds[:-1], bounds[1:], ratio.tolist(), strict=True))]
