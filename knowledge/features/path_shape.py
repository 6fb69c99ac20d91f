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

The ``reversals`` test misses an arbitrary movement that carries the object to
*another* place: its transport dominates the first axis, which then reverses
little. The ``wander`` method (the ``default`` preset's) reads the paper's
definition as a statement about the shape in 3-D, whatever the end point: a
constrained movement "connects the Location Areas in a direct manner, avoiding
deviations"; however bowed, lifted, hesitant or trembling, such a transport
advances along the line from its start to its end, bows to one side once and
rises and falls once. In the frame of that line (``along`` the horizontal
start-to-end direction, ``lateral`` horizontal and normal to it, ``vertical``
the world's z, up against gravity along -z) the path's *wander* is, in metres,

* the largest *retreat* along the line: how far the smoothed path ever goes
  back after having advanced (``max_t [max_{s<=t} a(s) - a(t)]``; a pause or a
  hesitation retreats by nothing, an overshoot by its length);
* the depth of the largest *dip* of the lateral offset, on the side of its
  larger excursion: how far it falls between two higher points
  (``max_t [min(max_{s<=t} l(s), max_{s>=t} l(s)) - l(t)]``; a bow of any size
  has none, a path that crosses the line and comes back, or bows twice, does);
* the depth of the largest dip of the height: a lift-carry-place rises once and
  falls once (none), a path that goes up and down several times does not.

Each is twice the largest distance to the nearest path whose coordinates
progress monotonically / rise and fall once. When the movement comes back to
where it started (start and end less than ``min_chord_m`` apart) the line is
the horizontal direction to the farthest point instead, so a movement out and
back retreats by its whole excursion.

Two things move a tracked point off a smooth transport without the movement
being arbitrary. Sensor noise: the wander of a noisy path is compared with
``wander_m + wander_noise_factor * noise``, where ``noise`` is the RMS distance of
the raw positions from the smoothed ones (sub-mm for a marker tracker, ~1 cm for
a stereo camera). Deliberate tilts: pouring turns the object about the hand,
and a marker 12 cm from the hand swings by up to 20 cm. So the wander is
measured both on the tracked point's path and on the path of the object point
the object turns about (the hand, for a pushed object its base): the body-frame
offset ``r`` (at most ``pivot_max_m``) that makes the accelerations of
``p - R r`` least (a linear least-squares problem on second differences of
positions and rotation matrices over ``pivot_lag_s``, after a moving average
over ``pivot_smoothing_s``), and the smoother of the two decides: the movement
is arbitrary when *no* point of the object moves along a smooth transport. (The
pivot is looked for only where the tracked point's own path is arbitrary; it
cannot make a movement arbitrary.) The smoothed paths are read every
``wander_step_s``.

Thresholds (``default`` preset: ``wander_m`` 0.095 m, ``wander_noise_factor`` 3,
``pivot_max_m`` 0.25 m, ``pivot_smoothing_s`` 0.2 s, ``pivot_lag_s`` 0.1 s,
``smoothing_s`` 0.3 s, ``min_chord_m`` 0.05 m, ``wander_step_s`` 0.1 s) were chosen
on the generated path cases of seeds 100, 101 and 102 only
(:data:`integration.demonstrations.paths.TUNING_SEEDS`; held out: 200-204), 600
cases per sensor. On those seeds the largest constrained excess (wander minus 3 x
noise, of the smoother path) was 0.027 m (tracker) and 0.069 m (stereo camera),
the smallest arbitrary one 0.140 m and 0.123 m: 0.095 m is about midway on both.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.features.preprocessing import moving_average
from knowledge.features.ragged import (
    Ranges,
    box_means,
    frozen_instance,
    range_cumsums,
    range_reduce,
    select_index,
)
from knowledge.trajectories.trajectory import Trajectory

logger = logging.getLogger(__name__)

#: The path test's methods (see the module notes).
METHODS = ("pca", "reversals", "wander")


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
    method : {"pca", "reversals", "wander"}
        ``pca``: the paper's windowed test; ``reversals``, ``wander``: see the module notes.
    reversal_ratio : float
        ``reversals``: total variation over range along the first principal axis
        at or above which the movement goes back and forth.
    min_extent_m : float
        ``reversals``: range along the third principal axis, metres, below which
        the movement is confined to a plane and so constrained.
    wander_m : float
        ``wander``: arbitrary when the wander exceeds this, metres, plus
        ``wander_noise_factor`` times the noise.
    wander_noise_factor : float
        ``wander``: allowance per metre of RMS noise (raw about smoothed positions).
    min_chord_m : float
        ``wander``: start and end closer than this, metres, make a movement that
        comes back; its line is then the direction to the farthest point.
    pivot_max_m : float
        ``wander``: farthest the point the object turns about may be from the
        tracked point, metres; 0 measures the tracked point's path only.
    pivot_smoothing_s, pivot_lag_s : float
        ``wander``: moving average before, and lag of, the second differences the
        pivot is estimated from, seconds.
    wander_step_s : float
        ``wander``: the smoothed path is read every so many seconds.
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
    wander_m: float = 0.095
    wander_noise_factor: float = 3.0
    min_chord_m: float = 0.05
    pivot_max_m: float = 0.25
    pivot_smoothing_s: float = 0.2
    pivot_lag_s: float = 0.1
    wander_step_s: float = 0.1

    def __post_init__(self):
        if self.window_s <= 0 or self.step_s <= 0:
            raise ConfigurationError("path window_s and step_s must be > 0")
        if self.method not in METHODS:
            raise ConfigurationError(f"path method must be one of {METHODS}, got {self.method!r}")
        if self.wander_m < 0 or self.wander_noise_factor < 0 or self.pivot_max_m < 0:
            raise ConfigurationError("path wander_m, wander_noise_factor and pivot_max_m must be >= 0")
        if self.pivot_smoothing_s < 0 or self.pivot_lag_s <= 0 or self.wander_step_s <= 0:
            raise ConfigurationError("path pivot_smoothing_s must be >= 0, pivot_lag_s and wander_step_s > 0")


@dataclass(frozen=True)
class PathResult:
    """Outcome of :func:`classify_path`.

    Attributes
    ----------
    path : {"constrained", "arbitrary"}
    components : ndarray, shape (W, 3)
        Per window the principal-component magnitudes ``s1 >= s2 >= s3``, metres
        (``reversals``, ``wander``: one row, the whole action).
    arbitrary_windows : ndarray of bool, shape (W,)
        Windows the test calls arbitrary (``reversals``, ``wander``: the whole action).
    reversal_ratio : float
        Total variation over range along the whole action's first principal axis.
    extents : ndarray, shape (3,)
        Range along the whole action's principal axes, metres.
    wander_m : float
        ``wander``: the wander of the path that decides (sum of ``wander_parts``),
        metres; NaN for the other methods.
    wander_parts : ndarray, shape (3,)
        Its retreat along the start-to-end line, lateral dip and vertical dip, metres.
    noise_m : float
        RMS distance of that path's raw positions from the smoothed ones, metres.
    pivot : ndarray, shape (3,)
        Body-frame offset from the tracked point of the point whose path was
        measured, metres (zeros: the tracked point's own).
    """

    path: str
    components: np.ndarray
    arbitrary_windows: np.ndarray
    reversal_ratio: float = float("nan")
    extents: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    wander_m: float = float("nan")
    wander_parts: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    noise_m: float = float("nan")
    pivot: np.ndarray = field(default_factory=lambda: np.zeros(3))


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
        The ``wander`` method measures the action as :func:`classify_path_batch`
        does (to rounding); when the tracked point's own path is arbitrary with
        :func:`wander_batch` itself.
    """
    p = trajectory.position
    w = 1
    if params.smoothing_s > 0 and len(p) > 2:
        w = int(round(params.smoothing_s / trajectory.sample_period))
    if smoothed_position is not None:
        p = smoothed_position
    elif w > 1:
        p = moving_average(p, w)
    ratio, extents, whole = reversal_measures(p)
    if params.method != "wander":
        return _path_result(trajectory.t, p, params, ratio, extents, whole)
    wander = _tracked_point_wander(trajectory.position, p, trajectory.sample_period, params)
    if wander is None:  # arbitrary on the tracked point's path: the pivot may tell otherwise
        wander = wander_batch(np.ascontiguousarray(trajectory.position.T), np.ascontiguousarray(p.T),
                              np.ascontiguousarray(trajectory.orientation.T),
                              np.array([0, len(p)], dtype=np.intp), np.array([trajectory.sample_period]),
                              params)
    return _wander_results(wander, params, whole[None, :], np.array([ratio]), extents[None, :])[0]


def _tracked_point_wander(raw: np.ndarray, smoothed: np.ndarray, period: float,
                          params: PathParams) -> WanderMeasures | None:
    """:func:`wander_batch` of one action whose tracked point's own path is constrained.

    Parameters
    ----------
    raw, smoothed : ndarray, shape (T, 3)
        Positions and their moving average over ``params.smoothing_s``, metres.
    period : float
        Sample period, seconds.
    params : PathParams

    Returns
    -------
    WanderMeasures or None
        The measures of the tracked point's path (those of :func:`wander_batch`
        to rounding), or ``None`` when that path is arbitrary (then the pivot's
        path has a say: :func:`wander_batch` decides).
    """
    n = len(raw)
    step = max(1, int(np.rint(params.wander_step_s / (period if period > 0 else 1.0))))
    grid = np.arange(0, n, step)
    if grid[-1] != n - 1:
        grid = np.append(grid, n - 1)
    at = smoothed[grid].T  # (3, G)
    off = raw[grid].T - at
    rel = at - at[:, :1]
    cx, cy = rel[0, -1], rel[1, -1]
    span = float(np.hypot(cx, cy))
    if span < params.min_chord_m:  # out and back: the line to the farthest point
        far = int(np.argmax(rel[0] * rel[0] + rel[1] * rel[1]))
        cx, cy = rel[0, far], rel[1, far]
        span = float(np.hypot(cx, cy))
    ux, uy = (cx / span, cy / span) if span > 0 else (1.0, 0.0)
    along = rel[0] * ux + rel[1] * uy
    lateral = rel[1] * ux - rel[0] * uy
    if lateral.max() < -lateral.min():
        lateral = -lateral
    vertical = rel[2]
    parts = np.empty(3)
    parts[0] = (np.maximum.accumulate(along) - along).max()
    for k, x in ((1, lateral), (2, vertical)):
        rise = np.maximum.accumulate(x)
        fall = np.maximum.accumulate(x[::-1])[::-1]
        parts[k] = (np.minimum(rise, fall) - x).max()
    wander = float(parts.sum())
    noise = float(np.sqrt(np.einsum("ij,ij->", off, off) / len(grid)))
    excess = wander - params.wander_noise_factor * noise
    if excess >= params.wander_m and params.pivot_max_m > 0:
        return None
    return WanderMeasures(np.array([wander]), parts[None, :], np.array([noise]), np.array([excess]),
                          np.zeros((1, 3)))


def _path_result(t: np.ndarray, p: np.ndarray, params: PathParams, ratio: float,
                 extents: np.ndarray, whole: np.ndarray) -> PathResult:
    """:func:`classify_path` given the whole path's :func:`reversal_measures` (not ``wander``)."""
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
                        params: PathParams, *, raw_position: np.ndarray | None = None,
                        orientation: np.ndarray | None = None,
                        periods: np.ndarray | None = None) -> list[PathResult]:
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
    raw_position : ndarray, shape (3, N), optional
        ``wander``: the positions before smoothing, metres (default ``position``:
        no noise allowance, and no pivot unless ``params.smoothing_s`` is 0).
    orientation : ndarray, shape (4, N), optional
        ``wander``: the orientations as columns, xyzw; without them only the
        tracked point's path is measured.
    periods : ndarray, shape (n,), optional
        ``wander``: each action's :attr:`Trajectory.sample_period`, seconds
        (default: the median time step of each action, the same thing).

    Returns
    -------
    list of PathResult, length n
        The ``reversals`` and ``wander`` methods are batched; the windowed PCA of
        the ``pca`` method runs action by action on the per-action code.
    """
    ratio, extents, spreads = reversal_measures_batch(position, offsets)
    if params.method == "wander":
        if periods is None:
            periods = _median_steps(t, offsets)
        wander = wander_batch(position if raw_position is None else raw_position, position,
                              orientation, offsets, periods, params)
        return _wander_results(wander, params, spreads, ratio, extents)
    if params.method == "reversals":
        arbitrary = (ratio >= params.reversal_ratio) & (extents[:, 2] >= params.min_extent_m)
        return [frozen_instance(PathResult, path="arbitrary" if a else "constrained",
                                components=spreads[k:k + 1], arbitrary_windows=arbitrary[k:k + 1],
                                reversal_ratio=r, extents=extents[k], wander_m=float("nan"),
                                wander_parts=np.full(3, np.nan), noise_m=float("nan"), pivot=np.zeros(3))
                for k, (a, r) in enumerate(zip(arbitrary.tolist(), ratio.tolist(), strict=True))]
    bounds = offsets.tolist()
    rows = position.T
    return [_path_result(t[a:b], np.ascontiguousarray(rows[a:b]), params, r, extents[k], spreads[k])
            for k, (a, b, r) in enumerate(zip(bounds[:-1], bounds[1:], ratio.tolist(), strict=True))]


def _median_steps(t: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Median time step of each action (0 for one sample), seconds, shape (n,)."""
    bounds = offsets.tolist()
    return np.array([float(np.median(np.diff(t[a:b]))) if b - a > 1 else 0.0
                     for a, b in zip(bounds[:-1], bounds[1:], strict=True)])


def _wander_results(wander: WanderMeasures, params: PathParams, spreads: np.ndarray,
                    ratio: np.ndarray, extents: np.ndarray) -> list[PathResult]:
    """The :class:`PathResult` of every action of :func:`wander_batch`'s measures."""
    arbitrary = wander.excess >= params.wander_m
    return [frozen_instance(PathResult, path="arbitrary" if a else "constrained",
                            components=spreads[k:k + 1], arbitrary_windows=arbitrary[k:k + 1],
                            reversal_ratio=r, extents=extents[k], wander_m=w, wander_parts=wander.parts[k],
                            noise_m=sd, pivot=wander.pivot[k])
            for k, (a, r, w, sd) in enumerate(zip(arbitrary.tolist(), ratio.tolist(),
                                                  wander.wander.tolist(), wander.noise.tolist(), strict=True))]


# ---------------------------------------------------------------------------
# The wander of a path: how far it strays from every smooth transport.


@dataclass(frozen=True)
class WanderMeasures:
    """:func:`wander_batch` of ``n`` actions.

    Attributes
    ----------
    wander : ndarray, shape (n,)
        Wander of the path that decides (the one with the smaller ``excess``), metres.
    parts : ndarray, shape (n, 3)
        Its retreat along the start-to-end line, lateral dip and vertical dip, metres.
    noise : ndarray, shape (n,)
        RMS distance of that path's raw positions from its smoothed ones, metres.
    excess : ndarray, shape (n,)
        ``wander - wander_noise_factor * noise``, metres; arbitrary at
        ``wander_m`` or more.
    pivot : ndarray, shape (n, 3)
        Body-frame offset of the measured point from the tracked point, metres
        (zeros where the tracked point's own path decides).
    """

    wander: np.ndarray
    parts: np.ndarray
    noise: np.ndarray
    excess: np.ndarray
    pivot: np.ndarray


def wander_batch(raw: np.ndarray, smoothed: np.ndarray, orientation: np.ndarray | None,
                 offsets: np.ndarray, periods: np.ndarray, params: PathParams) -> WanderMeasures:
    """The wander (see the module notes) of every action stored end to end.

    The smoothed paths are read every ``params.wander_step_s`` (and at their last
    sample): a path smoothed over 0.3 s turns no faster, so its extremes are
    missed by a mm at most. The point the object turns about is looked for only
    where the tracked point's own path is arbitrary (elsewhere it cannot change
    the decision).

    Parameters
    ----------
    raw : ndarray, shape (3, N)
        Positions as columns, metres.
    smoothed : ndarray, shape (3, N)
        The same moving-averaged over ``params.smoothing_s``, metres.
    orientation : ndarray, shape (4, N), or None
        Orientations as columns, xyzw; ``None`` measures the tracked point only.
    offsets : ndarray of int, shape (n + 1,)
    periods : ndarray, shape (n,)
        Sample period of each action, seconds.
    params : PathParams

    Returns
    -------
    WanderMeasures
        Per action. The same per action whatever else is in the batch: every
        reduction runs over one action's samples (sums in another order than
        a single action's to rounding).
    """
    n = len(offsets) - 1
    lengths = np.diff(offsets)
    dt = np.where(periods > 0, periods, 1.0)
    step = np.maximum(1, np.rint(params.wander_step_s / dt)).astype(np.intp)
    grid, grid_offsets = _grid(offsets, step)
    at = smoothed.take(grid, axis=1)
    off = raw.take(grid, axis=1)
    off -= at  # raw about smoothed, at the grid
    wander, parts = _wander(at, grid_offsets, params.min_chord_m)
    noise = _rms(off, grid_offsets)
    excess = wander - params.wander_noise_factor * noise
    pivot = np.zeros((n, 3))
    need = np.flatnonzero(excess >= params.wander_m)
    if orientation is not None and params.pivot_max_m > 0 and need.size:
        # Only the actions in ``need``, end to end: samples ``full`` of the batch.
        full, sub_offsets = select_index(offsets, need)
        rot = _rotation_rows(orientation.take(full, axis=1))  # (9, M)
        pos = raw.take(full, axis=1)
        pos -= np.repeat(raw[:, offsets[need]], lengths[need], axis=1)  # from each action's start
        csum = range_cumsums(np.concatenate([pos, rot]), sub_offsets)
        r = _pivot_offsets(csum, sub_offsets, dt[need], params)
        moved = np.flatnonzero(r.any(axis=1))
        if moved.size:
            which = need[moved]
            sub_grid, g_offsets = select_index(grid_offsets, which)
            counts = np.diff(g_offsets)
            # the grid samples of ``which`` in the coordinates of ``full``
            local = grid[sub_grid] - np.repeat(offsets[which] - sub_offsets[moved], counts)
            window = np.ones(moved.size, dtype=np.intp)
            if params.smoothing_s > 0:
                window = np.maximum(1, np.rint(params.smoothing_s / dt[which])).astype(np.intp)
            mean_rot = box_means(csum[3:], local, np.repeat(sub_offsets[moved], counts),
                                 np.repeat(sub_offsets[moved + 1], counts), np.repeat(window, counts),
                                 np.repeat(moved, counts))
            r_cols = np.repeat(r[moved], counts, axis=0).T  # (3, G)
            # p - R r at the grid, smoothed and raw about smoothed
            c_at = at.take(sub_grid, axis=1)
            c_at -= _apply(mean_rot, r_cols)
            c_off = off.take(sub_grid, axis=1)
            c_off -= _apply(rot.take(local, axis=1) - mean_rot, r_cols)
            w1, p1 = _wander(c_at, g_offsets, params.min_chord_m)
            n1 = _rms(c_off, g_offsets)
            e1 = w1 - params.wander_noise_factor * n1
            use = e1 < excess[which]
            k = which[use]
            wander[k], parts[k], noise[k], excess[k] = w1[use], p1[use], n1[use], e1[use]
            pivot[k] = r[moved][use]
            logger.debug("wander_batch: %d actions, %d looked at about their pivot, %d decided so",
                         n, need.size, k.size)
    return WanderMeasures(wander, parts, noise, excess, pivot)


def _grid(offsets: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every ``step[i]``-th sample of range ``i`` from its first, and its last.

    Returns
    -------
    index : ndarray of int, shape (G,)
    grid_offsets : ndarray of int, shape (n + 1,)
    """
    lengths = np.diff(offsets)
    regular = (np.maximum(lengths, 1) - 1) // step + 1
    counts = regular + ((lengths - 1) % step != 0)
    counts[lengths == 0] = 0
    grid_offsets = np.zeros(len(lengths) + 1, dtype=np.intp)
    np.cumsum(counts, out=grid_offsets[1:])
    rank = np.arange(grid_offsets[-1]) - np.repeat(grid_offsets[:-1], counts)
    index = np.repeat(offsets[:-1], counts) + rank * np.repeat(step, counts)
    index = np.minimum(index, np.repeat(offsets[1:] - 1, counts))
    return index, grid_offsets


def _rms(off: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """RMS length of the columns of ``off`` (3, G) over each range, shape (n,)."""
    sq = off[0] * off[0]
    sq += off[1] * off[1]
    sq += off[2] * off[2]
    counts = np.diff(offsets)
    out = np.zeros(len(counts))
    some = np.flatnonzero(counts > 0)
    if some.size:
        out[some] = np.sqrt(range_reduce(np.add, sq, Ranges(offsets[some], offsets[some + 1])) / counts[some])
    return out


def _rotation_rows(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternion columns (4, M), xyzw, as rows ``3 i + j`` of ``R[i, j]``, (9, M)."""
    x, y, z, w = q
    out = np.empty((9, q.shape[1]))
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    out[0] = 1.0 - 2.0 * (yy + zz)
    out[1] = 2.0 * (xy - wz)
    out[2] = 2.0 * (xz + wy)
    out[3] = 2.0 * (xy + wz)
    out[4] = 1.0 - 2.0 * (xx + zz)
    out[5] = 2.0 * (yz - wx)
    out[6] = 2.0 * (xz - wy)
    out[7] = 2.0 * (yz + wx)
    out[8] = 1.0 - 2.0 * (xx + yy)
    return out


def _apply(rot: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Per column ``R @ r``: rotation rows (9, G) times vectors (3, G), shape (3, G)."""
    out = rot[0::3] * r[0]
    out += rot[1::3] * r[1]
    out += rot[2::3] * r[2]
    return out


def _pivot_offsets(csum: np.ndarray, offsets: np.ndarray, dt: np.ndarray, params: PathParams) -> np.ndarray:
    """Body-frame offset ``r`` per action minimising the second differences of ``p - R r``.

    Parameters
    ----------
    csum : ndarray, shape (12, M + n)
        :func:`~knowledge.features.ragged.range_cumsums` of the positions (rows 0-2, metres, from each
        action's first) and rotation matrices (rows 3-11, row-major) of the
        actions end to end.
    offsets : ndarray of int, shape (n + 1,)
    dt : ndarray, shape (n,)
        Sample periods, seconds.
    params : PathParams

    Returns
    -------
    ndarray, shape (n, 3)
        Metres, at most ``params.pivot_max_m`` long; zeros for actions too short
        for two lags and a window, or without any rotation. Centres every
        ``wander_step_s``; windows of ``pivot_smoothing_s``, lags of ``pivot_lag_s``.
    """
    n = len(offsets) - 1
    w = np.ones(n, dtype=np.intp)
    if params.pivot_smoothing_s > 0:
        w = np.maximum(1, np.rint(params.pivot_smoothing_s / dt)).astype(np.intp)
    lag = np.maximum(1, np.rint(params.pivot_lag_s / dt)).astype(np.intp)
    step = np.maximum(1, np.rint(params.wander_step_s / dt)).astype(np.intp)
    before = (w - 1) // 2
    after = w - 1 - before
    # Centres j with whole windows at j - lag, j, j + lag inside the action.
    first = offsets[:-1] + lag + before
    last = offsets[1:] - 1 - lag - after
    counts = np.where(last >= first, (last - first) // step + 1, 0)
    pivot = np.zeros((n, 3))
    some = np.flatnonzero(counts > 0)
    if not some.size:
        return pivot
    cen_offsets = np.zeros(some.size + 1, dtype=np.intp)
    np.cumsum(counts[some], out=cen_offsets[1:])
    rank = np.arange(cen_offsets[-1]) - np.repeat(cen_offsets[:-1], counts[some])
    j = np.repeat(first[some], counts[some]) + rank * np.repeat(step[some], counts[some])
    k = np.repeat(lag[some], counts[some])
    owner = np.repeat(some, counts[some])  # columns of range i in csum are shifted by i
    lo = j - np.repeat(before[some], counts[some]) + owner
    # w * (second difference of the moving averages), from six columns of the sums
    if (w == w[0]).all():
        # one window: the window sums csum[lo + w] - csum[lo] of every column at once
        sums_w = csum[:, w[0]:] - csum[:, :-w[0]]
        d2 = sums_w.take(lo + k, axis=1)
        d2 -= 2.0 * sums_w.take(lo, axis=1)
        d2 += sums_w.take(lo - k, axis=1)
    else:
        hi = j + np.repeat(after[some], counts[some]) + 1 + owner
        d2 = csum.take(hi + k, axis=1)
        d2 -= csum.take(lo + k, axis=1)
        d2 -= 2.0 * (csum.take(hi, axis=1) - csum.take(lo, axis=1))
        d2 += csum.take(hi - k, axis=1) - csum.take(lo - k, axis=1)
    dp, dr = d2[:3], d2[3:]
    products = np.empty((9, d2.shape[1]))
    for m, (a, b) in enumerate(_UPPER):  # sum_i R''[i, a] R''[i, b]
        np.multiply(dr[a], dr[b], out=products[m])
        products[m] += dr[3 + a] * dr[3 + b]
        products[m] += dr[6 + a] * dr[6 + b]
    for a in range(3):  # sum_i R''[i, a] p''[i]
        np.multiply(dr[a], dp[0], out=products[6 + a])
        products[6 + a] += dr[3 + a] * dp[1]
        products[6 + a] += dr[6 + a] * dp[2]
    sums = range_reduce(np.add, products, Ranges.of_offsets(cen_offsets))
    normal = np.empty((some.size, 3, 3))
    for m, (a, b) in enumerate(_UPPER):
        normal[:, a, b] = normal[:, b, a] = sums[m]
    rhs = sums[6:].T
    scale = np.trace(normal, axis1=1, axis2=2)
    moving = scale > 0
    if moving.any():
        ridge = (1e-9 * scale[moving])[:, None, None] * np.eye(3)
        pivot[some[moving]] = np.linalg.solve(normal[moving] + ridge, rhs[moving][:, :, None])[:, :, 0]
    length = np.linalg.norm(pivot, axis=1)
    far = length > params.pivot_max_m
    pivot[far] *= (params.pivot_max_m / length[far])[:, None]
    return pivot


def _wander(path: np.ndarray, offsets: np.ndarray, min_chord_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Retreat, lateral dip and vertical dip of every (smoothed) path, and their sum.

    Parameters
    ----------
    path : ndarray, shape (3, N)
        Metres, z up.
    offsets : ndarray of int, shape (n + 1,)
    min_chord_m : float
        Shorter start-to-end lines are replaced by the direction to the
        farthest point, metres.

    Returns
    -------
    wander : ndarray, shape (n,)
    parts : ndarray, shape (n, 3)
        Metres; zeros for paths of fewer than 2 samples.
    """
    lengths = np.diff(offsets)
    first = offsets[:-1]
    last = np.maximum(offsets[1:] - 1, first)
    start = path[:, first]  # (3, n)
    rel = path - np.repeat(start, lengths, axis=1)
    chord = rel[:2, last].copy()  # (2, n)
    span = np.hypot(chord[0], chord[1])
    back = np.flatnonzero(span < min_chord_m)
    if back.size:  # out and back: the line to the farthest point
        reach = rel[0] * rel[0] + rel[1] * rel[1]
        sub = Ranges(offsets[back], offsets[back + 1])
        idx, _ = select_index(offsets, back)
        hit = np.flatnonzero(reach[idx] == np.repeat(range_reduce(np.maximum, reach, sub), sub.lengths))
        owner, first_hit = np.unique(np.repeat(np.arange(back.size), sub.lengths)[hit], return_index=True)
        chord[:, back[owner]] = rel[:2, idx[hit[first_hit]]]
        span = np.hypot(chord[0], chord[1])
    ok = span > 0
    u = np.where(ok, chord / np.where(ok, span, 1.0), [[1.0], [0.0]])
    ux, uy = np.repeat(u, lengths, axis=1)
    signals = np.empty((3, path.shape[1]))
    np.multiply(rel[0], ux, out=signals[0])  # along
    signals[0] += rel[1] * uy
    np.multiply(rel[1], ux, out=signals[1])  # lateral, to the left of the line
    signals[1] -= rel[0] * uy
    signals[2] = rel[2]  # vertical
    both = np.stack([signals[1], -signals[1]])
    hi, neg_lo = range_reduce(np.maximum, both, Ranges.of_offsets(offsets))
    # measured on the side of the larger excursion
    signals[1] *= np.repeat(np.where(hi >= neg_lo, 1.0, -1.0), lengths)
    parts = _retreats_and_dips(signals, offsets)
    return parts.sum(axis=1), parts


def _retreats_and_dips(signals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Retreat of row 0 and dips of rows 1 and 2 of ``signals`` (3, N) per range, shape (n, 3).

    Retreat: ``max_t [max_{s<=t} x(s) - x(t)]``; dip: ``max_t [min(max_{s<=t} x(s),
    max_{s>=t} x(s)) - x(t)]``; 0 for an empty range. The running maxima of up
    to :data:`_LIFTED_RANGES` ranges come from one accumulation over their
    samples end to end: range ``i`` is lifted by ``i`` times a power of two
    larger than four times every value's magnitude, so no range's maximum
    reaches into the next (the lifted values are rounded to the spacing of
    floats at the lift, ~1e-13 m).
    """
    lengths = np.diff(offsets)
    n = len(lengths)
    out = np.zeros((n, 3))
    if signals.shape[1] == 0:
        return out
    bound = float(np.abs(signals).max())
    lift = 2.0 ** (np.ceil(np.log2(bound)) + 2) if bound > 0 else 1.0
    for c0 in range(0, n, _LIFTED_RANGES):
        c1 = min(n, c0 + _LIFTED_RANGES)
        some = c0 + np.flatnonzero(lengths[c0:c1] > 0)
        if not some.size:
            continue
        a, b = int(offsets[c0]), int(offsets[c1])
        x = signals[:, a:b]
        rank = np.repeat(np.arange(c1 - c0, dtype=float) * lift, lengths[c0:c1])
        fwd = np.maximum.accumulate(x + rank, axis=1)
        fwd -= rank
        down = (c1 - c0 - 1) * lift - rank  # the reversed samples are lifted the other way round
        bwd = np.maximum.accumulate(x[1:, ::-1] + down[::-1], axis=1)[:, ::-1]
        bwd -= down
        np.minimum(fwd[1:], bwd, out=bwd)
        gaps = np.empty_like(x)
        np.subtract(fwd[0], x[0], out=gaps[0])
        np.subtract(bwd, x[1:], out=gaps[1:])
        out[some] = range_reduce(np.maximum, gaps, Ranges(offsets[some] - a, offsets[some + 1] - a)).T
    return out


#: :func:`_retreats_and_dips` lifts at most this many ranges at a time.
_LIFTED_RANGES = 256
