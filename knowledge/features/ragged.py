"""Segment-wise operations on the samples of several actions stored end to end.

The batched extraction (:func:`knowledge.pipeline.extraction.extract_features_batch`)
concatenates the samples of all actions; action ``i`` is samples
``offsets[i] .. offsets[i + 1] - 1``. The functions here reduce such arrays range
by range with a number of numpy calls that does not grow with the number of
actions (or grows by one cheap slice copy per action): ``ufunc.reduceat`` for
sums and extrema, one ``np.partition`` of a padded matrix for order statistics,
one cumulative sum of a padded matrix for moving averages.

Layouts: per-sample vectors are stored as columns, shape (D, N), so that every
numpy loop runs along the long sample axis (an (N, 3) array reduced or
accumulated over its first axis costs a loop step per sample).

Order statistics, extrema and moving averages give exactly the values of the
per-action code (:func:`knowledge.statistics.median`,
:func:`knowledge.features.preprocessing.moving_average`): they select, or
accumulate in the same order, the same numbers. Sums over ranges may differ
from a per-action ``sum`` in the last bits (another summation order).
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import numpy as np

_log = logging.getLogger(__name__)

#: A padded matrix may hold this many times the values it pads (plus ``_PAD_SLACK``
#: cells) before :func:`length_groups` splits the ranges into groups of similar lengths.
PAD_FACTOR = 1.5
_PAD_SLACK = 2048


def frozen_instance(cls: type, **fields):
    """An instance of the frozen dataclass ``cls`` with ``fields``, without running ``__init__``.

    For building many results at once: a frozen dataclass's ``__init__`` sets
    each field through ``object.__setattr__`` (~0.3 us a field). ``cls`` must
    define no ``__post_init__`` and ``fields`` must name every field; the
    instance then equals ``cls(**fields)``.
    """
    out = object.__new__(cls)
    out.__dict__.update(fields)
    return out


def offsets_of(lengths: np.ndarray) -> np.ndarray:
    """Offsets of ranges of the given lengths stored end to end, shape (n + 1,)."""
    out = np.zeros(len(lengths) + 1, dtype=np.intp)
    np.cumsum(lengths, out=out[1:])
    return out


@dataclass(frozen=True)
class Ranges:
    """Half-open index ranges ``[starts[i], stops[i])`` into an array of samples.

    Attributes
    ----------
    starts, stops : ndarray of int, shape (n,)
        Non-empty (``stops > starts``) where a function says so; they may
        overlap and come in any order.
    """

    starts: np.ndarray
    stops: np.ndarray

    @classmethod
    def of_offsets(cls, offsets: np.ndarray) -> Ranges:
        """The ranges ``offsets[i] .. offsets[i + 1]`` of arrays stored end to end."""
        return cls(offsets[:-1], offsets[1:])

    @property
    def lengths(self) -> np.ndarray:
        """Samples per range, shape (n,)."""
        return self.stops - self.starts

    def __len__(self) -> int:
        return len(self.starts)

    def subset(self, which: np.ndarray) -> Ranges:
        """The ranges ``which`` (indices or a boolean mask)."""
        return Ranges(self.starts[which], self.stops[which])


def owners(offsets: np.ndarray) -> np.ndarray:
    """Index of the range each sample of arrays stored end to end belongs to, shape (N,)."""
    return np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))


def local_index(offsets: np.ndarray) -> np.ndarray:
    """Index of each sample within its own range, shape (N,)."""
    return np.arange(offsets[-1]) - np.repeat(offsets[:-1], np.diff(offsets))


def select_index(offsets: np.ndarray, which: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Samples of ranges ``which`` (indices, in that order) of arrays stored end to end.

    Returns
    -------
    index : ndarray of int, shape (M,)
        Their samples, range after range.
    sub_offsets : ndarray of int, shape (len(which) + 1,)
        Where each selected range starts in ``index``.
    """
    return range_index(Ranges(offsets[:-1][which], offsets[1:][which]))


def range_index(ranges: Ranges) -> tuple[np.ndarray, np.ndarray]:
    """The samples of ``ranges`` (any order, may overlap or be empty), range after range.

    Returns
    -------
    index : ndarray of int, shape (M,)
    sub_offsets : ndarray of int, shape (n + 1,)
        Where each range starts in ``index``.
    """
    lengths = ranges.stops - ranges.starts
    sub = offsets_of(lengths)
    return np.repeat(ranges.starts - sub[:-1], lengths) + np.arange(sub[-1]), sub


def range_reduce(ufunc: np.ufunc, values: np.ndarray, ranges: Ranges) -> np.ndarray:
    """``ufunc.reduce`` of ``values[..., start:stop]`` for every range, along the last axis.

    Parameters
    ----------
    ufunc : numpy ufunc
        E.g. ``np.add``, ``np.maximum``, ``np.minimum``.
    values : ndarray, shape (N,) or (D, N)
    ranges : Ranges
        Non-empty ranges within ``0 .. N``.

    Returns
    -------
    ndarray, shape (n,) or (D, n)
    """
    n = len(ranges)
    if n == 0:
        return np.zeros(values.shape[:-1] + (0,), dtype=values.dtype)
    # reduceat over interleaved [start, stop] indices reduces values[start:stop] at the
    # even positions. A stop at the end of the array is not a valid index: the last
    # one can be left out (reduceat's last index reduces to the end), any other
    # needs one padding sample.
    idx = np.empty(2 * n, dtype=np.intp)
    idx[0::2] = ranges.starts
    idx[1::2] = ranges.stops
    size = values.shape[-1]
    if (idx[1:-1:2] < size).all():
        return ufunc.reduceat(values, idx if idx[-1] < size else idx[:-1], axis=-1)[..., 0::2]
    padded = np.empty(values.shape[:-1] + (size + 1,), dtype=values.dtype)
    padded[..., :-1] = values
    padded[..., -1] = values[..., -1]
    return ufunc.reduceat(padded, idx, axis=-1)[..., 0::2]


def length_groups(lengths: np.ndarray, factor: float = PAD_FACTOR) -> list[np.ndarray]:
    """Split ranges into groups whose padded matrices do not waste much.

    Returns index arrays into ``lengths``: one group (all ranges, in order) unless
    a matrix of all of them padded to the longest would hold more than
    ``factor`` times their samples; then groups of similar lengths, longest first.
    """
    lengths = np.asarray(lengths)
    total = int(lengths.sum())
    if len(lengths) == 0 or len(lengths) * int(lengths.max()) <= factor * total + _PAD_SLACK:
        return [np.arange(len(lengths))]
    order = np.argsort(lengths, kind="stable")[::-1].tolist()
    size = lengths.tolist()
    groups, current, longest, held = [], [], 0, 0
    for i in order:
        if current and (len(current) + 1) * longest > factor * (held + size[i]) + _PAD_SLACK:
            groups.append(np.array(current, dtype=np.intp))
            current, held = [], 0
        if not current:
            longest = size[i]
        current.append(i)
        held += size[i]
    groups.append(np.array(current, dtype=np.intp))
    _log.debug("length_groups: %d ranges in %d groups", len(lengths), len(groups))
    return groups


#: :func:`range_order_statistics` fills its matrix by one slice copy per range when
#: ranges hold this many samples on average, else by one gather for all.
_SLICE_FILL_LENGTH = 64


def range_order_statistics(values: np.ndarray, ranges: Ranges, low: np.ndarray,
                           high: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The ``low[i]``-th and ``high[i]``-th smallest of ``values[..., start:stop]`` per range.

    Exact: the values selected are elements of ``values``, those a sort (or
    ``np.partition``) of each range puts at these ranks.

    Parameters
    ----------
    values : ndarray, shape (N,) or (D, N)
        Finite numbers; with D rows, each row is selected from on its own.
    ranges : Ranges
        Non-empty.
    low : ndarray of int, shape (n,)
        0-based ranks, ``0 <= low < length``.
    high : ndarray of int, shape (n,), optional
        Ranks ``< length``; default ``low``.

    Returns
    -------
    at_low, at_high : ndarray, shape (n,) or (D, n)

    Notes
    -----
    Row ``i`` of one matrix holds the range's values followed by ``+inf`` up to
    the longest range; one ``np.sort`` along the rows orders every range, and
    the ranks are read from it. (numpy's vectorised sort of short rows costs
    less than ``np.partition`` of them, and one sort serves both ranks.)
    """
    rows2d = values.reshape(-1, values.shape[-1])
    d, n = rows2d.shape[0], len(ranges)
    if n == 0:
        empty = np.zeros(values.shape[:-1] + (0,))
        return empty, empty
    low = np.asarray(low, dtype=np.intp)
    high = low if high is None else np.asarray(high, dtype=np.intp)
    lengths = ranges.lengths
    width = int(lengths.max())
    if int(lengths.sum()) >= _SLICE_FILL_LENGTH * n:
        # Long ranges: one slice copy each.
        mat = np.full((d, n, width), np.inf)
        for i, (s, m) in enumerate(zip(ranges.starts.tolist(), lengths.tolist(), strict=True)):
            mat[:, i, :m] = rows2d[:, s:s + m]
    else:
        # Many short ranges: one gather, then +inf past each range's end.
        col = np.arange(width)
        index = np.minimum(ranges.starts[:, None] + col, rows2d.shape[1] - 1)  # (n, width)
        mat = rows2d[:, index]  # (d, n, width)
        mat[:, col >= lengths[:, None]] = np.inf
    mat.sort(axis=2)
    rows = np.arange(n)
    at_low = mat[:, rows, low]  # (d, n)
    at_high = at_low if high is low else mat[:, rows, high]
    shape = values.shape[:-1] + (n,)
    return at_low.reshape(shape), at_high.reshape(shape)


def _grouped(select, values: np.ndarray, ranges: Ranges, *ranks: np.ndarray) -> np.ndarray:
    """``select(values, sub_ranges, *sub_ranks)`` over :func:`length_groups`, results in order."""
    out = np.empty(values.shape[:-1] + (len(ranges),))
    for group in length_groups(ranges.lengths):
        out[..., group] = select(values, ranges.subset(group), *(r[group] for r in ranks))
    return out


def _median_of(values, ranges, low, high):
    a, b = range_order_statistics(values, ranges, low, high)
    return 0.5 * (a + b)  # 0.5 * (a + a) == a: one formula for odd and even counts


def range_median(values: np.ndarray, ranges: Ranges) -> np.ndarray:
    """Median of ``values[..., start:stop]`` per range, as :func:`knowledge.statistics.median`.

    Parameters
    ----------
    values : ndarray, shape (N,) or (D, N)
    ranges : Ranges
        Non-empty.

    Returns
    -------
    ndarray, shape (n,) or (D, n)
        The middle value, or the mean of the two middle values of an even count.
    """
    lengths = ranges.lengths
    k = lengths // 2
    return _grouped(_median_of, values, ranges, k - (lengths % 2 == 0), k)


def range_quantile_nearest(values: np.ndarray, ranges: Ranges, q: float) -> np.ndarray:
    """:func:`knowledge.statistics.quantile_nearest` of each range, shape (n,)."""
    rank = np.rint(q * (ranges.lengths - 1)).astype(np.intp)  # half to even, as round()
    return _grouped(lambda v, r, lo: range_order_statistics(v, r, lo)[0], values, ranges, rank)


def range_cumsums(values: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Each range's cumulative sums, led by a 0, end to end, shape (D, N + n).

    Parameters
    ----------
    values : ndarray, shape (D, N)
        Per-sample vectors as columns, ranges stored end to end.
    offsets : ndarray of int, shape (n + 1,)

    Returns
    -------
    ndarray, shape (D, N + n)
        Range ``i``'s sums of its first ``0 .. L_i`` samples are columns
        ``offsets[i] + i .. offsets[i + 1] + i``. Each is accumulated on its own
        (one ``cumsum`` of the range's columns, written in place), in the order
        of the range alone: the same whatever else is in the batch, and the
        prefix sums of :func:`knowledge.features.preprocessing.moving_average`.
    """
    bounds = offsets.tolist()
    out = np.zeros((values.shape[0], values.shape[1] + len(bounds) - 1))
    accumulate = np.add.accumulate
    for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        if b > a:
            accumulate(values[:, a:b], axis=1, out=out[:, a + i + 1:b + i + 1])
    return out


def box_means(csum: np.ndarray, index: np.ndarray, start: np.ndarray, stop: np.ndarray,
              window: np.ndarray | int, owner: np.ndarray) -> np.ndarray:
    """Moving averages (as :func:`~knowledge.features.preprocessing.moving_average`) at some samples.

    Parameters
    ----------
    csum : ndarray, shape (D, N + n)
        :func:`range_cumsums` of the samples.
    index : ndarray of int, shape (G,)
        The samples.
    start, stop : ndarray of int, shape (G,)
        The range ``[start, stop)`` each sample is in.
    window : int or ndarray of int, shape (G,)
        Window per sample, samples (at least 1): centred, shrunk at the range's ends.
    owner : ndarray of int, shape (G,)
        The number of that range.

    Returns
    -------
    ndarray, shape (D, G)
        The same numbers as ``moving_average`` of the range for a window of 2
        or more: the same differences of the same prefix sums over the same
        counts.
    """
    w = np.minimum(window, stop - start)
    before = (w - 1) // 2
    lo = np.maximum(start, index - before)
    hi = np.minimum(stop, index + (w - 1 - before) + 1)
    lo += owner
    hi += owner
    out = csum.take(hi, axis=1)
    out -= csum.take(lo, axis=1)
    hi -= lo
    out /= hi
    return out


def moving_average_columns(values: np.ndarray, offsets: np.ndarray, windows: np.ndarray) -> np.ndarray:
    """:func:`knowledge.features.preprocessing.moving_average` of every range, bit for bit.

    Parameters
    ----------
    values : ndarray, shape (D, N)
        Per-sample vectors as columns, ranges stored end to end.
    offsets : ndarray of int, shape (n + 1,)
    windows : ndarray of int, shape (n,)
        Window per range, samples; a range with a window of 1 or less, or of
        fewer than 2 samples, is copied.

    Returns
    -------
    ndarray, shape (D, N)

    Notes
    -----
    Each range's cumulative sum is accumulated on its own, in the order of the
    per-range code (:func:`range_cumsums`), and the same differences of it are
    divided by the same counts (:func:`box_means`, every sample at once).
    """
    values = np.asarray(values, dtype=float)
    lengths = np.diff(offsets)
    windows = np.minimum(np.asarray(windows, dtype=np.intp), lengths)
    todo = (windows > 1) & (lengths >= 2)
    if not todo.any():
        return values.copy()
    if todo.all():
        rows, sub, sub_values, out = None, offsets, values, None
    else:
        which = np.flatnonzero(todo)
        rows, sub = select_index(offsets, which)
        sub_values, out = values.take(rows, axis=1), values.copy()
        lengths, windows = lengths[which], windows[which]
    csum = range_cumsums(sub_values, sub)
    n = len(lengths)
    if (windows == windows[0]).all() and sub[-1] >= _SLICE_FILL_LENGTH * n:
        smoothed = _moving_average_uniform(csum, sub, int(windows[0]))
    else:
        owner = np.repeat(np.arange(n), lengths)
        smoothed = box_means(csum, np.arange(sub[-1]), np.repeat(sub[:-1], lengths),
                             np.repeat(sub[1:], lengths), np.repeat(windows, lengths), owner)
    if rows is None:
        return smoothed
    out[:, rows] = smoothed
    return out


def _moving_average_uniform(csum: np.ndarray, offsets: np.ndarray, w: int) -> np.ndarray:
    """:func:`moving_average_columns` of ranges of at least ``w >= 2`` samples, all with window ``w``.

    The window sums of every range are one difference of the whole
    :func:`range_cumsums` array ``csum`` (D, N + n) with itself shifted by
    ``w``, read for every sample with one ``take``; each range's first ``a``
    and last ``b`` samples (shrunk windows) are one small gather each. The
    arithmetic of :func:`~knowledge.features.preprocessing.moving_average`.
    """
    d = csum.shape[0]
    lengths = np.diff(offsets)
    n = len(lengths)
    a = (w - 1) // 2  # samples before the centre
    b = w - 1 - a  # and after it
    sums = csum[:, w:] - csum[:, :-w]  # column c: the sum of the w samples after prefix c
    sums /= w
    # sample j of range i (local index l) is centred on column offsets[i] + i + l - a
    src = np.arange(offsets[-1]) - a
    src += np.repeat(np.arange(n), lengths)
    np.clip(src, 0, sums.shape[1] - 1, out=src)  # the shrunk windows are overwritten below
    out = sums.take(src, axis=1)
    first = offsets[:-1]
    base = first + np.arange(n)  # column of each range's leading 0 in csum
    if a:
        # sample k < a of a range: prefix b + 1 + k over b + 1 + k samples
        k = np.arange(a)
        head = csum.take((base + b + 1)[:, None] + k, axis=1)  # (d, n, a)
        head /= np.arange(b + 1, a + b + 1, dtype=float)
        out[:, (first[:, None] + k).ravel()] = head.reshape(d, -1)
    if b:
        # sample m - b + k of a range of m: prefix m minus prefix m - b - a + k, over a + b - k
        k = np.arange(b)
        last = base + lengths  # column of each range's whole sum
        tail = csum.take(last, axis=1)[:, :, None] - csum.take((last - b - a)[:, None] + k, axis=1)
        tail /= np.arange(a + b, a, -1, dtype=float)
        out[:, ((offsets[1:] - b)[:, None] + k).ravel()] = tail.reshape(d, -1)
    return out


@dataclass(frozen=True)
class RaggedTrajectories:
    """The samples of several actions, stored end to end.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Seconds; increasing within each action.
    position : ndarray, shape (N, 3)
        Metres.
    orientation : ndarray, shape (N, 4)
        Unit quaternions, xyzw.
    offsets : ndarray of int, shape (n + 1,)
        Action ``i`` is samples ``offsets[i] .. offsets[i + 1] - 1``.
    """

    t: np.ndarray
    position: np.ndarray
    orientation: np.ndarray
    offsets: np.ndarray

    @classmethod
    def from_columns(cls, t: np.ndarray, position_columns: np.ndarray,
                     orientation_columns: np.ndarray, offsets: np.ndarray) -> RaggedTrajectories:
        """From positions (3, N) and orientations (4, N) as columns."""
        out = cls(t, np.ascontiguousarray(position_columns.T),
                  np.ascontiguousarray(orientation_columns.T), offsets)
        out.__dict__["position_columns"] = position_columns
        out.__dict__["orientation_columns"] = orientation_columns
        return out

    def __len__(self) -> int:
        return len(self.offsets) - 1

    @functools.cached_property
    def lengths(self) -> np.ndarray:
        """Samples per action, shape (n,)."""
        return np.diff(self.offsets)

    @property
    def ranges(self) -> Ranges:
        """Each action's samples."""
        return Ranges.of_offsets(self.offsets)

    @functools.cached_property
    def position_columns(self) -> np.ndarray:
        """``position.T`` contiguous, shape (3, N)."""
        return np.ascontiguousarray(self.position.T)

    @functools.cached_property
    def orientation_columns(self) -> np.ndarray:
        """``orientation.T`` contiguous, shape (4, N)."""
        return np.ascontiguousarray(self.orientation.T)

    def take(self, samples: np.ndarray, lengths: np.ndarray) -> RaggedTrajectories:
        """The samples ``samples`` (indices, shape (M,)), ``lengths[i]`` of them for action ``i``."""
        return RaggedTrajectories(self.t.take(samples), self.position.take(samples, axis=0),
                                  self.orientation.take(samples, axis=0), offsets_of(lengths))

    def compress(self, keep: np.ndarray) -> RaggedTrajectories:
        """Only the samples where ``keep`` (bool, shape (N,)) holds."""
        if keep.all():
            return self
        counts = range_reduce(np.add, keep.astype(np.intp), self.ranges)
        return self.take(np.flatnonzero(keep), counts)

    def select(self, actions: np.ndarray) -> RaggedTrajectories:
        """The actions ``actions`` (indices, in that order)."""
        rows, offsets = select_index(self.offsets, actions)
        return self.take(rows, np.diff(offsets))

    def pair_ranges(self) -> Ranges:
        """Each action's consecutive-sample pairs: index ``j`` of arrays ``x[1:] - x[:-1]``.

        Empty for an action of one sample.
        """
        return Ranges(self.offsets[:-1], self.offsets[1:] - 1)


#: :func:`sample_periods` counts distinct time steps when there are at most this many
#: per sample of the batch (cells of its count table).
_DISTINCT_STEPS_PER_SAMPLE = 2


def sample_periods(samples: RaggedTrajectories) -> np.ndarray:
    """:attr:`Trajectory.sample_period` of every action (median time step), seconds, shape (n,).

    0 for an action of one sample, as for a trajectory. When the batch has few
    distinct time steps (a clocked recorder), the medians are read from a table
    counting each distinct step per action instead of a padded partition; the
    result is the same.
    """
    n = len(samples)
    out = np.zeros(n)
    pairs = samples.pair_ranges()
    t = samples.t
    dt = t[1:] - t[:-1]
    if not dt.size:
        return out
    some = np.flatnonzero(pairs.lengths > 0)
    distinct = np.unique(dt)
    cells = len(distinct) * n
    if cells > _DISTINCT_STEPS_PER_SAMPLE * len(dt) + 1024:
        out[some] = range_median(dt, pairs.subset(some))
        return out
    # counts[i, u]: how often action i steps by at most distinct[u]; its k-th smallest
    # step is the first distinct value whose count exceeds k.
    keys = owners(samples.offsets)[:-1] * len(distinct) + distinct.searchsorted(dt)
    keys[samples.offsets[1:-1] - 1] = cells  # the steps between two actions: a spare cell
    counts = np.bincount(keys, minlength=cells + 1)[:-1].reshape(n, len(distinct))
    counts = counts[some].cumsum(axis=1)
    lengths = pairs.lengths[some]
    k = lengths // 2
    low = (counts > (k - (lengths % 2 == 0))[:, None]).argmax(axis=1)
    high = (counts > k[:, None]).argmax(axis=1)
    out[some] = 0.5 * (distinct[low] + distinct[high])
    return out
