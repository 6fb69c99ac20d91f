"""Small robust statistics without numpy's per-call overhead on short arrays.

``np.median`` and ``np.quantile`` cost tens of microseconds per call through
their generic machinery; on the hot path of one action they were half of the
extraction time. These select with ``ndarray.partition`` directly (the order
statistics, and so the results, are the same as numpy's).
"""

from __future__ import annotations

import numpy as np


def median(values: np.ndarray, axis: int = 0) -> np.ndarray | float:
    """Median along ``axis`` (mean of the two middle values for an even count).

    Parameters
    ----------
    values : ndarray, shape (N,) or (N, D)
        N >= 1.

    Returns
    -------
    float for 1-D input, else ndarray of shape (D,)
    """
    a = np.asarray(values, dtype=float)
    n = a.shape[axis]
    k = n // 2
    if a.ndim == 1:
        part = a.copy()
        if n % 2:
            part.partition(k)
            return float(part[k])
        part.partition((k - 1, k))
        return float(0.5 * (part[k - 1] + part[k]))
    if a.ndim == 2:
        # Rows of the transposed copy are contiguous: partition each along its last axis.
        part = a.T.copy() if axis == 0 else a.copy()
        if n % 2:
            part.partition(k, axis=1)
            return part[:, k]
        part.partition((k - 1, k), axis=1)
        return 0.5 * (part[:, k - 1] + part[:, k])
    if n % 2:
        part = np.partition(a, k, axis=axis)
        return np.take(part, k, axis=axis)
    part = np.partition(a, (k - 1, k), axis=axis)
    return 0.5 * (np.take(part, k - 1, axis=axis) + np.take(part, k, axis=axis))


def quantile_nearest(values: np.ndarray, q: float) -> float:
    """The ``q`` quantile of 1-D values by nearest rank (``q`` in [0, 1]), N >= 1."""
    a = np.array(values, dtype=float)
    k = int(round(q * (len(a) - 1)))
    a.partition(k)
    return float(a[k])
