"""Deterministic 2-means of a small point set: the split test of the online Location Areas.

:meth:`knowledge.areas.online.OnlineLocationAreas` decides a split on 2-means
of an area's window (at most ``split_window_size`` points, 64 by default).
scikit-learn's ``KMeans(n_clusters=2, n_init=3)`` cost 2-40 ms a call there
(three k-means++ restarts, each through its OpenMP thread pool: more than half
of what learning an action cost), and importing it about a second.
:func:`two_means` is Lloyd's algorithm in numpy from a set of deterministic
starts, keeping the partition of least inertia (the sum of squared distances
of the points from their part's mean):

* along each of 13 directions in the frame of the points' principal axes
  (the axes, and the sums and differences of two and of three of them), the
  best split of the points sorted along it: every prefix against the rest,
  their inertias computed at once from cumulative sums;
* the farthest pair: the point farthest from the mean against the point
  farthest from it.

Lloyd's steps then run, all starts at once, until no point changes part (each
step lowers the inertia, so this ends; with two parts neither becomes empty
while their means differ). No random start: the same points give the same
partition. ``tests/test_online_areas.py`` holds it against
``sklearn.cluster.KMeans(n_clusters=2)`` on many random point sets.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

from knowledge.errors import TrajectoryError

__all__ = ["split_directions", "two_means"]

#: Lloyd steps at most (a window of 64 points converges in a handful).
MAX_STEPS = 100


@functools.lru_cache(maxsize=8)
def split_directions(d: int) -> np.ndarray:
    """Unit directions, in a frame of principal axes, along which starts are split.

    Parameters
    ----------
    d : int
        Dimension of the points.

    Returns
    -------
    ndarray, shape (m, d)
        For ``d <= 3`` every vector of entries -1, 0, 1 whose first non-zero
        entry is 1 (13 for ``d = 3``), normalised; above, the axes. Read-only
        (one array per ``d`` is kept).
    """
    if d > 3:
        a = np.eye(d)
        a.flags.writeable = False
        return a
    vectors = [v for v in itertools.product((0, 1, -1), repeat=d)
               if any(v) and v[next(i for i, c in enumerate(v) if c)] == 1]
    # the axes first, then two, then three of them: the principal axis leads
    vectors.sort(key=lambda v: (sum(map(abs, v)), [-abs(c) for c in v], [-c for c in v]))
    a = np.array(vectors, dtype=float)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    a.flags.writeable = False
    return a


def _sorted_splits(x: np.ndarray, sq: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Per direction, the least-inertia prefix split of the points sorted along it, (m, n) bool."""
    n = len(x)
    order = np.argsort(x @ directions.T, axis=0, kind="stable")  # (n, m)
    s = np.cumsum(x[order], axis=0)[:-1]  # (n - 1, m, d): the sum of each prefix
    total = x.sum(axis=0)
    k = np.arange(1, n)[:, None]  # points in the prefix
    rest = total - s
    inertia = sq.sum() - (s * s).sum(axis=2) / k - (rest * rest).sum(axis=2) / (n - k)
    cut = np.argmin(inertia, axis=0) + 1  # (m,)
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(n)[:, None], axis=0)
    return (rank < cut).T


def _lloyd(x: np.ndarray, sq: np.ndarray, part0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lloyd's steps from each row of ``part0`` ((m, n) bool: part 0 where True) to a fixed point.

    Returns the partitions (m, n) and their inertias (m,).
    """
    n = len(x)
    for _ in range(MAX_STEPS):
        w = part0.astype(float)
        n0 = w.sum(axis=1)
        s0 = w @ x
        c0 = s0 / n0[:, None]
        c1 = (x.sum(axis=0) - s0) / (n - n0)[:, None]
        # |x - c|^2 less the common |x|^2; a tie goes to part 0
        new = ((c0 * c0).sum(axis=1)[:, None] - 2.0 * (c0 @ x.T)
               <= (c1 * c1).sum(axis=1)[:, None] - 2.0 * (c1 @ x.T))
        stuck = new.all(axis=1) | ~new.any(axis=1)  # equal means: keep the partition
        new[stuck] = part0[stuck]
        if (new == part0).all():
            break
        part0 = new
    w = part0.astype(float)
    n0 = w.sum(axis=1)
    s0 = w @ x
    s1 = x.sum(axis=0) - s0
    inertia = sq.sum() - (s0 * s0).sum(axis=1) / n0 - (s1 * s1).sum(axis=1) / (n - n0)
    return part0, inertia


def two_means(points) -> np.ndarray:
    """Partition points into the two parts of least inertia found from deterministic starts.

    Parameters
    ----------
    points : array_like, shape (n, d)
        n >= 2 finite points.

    Returns
    -------
    ndarray of int, shape (n,)
        Part (0 or 1) of each point; the first point is in part 0. Points
        all equal: all in part 0.

    Raises
    ------
    TrajectoryError
        Not a 2-D array of at least two points (also a ``ValueError``).
    """
    x = np.asarray(points, dtype=float)
    if x.ndim != 2 or len(x) < 2:
        raise TrajectoryError(f"two_means: expected at least 2 points of shape (n, d), got {x.shape}")
    x = x - x.mean(axis=0)  # centred: the cumulative sums stay well conditioned
    sq = (x * x).sum(axis=1)
    if not (sq > 0).any():  # all points equal
        return np.zeros(len(x), dtype=int)
    _, vectors = np.linalg.eigh(x.T @ x)
    frame = vectors.T[::-1]  # principal axes as rows, largest variance first
    starts = _sorted_splits(x, sq, split_directions(x.shape[1]) @ frame)
    a = int(np.argmax(sq))
    b = int(np.argmax(((x - x[a]) ** 2).sum(axis=1)))
    pair = ((x - x[a]) ** 2).sum(axis=1) <= ((x - x[b]) ** 2).sum(axis=1)
    parts, inertia = _lloyd(x, sq, np.vstack([starts, pair[None, :]]))
    best = parts[int(np.argmin(inertia))]
    labels = np.where(best, 0, 1)
    return labels if labels[0] == 0 else 1 - labels
