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

__all__ = ["Smoothed", "run_excursions", "speeds", "window_bounds"]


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
                   window_s: float, max_dropout_s: float) -> tuple[np.ndarray, np.ndarray]:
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

    Returns
    -------
    tr : ndarray, shape (T,)
        Sample times minus the first, seconds.
    excursions : ndarray, shape (R,)
        ``max |p(t) - p(start)|`` per run, same unit as ``x``.
    """
    tr, tv, _ = _virtual_clock(t, window_s, max_dropout_s)
    lengths = stops - starts
    first = np.cumsum(lengths) - lengths  # where each run starts among the rows below
    rows = np.arange(int(lengths.sum())) + np.repeat(starts - first, lengths)
    key = tv[rows]
    half = 0.5 * window_s
    lo = tv.searchsorted(key - half, side="left")
    hi = tv.searchsorted(key + half, side="right")
    top = int(hi[-1])
    csum = np.empty((top + 1, x.shape[1]))
    csum[0] = 0.0
    x[:top].cumsum(axis=0, out=csum[1:])
    ps = csum.take(hi, axis=0)
    ps -= csum.take(lo, axis=0)
    ps /= (hi - lo)[:, None]
    ps -= np.repeat(ps[first], lengths, axis=0)
    return tr, np.sqrt(np.maximum.reduceat(np.einsum("ij,ij->i", ps, ps), first))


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
            lo = tv.searchsorted(tv - half, side="left")
            hi = tv.searchsorted(tv + half, side="right")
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
