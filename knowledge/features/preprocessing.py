"""Basic preprocessing of a trajectory, as the paper describes it (Section III-A/B).

Three steps, each a parameter of :class:`PreprocessingParams`:

1. drop each sample that does not differ from the next one (a tracker repeating
   its last frame), or moves less than ``min_step_m`` to it;
2. smooth with a centred moving average over a window given in seconds or samples;
3. cut ``trim_samples`` samples at both ends.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.features import ragged
from knowledge.features.ragged import RaggedTrajectories, local_index, range_reduce, sample_periods
from knowledge.trajectories.quaternion import align_signs
from knowledge.trajectories.trajectory import Trajectory

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PreprocessingParams:
    """Parameters of :func:`preprocess`.

    Attributes
    ----------
    drop_repeated : bool
        Drop samples that do not differ from the next one.
    min_step_m : float
        With ``drop_repeated``: a sample whose position moves at most this far (m)
        to the next one and whose orientation does not change counts as repeated.
        0 means exactly equal.
    smoothing_window : float
        Moving-average window length; 0 disables smoothing.
    smoothing_unit : {"s", "samples"}
        Unit of ``smoothing_window``.
    trim_samples : int
        Samples cut at both ends after smoothing.
    """

    drop_repeated: bool = True
    min_step_m: float = 0.0
    smoothing_window: float = 0.0
    smoothing_unit: str = "s"
    trim_samples: int = 0

    def __post_init__(self):
        if self.smoothing_unit not in ("s", "samples"):
            raise ConfigurationError(
                f"smoothing_unit must be 's' or 'samples', got {self.smoothing_unit!r}"
            )
        if self.smoothing_window < 0 or self.min_step_m < 0 or self.trim_samples < 0:
            raise ConfigurationError("preprocessing windows, steps and trims must be >= 0")

    def window_samples(self, sample_period_s: float) -> int:
        """The smoothing window in samples (at least 1) for a given sample period."""
        if self.smoothing_window <= 0:
            return 1
        if self.smoothing_unit == "samples":
            return max(1, int(round(self.smoothing_window)))
        return max(1, int(round(self.smoothing_window / sample_period_s)))


def drop_repeated_samples(trajectory: Trajectory, min_step_m: float = 0.0) -> Trajectory:
    """Drop each sample that does not differ from the next one.

    Parameters
    ----------
    trajectory : Trajectory, shape (T,)
    min_step_m : float
        Position change (m) up to which a sample counts as equal to the next one
        (its orientation must be equal too).

    Returns
    -------
    Trajectory, shape (T',), T' <= T
        The last sample is always kept.
    """
    p, q = trajectory.position, trajectory.orientation
    if len(p) < 2:
        return trajectory
    repeated = _repeated(p, q, q[:, 3], p[:, 0], min_step_m)
    if not repeated.size:
        return trajectory
    keep = np.ones(len(p), dtype=bool)
    keep[repeated] = False
    if keep.sum() < 2:
        keep[0] = True
    return Trajectory.trusted(trajectory.t[keep], p[keep], q[keep], trajectory.name)


def _repeated(p: np.ndarray, q: np.ndarray, qw: np.ndarray, px: np.ndarray, min_step_m: float,
              cut: np.ndarray | None = None) -> np.ndarray:
    """Indices of the samples that repeat the next one, ascending.

    Sample ``i`` repeats ``i + 1`` when its orientation is equal and its
    position moves at most ``min_step_m`` metres (exactly equal for 0).

    Parameters
    ----------
    p, q : ndarray, shapes (T, 3) and (T, 4)
        Positions and orientations.
    qw, px : ndarray, shape (T,)
        ``q[:, 3]`` and ``p[:, 0]`` (contiguous or not): candidates are found on
        one coordinate each first.
    min_step_m : float
    cut : ndarray of int, optional
        Samples never compared with the next one (the last of an action).
    """
    candidate = qw[1:] == qw[:-1]
    if min_step_m <= 0:
        candidate &= px[1:] == px[:-1]
    if cut is not None:
        candidate[cut] = False
    idx = np.flatnonzero(candidate)
    if not idx.size:
        return idx
    step = np.linalg.norm(p[idx + 1] - p[idx], axis=1)
    same_q = (q[idx + 1] - q[idx] == 0).all(axis=1)
    return idx[(step <= min_step_m) & same_q if min_step_m > 0 else (step == 0) & same_q]


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average with a window shrinking at the ends.

    Parameters
    ----------
    values : ndarray, shape (T, D)
    window : int
        Window length in samples; 1 returns a copy.

    Returns
    -------
    ndarray, shape (T, D)
        Each sample is the mean of the up-to-``window`` samples centred on it
        (fewer at the ends, so the ends are not pulled towards zero).
    """
    values = np.asarray(values, dtype=float)
    n = len(values)
    if window <= 1 or n < 2:
        return values.copy()
    window = min(window, n)
    a = (window - 1) // 2  # samples before the centre
    b = window - 1 - a  # samples after
    csum = np.empty((n + 1,) + values.shape[1:])
    csum[0] = 0.0
    values.cumsum(axis=0, out=csum[1:])
    out = np.empty_like(values)
    middle = out[a:n - b]
    np.subtract(csum[window:], csum[:n + 1 - window], out=middle)
    middle /= window
    head, tail = _edge_counts(a, b, values.ndim)
    if a:
        np.divide(csum[b + 1:a + b + 1], head, out=out[:a])
    if b:
        np.subtract(csum[n], csum[n - b - a:n - a], out=out[n - b:])
        out[n - b:] /= tail
    return out


@functools.lru_cache(maxsize=64)
def _edge_counts(a: int, b: int, ndim: int) -> tuple[np.ndarray, np.ndarray]:
    """Sample counts of the shrunk windows of :func:`moving_average` at its two ends.

    Shapes (a, 1, ...) and (b, 1, ...) to broadcast over ``ndim``-dimensional values.
    """
    shape = (-1,) + (1,) * (ndim - 1)
    head = np.arange(b + 1, a + b + 1, dtype=float).reshape(shape)
    tail = np.arange(a + b, a, -1, dtype=float).reshape(shape)
    head.setflags(write=False)
    tail.setflags(write=False)
    return head, tail


def smooth(trajectory: Trajectory, window: int) -> Trajectory:
    """Moving-average smoothing of positions and orientations.

    Orientations are averaged as sign-aligned quaternions and renormalised,
    which is accurate for the small rotations inside one window.

    Parameters
    ----------
    trajectory : Trajectory, shape (T,)
    window : int
        Window length in samples.

    Returns
    -------
    Trajectory, shape (T,)
    """
    if window <= 1:
        return trajectory
    p = moving_average(trajectory.position, window)
    q = moving_average(align_signs(trajectory.orientation), window)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Trajectory.trusted(trajectory.t, p, q, trajectory.name)


def preprocess(trajectory: Trajectory, params: PreprocessingParams) -> Trajectory:
    """Apply the paper's basic preprocessing.

    Parameters
    ----------
    trajectory : Trajectory, shape (T,)
    params : PreprocessingParams

    Returns
    -------
    Trajectory, shape (T',)
        At least 2 samples are kept: trimming never cuts below that.
    """
    out = trajectory
    if params.drop_repeated:
        out = drop_repeated_samples(out, params.min_step_m)
    if params.smoothing_window > 0 and len(out) > 1:
        out = smooth(out, params.window_samples(out.sample_period))
    k = params.trim_samples
    if k > 0:
        k = min(k, max(0, (len(out) - 2) // 2))
        if k:
            out = out.slice(k, len(out) - k)
    return out


# Batched versions: every action of a RaggedTrajectories at once, with the results
# of the per-trajectory functions above bit for bit (the same comparisons, and the
# same cumulative sums: see knowledge.features.ragged).


def drop_repeated_batch(samples: RaggedTrajectories, min_step_m: float = 0.0) -> RaggedTrajectories:
    """:func:`drop_repeated_samples` of every action.

    Parameters
    ----------
    samples : RaggedTrajectories
        n actions, N samples.
    min_step_m : float
        Metres, as for :func:`drop_repeated_samples`.

    Returns
    -------
    RaggedTrajectories
        n actions; each keeps its last sample, and at least two of two or more.
    """
    p, q = samples.position, samples.orientation
    if len(p) < 2:
        return samples
    # The last sample of an action is not compared with the next action's first.
    # candidates from one coordinate each: strided views of the rows (the columns, if at hand)
    cols = samples.__dict__
    qw = cols["orientation_columns"][3] if "orientation_columns" in cols else q[:, 3]
    px = cols["position_columns"][0] if "position_columns" in cols else p[:, 0]
    repeated = _repeated(p, q, qw, px, min_step_m, cut=samples.offsets[1:-1] - 1)
    if not repeated.size:
        return samples
    keep = np.ones(len(p), dtype=bool)
    keep[repeated] = False
    counts = range_reduce(np.add, keep.astype(np.intp), samples.ranges)
    short = np.flatnonzero(counts < 2)
    if short.size:
        keep[samples.offsets[short]] = True
        counts[short] = np.minimum(samples.lengths[short], 2)
    _log.debug("drop_repeated_batch: %d of %d samples repeated", int(len(p) - counts.sum()), len(p))
    return samples.take(np.flatnonzero(keep), counts)


def align_signs_batch(q: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """:func:`knowledge.trajectories.quaternion.align_signs` of every action.

    Parameters
    ----------
    q : ndarray, shape (4, N)
        The actions' quaternions as columns, end to end.
    offsets : ndarray of int, shape (n + 1,)

    Returns
    -------
    ndarray, shape (4, N)
    """
    if q.shape[1] < 2:
        return np.array(q, dtype=float)
    flips = np.zeros(q.shape[1], dtype=np.intp)
    dots = q[0, 1:] * q[0, :-1]
    for c in (1, 2, 3):
        dots += q[c, 1:] * q[c, :-1]
    np.cumsum(dots < 0, out=flips[1:])
    # Flips since the action's first sample: the pair before it cancels out.
    flips -= np.repeat(flips[offsets[:-1]], np.diff(offsets))
    return q * np.where(flips % 2 == 1, -1.0, 1.0)


def smooth_batch(samples: RaggedTrajectories, windows: np.ndarray) -> RaggedTrajectories:
    """:func:`smooth` of every action with its own window (samples, shape (n,))."""
    lengths = samples.lengths
    windows = np.where(lengths > 1, windows, 1)
    todo = windows > 1
    if not todo.any():
        return samples
    offsets = samples.offsets
    p = ragged.moving_average_columns(samples.position_columns, offsets, windows)
    q = ragged.moving_average_columns(align_signs_batch(samples.orientation_columns, offsets),
                                      offsets, windows)
    q /= np.sqrt(np.add.reduce(q * q, axis=0))  # as np.linalg.norm of each sample
    if not todo.all():
        rows = np.repeat(~todo, lengths)
        q[:, rows] = samples.orientation_columns[:, rows]
    return RaggedTrajectories.from_columns(samples.t, p, q, offsets)


def preprocess_batch(samples: RaggedTrajectories, params: PreprocessingParams) -> RaggedTrajectories:
    """:func:`preprocess` of every action.

    Parameters
    ----------
    samples : RaggedTrajectories
        The actions' raw samples.
    params : PreprocessingParams

    Returns
    -------
    RaggedTrajectories
        The same actions, preprocessed.
    """
    out = samples
    if params.drop_repeated:
        out = drop_repeated_batch(out, params.min_step_m)
    if params.smoothing_window > 0:
        lengths = out.lengths
        if params.smoothing_unit == "samples":
            windows = np.full(len(out), params.window_samples(1.0))
        else:
            periods = sample_periods(out)
            windows = np.ones(len(out), dtype=np.intp)
            some = lengths > 1
            windows[some] = np.maximum(1, np.rint(params.smoothing_window / periods[some]))
        out = smooth_batch(out, windows)
    k = params.trim_samples
    if k > 0:
        lengths = out.lengths
        cut = np.minimum(k, np.maximum(0, (lengths - 2) // 2))
        if cut.any():
            j = local_index(out.offsets)
            cut_rows = np.repeat(cut, lengths)
            out = out.compress((j >= cut_rows) & (j < np.repeat(lengths, lengths) - cut_rows))
    return out
