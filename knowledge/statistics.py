"""Small robust statistics without numpy's per-call overhead on short arrays.

``np.median`` and ``np.quantile`` cost tens of microseconds per call through
their generic machinery; on the hot path of one action they were half of the
extraction time. These select with ``ndarray.partition`` directly, or sort a short list
(the order statistics and the interpolation, and so the results, are the
same as numpy's).
"""

from __future__ import annotations

import math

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


def quantile_linear(values: "np.ndarray | list[float]", q: float) -> float:
    """The ``q`` quantile of 1-D values, as ``numpy.quantile`` (its default ``"linear"`` method).

    Bit for bit the same (numpy's rank ``(N - 1) q`` and its two-sided
    interpolation, ``a + (b - a) t`` below ``t`` = 0.5 and ``b - (b - a)(1 - t)``
    from there), without its generic machinery: a few microseconds on the
    short lists of an Object Container instead of tens, and no import of
    ``numpy.ma`` (which ``numpy.quantile`` loads on its first call, some 20 ms:
    a planner's first query paid it).

    Parameters
    ----------
    values : array_like, shape (N,)
        Finite numbers, N >= 1.
    q : float
        In [0, 1].

    Returns
    -------
    float
    """
    v = sorted(float(x) for x in values)
    n = len(v)
    h = (n - 1) * float(q)
    if h >= n - 1:
        return v[-1]
    lo = max(int(math.floor(h)), 0)
    t = h - lo
    a, b = v[lo], v[lo + 1]
    d = b - a
    return b - d * (1.0 - t) if t >= 0.5 else a + d * t


def _betacf(a: float, b: float, x: float, max_iter: int = 200, eps: float = 1e-14) -> float:
    """Continued fraction of the regularised incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, max_iter + 1):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < eps:
            break
    return h


def regularized_beta(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function ``I_x(a, b)`` (``scipy.special.betainc``).

    Parameters
    ----------
    a, b : float
        Shape parameters, > 0.
    x : float
        In [0, 1].
    """
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    ln_front = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
                + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(ln_front) * _betacf(a, b, x) / a
    return 1.0 - math.exp(ln_front) * _betacf(b, a, 1.0 - x) / b


def student_t_sf(t: float, dof: float) -> float:
    """``P(T > t)`` for Student's t with ``dof`` degrees of freedom (``scipy.stats.t.sf``).

    Parameters
    ----------
    t : float
    dof : float
        > 0.
    """
    tail = 0.5 * regularized_beta(0.5 * dof, 0.5, dof / (dof + t * t))
    return tail if t >= 0 else 1.0 - tail


def log_beta(a: float, b: float) -> float:
    """``ln B(a, b)`` (``scipy.special.betaln``)."""
    return math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)
