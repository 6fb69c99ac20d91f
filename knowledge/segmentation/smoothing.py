"""The smoothing all segmentation methods share: positions, velocities, speeds.

Positions are smoothed with a centred moving average over a window in
*seconds* (so the same setting fits 30 Hz and 50 Hz); velocities are the
difference of smoothed positions one window apart divided by the difference of
the smoothed *times* (the real dt, so missing samples cost nothing). Time gaps
longer than :attr:`SegmentationParams.max_dropout_s` are not bridged: no
window, action or merge crosses them. The moving averages come from cumulative
sums, so nothing loops over samples.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Smoothed", "run_excursions", "sample_windows", "speeds", "window_bounds"]


def window_bounds(tv: np.ndarray, centres: np.ndarray, half_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The samples within ``half_s`` of each centre: ``lo`` (first) .. ``hi`` (one past the last).

    Parameters
    ----------
    tv : ndarray, shape (T,)
        Strictly increasing times, seconds.
    centres : ndarray, shape (N,)
        Increasing times, seconds.
    half_s : float
        Seconds.

    Returns
    -------
    lo, hi : ndarray of int, shape (N,)
        As ``tv.searchsorted(centres - half_s, "left")`` and
        ``tv.searchsorted(centres + half_s, "right")``, from np.interp's fractional
        positions (several times faster on sorted times; a time within a rounding
        error of a window's edge may fall either side).
    """
    pos = np.arange(tv.shape[0], dtype=float)
    lo = np.ceil(np.interp(centres - half_s, tv, pos)).astype(np.intp)
    hi = np.floor(np.interp(centres + half_s, tv, pos)).astype(np.intp)
    hi += 1
    return lo, hi


def sample_windows(tv: np.ndarray, rows: np.ndarray | None,
                   half_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The samples within ``half_s`` of samples ``rows``: ``lo`` (first) .. ``hi`` (one past the last).

    Parameters
    ----------
    tv : ndarray, shape (T,)
        Strictly increasing times, seconds.
    rows : ndarray of int, shape (N,), or None
        Sample indices (``None``: every sample).
    half_s : float
        Seconds, >= 0.

    Returns
    -------
    lo, hi : ndarray of int, shape (N,)
        Exactly ``tv.searchsorted(tv[rows] - half_s, "left")`` and
        ``tv.searchsorted(tv[rows] + half_s, "right")``: each bound is guessed
        ``half_s / step`` samples from its row (``step`` a typical time step),
        moved by a sample where the two comparisons that define it fail, and
        searched where they still fail (dropouts, uneven clocks). On a regular
        clock that is a few passes over the rows instead of a binary search each.
    """
    n = tv.shape[0]
    key = tv if rows is None else tv[rows]
    if n < 16:
        return tv.searchsorted(key - half_s, side="left"), tv.searchsorted(key + half_s, side="right")
    r = np.arange(n) if rows is None else rows
    probe = np.linspace(0, n - 2, 16).astype(np.intp)
    step = float(np.median(tv[probe + 1] - tv[probe]))
    m = int(half_s / step) if step > 0 else 0
    # tv between -inf and +inf: index i of the answer compares tv[i - 1] and tv[i]
    padded = np.empty(n + 2)
    padded[0], padded[-1] = -np.inf, np.inf
    padded[1:-1] = tv
    lo = r - m
    np.maximum(lo, 0, out=lo)
    hi = r + (m + 1)
    np.minimum(hi, n, out=hi)
    return _settle(padded, key - half_s, lo, np.less), _settle(padded, key + half_s, hi, np.less_equal)


def _settle(padded: np.ndarray, v: np.ndarray, i: np.ndarray, before: np.ufunc) -> np.ndarray:
    """``tv.searchsorted(v, side)`` (shape (N,)) from guesses ``i`` (int in ``0 .. T``, shape (N,)), in place.

    ``padded`` is ``tv`` (T,) between -inf and +inf; ``before`` is ``np.less``
    for ``side="left"``, ``np.less_equal`` for ``"right"``. The answer is the
    one index ``i`` with ``before(padded[i], v)`` and not ``before(padded[i + 1], v)``.
    """
    low = before(padded[i + 1], v)  # the answer is after i
    high = before(padded[i], v)
    np.logical_not(high, out=high)  # ... or before it
    miss = np.flatnonzero(low | high)
    if not miss.size:
        return i
    j = i[miss]
    j += low[miss]
    j -= high[miss]
    vm = v[miss]
    bad = ~before(padded[j], vm) | before(padded[j + 1], vm)
    if bad.any():
        j[bad] = padded[1:-1].searchsorted(vm[bad], side="left" if before is np.less else "right")
    i[miss] = j
    return i


def _virtual_clock(t: np.ndarray, window_s: float,
                   max_dropout_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clocks of the moving-average windows of :class:`Smoothed`.

    Returns
    -------
    tr : ndarray, shape (T,)
        Sample times minus the first, seconds.
    tv : ndarray, shape (T,)
        ``tr`` with every gap longer than ``max_dropout_s`` widened beyond a
        window (a virtual clock for the window search only), seconds.
    breaks : ndarray of int, shape (B,)
        Indices ``k`` with ``t[k] - t[k-1] > max_dropout_s``.
    """
    tr = t - t[0]
    big = (tr[1:] - tr[:-1]) > max_dropout_s
    if big.any():
        breaks = np.flatnonzero(big) + 1
        tv = tr.copy()
        tv[1:] += np.cumsum(big) * (2.0 * window_s + 1.0)
    else:
        breaks = np.empty(0, dtype=np.intp)
        tv = tr
    return tr, tv, breaks


def run_excursions(t: np.ndarray, x: np.ndarray, starts: np.ndarray, stops: np.ndarray,
                   window_s: float, max_dropout_s: float,
                   at_least: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Largest distance from its first sample of the smoothed positions over each run.

    The positions are those of :class:`Smoothed`, computed only for the runs'
    samples (the cumulative sums they come from are the same prefix sums).

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, seconds, strictly increasing.
    x : ndarray, shape (T, D)
        Samples (positions, metres).
    starts, stops : ndarray of int, shape (R,), R >= 1
        Runs ``[start, stop)``, in order, not overlapping.
    window_s, max_dropout_s : float
        As for :class:`Smoothed`, seconds.
    at_least : float, optional
        Only whether each excursion reaches this matters (same unit as ``x``):
        runs whose smoothed positions at every :data:`_EXCURSION_STRIDE`-th
        sample already reach it report that maximum (at least ``at_least``, at
        most the excursion); the others are measured at every sample.

    Returns
    -------
    tr : ndarray, shape (T,)
        Sample times minus the first, seconds.
    excursions : ndarray, shape (R,)
        ``max |p(t) - p(start)|`` per run, same unit as ``x`` (see ``at_least``).
    """
    tr, tv, _ = _virtual_clock(t, window_s, max_dropout_s)
    lengths = stops - starts
    csum = _PrefixSums(x)
    if at_least is None:
        return tr, _excursions(tv, csum, starts, lengths, 1, window_s)
    out = _excursions(tv, csum, starts, lengths, _EXCURSION_STRIDE, window_s)
    unsure = np.flatnonzero(out < at_least)
    if unsure.size:
        out[unsure] = _excursions(tv, csum, starts[unsure], lengths[unsure], 1, window_s)
    return tr, out


#: :func:`run_excursions` with ``at_least`` first looks at every so many samples of each run.
_EXCURSION_STRIDE = 8


class _PrefixSums:
    """Cumulative sums of the rows of ``x`` (T, D), led by a 0, computed up to the rows asked for."""

    def __init__(self, x: np.ndarray):
        self.x = x
        self.csum = np.zeros((1, x.shape[1]))

    def upto(self, top: int) -> np.ndarray:
        """The sums of the first ``0 .. top`` rows, shape (>= top + 1, D)."""
        if self.csum.shape[0] <= top:
            csum = np.empty((top + 1, self.x.shape[1]))
            csum[0] = 0.0
            self.x[:top].cumsum(axis=0, out=csum[1:])
            self.csum = csum
        return self.csum


def _excursions(tv: np.ndarray, prefix: _PrefixSums, starts: np.ndarray, lengths: np.ndarray,
                stride: int, window_s: float) -> np.ndarray:
    """``max |p(t) - p(start)|`` over every ``stride``-th sample of each run (R,), from its first."""
    counts = (lengths - 1) // stride + 1
    first = np.cumsum(counts) - counts  # where each run starts among the rows below
    rows = np.arange(int(counts.sum())) - np.repeat(first, counts)
    if stride > 1:
        rows *= stride
    rows += np.repeat(starts, counts)
    lo, hi = sample_windows(tv, rows, 0.5 * window_s)
    csum = prefix.upto(int(hi[-1]))
    ps = csum.take(hi, axis=0)
    ps -= csum.take(lo, axis=0)
    ps /= (hi - lo)[:, None]
    ps -= np.repeat(ps[first], counts, axis=0)
    return np.sqrt(np.maximum.reduceat(np.einsum("ij,ij->i", ps, ps), first))


class Smoothed:
    """Smoothed positions and velocities of one trajectory at its own sample times.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, seconds, strictly increasing.
    x : ndarray, shape (T, D)
        Samples (positions, metres; D = 3 per body).
    window_s : float
        Moving-average width and velocity lag, seconds.
    max_dropout_s : float
        Longer time gaps split the trajectory into independent pieces, seconds.
    velocity_columns : int, optional
        Differentiate only the first this many columns of ``x`` (all by default).
    fast_bounds : bool
        Find the windows with :func:`window_bounds` (the same windows but for
        times a rounding error away from a window's edge; several times faster).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times minus the first, seconds.
    virtual_t : ndarray, shape (T,)
        ``t`` with every piece boundary widened beyond a window: searching it
        for times within a window of a sample never crosses a boundary, seconds.
    breaks : ndarray of int, shape (B,)
        Indices ``k`` with ``t[k] - t[k-1] > max_dropout_s``: piece boundaries.
    position : ndarray, shape (T, D)
        Centred moving average over ``window_s`` of ``x`` (windows never cross a
        piece boundary).
    velocity : ndarray, shape (T, D) (D = ``velocity_columns`` when given)
        ``(position[b] - position[a]) / (ts[b] - ts[a])`` with ``a``, ``b`` the
        first / last sample within half a window of each sample and ``ts`` the
        equally smoothed times (the real dt, robust to missing samples), m/s.
        Within one window of a piece's ends, where the smoothing windows are
        one-sided and noisy, the first / last full-window velocity is repeated.
    """

    __slots__ = ("t", "virtual_t", "breaks", "position", "velocity")

    def __init__(self, t: np.ndarray, x: np.ndarray, window_s: float, max_dropout_s: float,
                 velocity_columns: int | None = None, fast_bounds: bool = False):
        n = t.shape[0]
        tr, tv, self.breaks = _virtual_clock(t, window_s, max_dropout_s)
        self.t = tr
        self.virtual_t = tv
        half = 0.5 * window_s
        if fast_bounds:
            lo, hi = window_bounds(tv, tv, half)
        else:
            lo, hi = sample_windows(tv, None, half)
        # Window means from one cumulative sum over [t, x] (times relative to the
        # first sample keep the sums precise for absolute clock stamps).
        csum = np.zeros((n + 1, 1 + x.shape[1]))
        csum[1:, 0] = tr
        csum[1:, 1:] = x
        np.cumsum(csum, axis=0, out=csum)
        mean = csum.take(hi, axis=0)
        mean -= csum.take(lo, axis=0)
        mean /= (hi - lo)[:, None]
        self.position = mean[:, 1:]
        # Velocity from the smoothed [t, x] half a window before and after.
        cols = mean if velocity_columns is None else mean[:, :1 + velocity_columns]
        dm = cols.take(hi - 1, axis=0)
        dm -= cols.take(lo, axis=0)
        den = dm[:, 0]
        den[den <= 0.0] = np.inf
        v = dm[:, 1:]
        v /= den[:, None]
        # Per piece, the first / last sample a full window from its ends (one
        # search for all pieces).
        edges = np.concatenate(([0], self.breaks, [n]))
        first = tv.searchsorted(tv[edges[:-1]] + window_s, side="left")
        last = tv.searchsorted(tv[edges[1:] - 1] - window_s, side="right") - 1
        short = first > last  # piece shorter than two windows: one velocity for all of it
        if short.any():
            first[short] = last[short] = (edges[:-1][short] + edges[1:][short] - 1) // 2
        for i0, i1, f, g in zip(edges[:-1].tolist(), edges[1:].tolist(), first.tolist(),
                                last.tolist(), strict=True):
            v[i0:f] = v[f]
            v[g + 1:i1] = v[g]
        self.velocity = v


def speeds(v: np.ndarray) -> np.ndarray:
    """Speeds of velocities.

    Parameters
    ----------
    v : ndarray, shape (T, 3)
        Velocities, m/s.

    Returns
    -------
    ndarray, shape (T,)
        Row norms, m/s.
    """
    return np.sqrt(np.einsum("ij,ij->i", v, v))
