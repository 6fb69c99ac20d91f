"""Small robust statistics without numpy's per-call overhead on short arrays.

``np.median`` and ``np.quantile`` cost tens of microseconds per call through
their generic machinery; on the hot path of one action they were half of the
extraction time. These use ``np.partition`` directly.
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
    if n % 2:
        part = np.partition(a, k, axis=axis)
        out = np.take(part, k, axis=axis)
    else:
        part = np.partition(a, (k - 1, k), axis=axis)
        out = 0.5 * (np.take(part, k - 1, axis=axis) + np.take(part, k, axis=axis))
    return float(out) if a.ndim == 1 else out


def quantile_nearest(values: np.ndarray, q: float) -> float:
    """The ``q`` quantile of 1-D values by nearest rank (``q`` in [0, 1]), N >= 1."""
    a = np.asarray(values, dtype=float)
    k = int(round(q * (len(a) - 1)))
    return float(np.partition(a, k)[k])
