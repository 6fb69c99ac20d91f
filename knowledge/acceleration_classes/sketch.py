"""Bounded, mergeable quantile sketch of non-negative values (per-action maximal accelerations).

A Working Memory that learns action by action must not keep every per-action
maximal acceleration: its state has to stay the same size at 10 or 100 000
actions and serialise to plain JSON. :class:`LogHistogram` is a logarithmic
histogram in the manner of DDSketch (Masson et al., VLDB 2019): bin ``i`` holds
the values in ``[low * g**i, low * g**(i + 1))`` with
``g = (1 + e) / (1 - e)`` and ``e = relative_error``; a bin is represented by
the value that is within ``e`` (relative) of every value in it, so quantiles
of values inside ``[low, high]`` are exact to ``e``. Values below ``low``
(including 0) and above ``high`` go to an underflow and an overflow bin, whose
quantiles fall back on the exact ``min`` / ``max``. With the defaults
(1 %, 1e-3 .. 1e3 m/s^2) there are at most 693 bins, whatever the count.

Optionally (``exact_capacity``), the sketch also keeps the values themselves
while there are at most that many; quantiles are then exactly those of
``numpy.quantile`` (linear interpolation). Beyond the capacity the values are
dropped and the bins take over, so the state stays bounded.

Plain numpy (no scikit-learn): the Object Container keeps one per object.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.statistics import quantile_linear

#: Bin index of the values below ``low`` (and of 0).
UNDERFLOW = -1


def _finite_number(v: Any, name: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ConfigurationError(f"{where}: {name} must be a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ConfigurationError(f"{where}: {name} must be finite, got {v!r}")
    return x


def nonnegative_value(x: Any, where: str = "LogHistogram") -> float:
    """A value to add: finite and >= 0, else :class:`ConfigurationError`."""
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ConfigurationError(f"{where}: expected a finite number >= 0 m/s^2, got {x!r}")
    v = float(x)
    if not math.isfinite(v) or v < 0:
        raise ConfigurationError(f"{where}: expected a finite number >= 0 m/s^2, got {x!r}")
    return v


class LogHistogram:
    """Bounded quantile sketch of non-negative values (e.g. accelerations, m/s^2).

    Parameters
    ----------
    relative_error : float
        Relative accuracy ``e`` of the quantiles, ``0 < e < 1`` (default 1 %).
    low, high : float
        Range covered by the log-spaced bins, ``0 < low < high`` (m/s^2).
    exact_capacity : int
        Keep the values themselves while there are at most this many (exact
        quantiles, as ``numpy.quantile``); 0 keeps none.

    Attributes
    ----------
    count : int
        Number of values added (exact).
    min, max : float or None
        Smallest and largest value added (exact; ``None`` when empty).
    sum : float
        Sum of the values added.
    n_bins : int
        Regular bins between ``low`` and ``high``; bin indices run from
        ``-1`` (underflow) to ``n_bins`` (overflow).
    """

    def __init__(self, relative_error: float = 0.01, low: float = 1e-3, high: float = 1e3,
                 exact_capacity: int = 0):
        where = "LogHistogram"
        e = _finite_number(relative_error, "relative_error", where)
        lo = _finite_number(low, "low", where)
        hi = _finite_number(high, "high", where)
        if not 0.0 < e < 1.0:
            raise ConfigurationError(f"{where}: relative_error must be in (0, 1), got {relative_error!r}")
        if not 0.0 < lo < hi:
            raise ConfigurationError(f"{where}: expected 0 < low < high, got low={low!r}, high={high!r}")
        if isinstance(exact_capacity, bool) or not isinstance(exact_capacity, (int, np.integer)) \
                or exact_capacity < 0:
            raise ConfigurationError(
                f"{where}: exact_capacity must be an integer >= 0, got {exact_capacity!r}")
        self.relative_error = e
        self.low = lo
        self.high = hi
        self.exact_capacity = int(exact_capacity)
        self._gamma = (1.0 + e) / (1.0 - e)
        self._log_gamma = math.log(self._gamma)
        self.n_bins = max(1, int(math.ceil(math.log(hi / lo) / self._log_gamma)))
        self._bins: dict[int, int] = {}
        self._values: list[float] | None = [] if self.exact_capacity > 0 else None
        self.count = 0
        self.min: float | None = None
        self.max: float | None = None
        self.sum = 0.0

    # ---------------------------------------------------------------- binning
    @property
    def overflow(self) -> int:
        """Bin index of the values above ``high``."""
        return self.n_bins

    def _index(self, v: float) -> int:
        if v < self.low:
            return UNDERFLOW
        if v > self.high:
            return self.n_bins
        i = int(math.floor(math.log(v / self.low) / self._log_gamma))
        return min(max(i, 0), self.n_bins - 1)

    def _representative(self, i: int) -> float:
        """Value standing for bin ``i``, clamped to ``[min, max]``."""
        assert self.min is not None and self.max is not None
        if i == UNDERFLOW:
            return self.min
        if i >= self.n_bins:
            return self.max
        v = 2.0 * self.low * self._gamma ** (i + 1) / (self._gamma + 1.0)
        return min(max(v, self.min), self.max)

    def _same_params(self, other: LogHistogram) -> bool:
        return (self.relative_error, self.low, self.high) == \
               (other.relative_error, other.low, other.high)

    # ---------------------------------------------------------------- updates
    def add(self, x: float) -> LogHistogram:
        """Add one value (>= 0, finite); returns self.

        Raises
        ------
        ConfigurationError
            A negative, non-finite or non-numeric value.
        """
        v = nonnegative_value(x)
        i = self._index(v)
        self._bins[i] = self._bins.get(i, 0) + 1
        self.count += 1
        self.min = v if self.min is None else min(self.min, v)
        self.max = v if self.max is None else max(self.max, v)
        self.sum += v
        if self._values is not None:
            if self.count <= self.exact_capacity:
                self._values.append(v)
            else:
                self._values = None
        return self

    def values(self) -> list[float]:
        """The values added: exact while they fit ``exact_capacity``, else each bin's representative."""
        if self._values is not None:
            return list(self._values)
        return [self._representative(i) for i, n in sorted(self._bins.items()) for _ in range(n)]

    def add_many(self, xs: Iterable[float]) -> LogHistogram:
        """:meth:`add` every value of ``xs`` (shape (N,)); all are checked first."""
        values = [nonnegative_value(x, f"LogHistogram value at index {k}") for k, x in enumerate(
            np.asarray(xs, dtype=object).reshape(-1).tolist())]
        for v in values:
            self.add(v)
        return self

    def merge(self, other: LogHistogram) -> LogHistogram:
        """Add every value of ``other`` (same parameters required); returns self.

        The result equals the sketch of the concatenated inputs (``sum`` up to
        rounding).

        Raises
        ------
        ConfigurationError
            ``other`` has another ``relative_error``, ``low`` or ``high``.
        """
        if not isinstance(other, LogHistogram):
            raise ConfigurationError(f"LogHistogram.merge: expected a LogHistogram, got {other!r}")
        if not self._same_params(other):
            raise ConfigurationError(
                "LogHistogram.merge: parameters differ: "
                f"relative_error/low/high {self.relative_error}/{self.low}/{self.high} vs "
                f"{other.relative_error}/{other.low}/{other.high}")
        if other.count == 0:
            return self
        for i, n in other._bins.items():
            self._bins[i] = self._bins.get(i, 0) + n
        total = self.count + other.count
        if self._values is not None and other._values is not None and total <= self.exact_capacity:
            self._values.extend(other._values)
        else:
            self._values = None
        self.count = total
        self.min = other.min if self.min is None else min(self.min, other.min)
        self.max = other.max if self.max is None else max(self.max, other.max)
        self.sum += other.sum
        return self

    # ---------------------------------------------------------------- queries
    def _sorted_bins(self) -> tuple[list[int], np.ndarray]:
        keys = sorted(self._bins)
        return keys, np.cumsum([self._bins[k] for k in keys])

    def _rank_value(self, rank: int, keys: list[int], cum: np.ndarray) -> float:
        """Estimate of the ``rank``-th smallest value (0-based)."""
        if rank <= 0:
            return float(self.min)
        if rank >= self.count - 1:
            return float(self.max)
        pos = int(np.searchsorted(cum, rank, side="right"))
        return self._representative(keys[pos])

    def quantile(self, q: float) -> float | None:
        """The ``q`` quantile (linear interpolation between ranks, as ``numpy.quantile``).

        Parameters
        ----------
        q : float
            In ``[0, 1]``.

        Returns
        -------
        float or None
            Within ``relative_error`` of the exact quantile for values inside
            ``[low, high]`` (exact while the values are kept, and at q = 0 / 1);
            ``None`` when empty.
        """
        qq = _finite_number(q, "q", "LogHistogram.quantile")
        if not 0.0 <= qq <= 1.0:
            raise ConfigurationError(f"LogHistogram.quantile: q must be in [0, 1], got {q!r}")
        if self.count == 0:
            return None
        if self._values is not None:
            return quantile_linear(self._values, qq)  # numpy.quantile's, bit for bit
        h = qq * (self.count - 1)
        lo = int(math.floor(h))
        hi = int(math.ceil(h))
        keys, cum = self._sorted_bins()
        a = self._rank_value(lo, keys, cum)
        if hi == lo:
            return a
        b = self._rank_value(hi, keys, cum)
        return float(a + (h - lo) * (b - a))

    def quantiles(self, qs: Iterable[float]) -> np.ndarray:
        """:meth:`quantile` of each of ``qs``, shape (M,); empty sketch: NaN."""
        out = [self.quantile(q) for q in qs]
        return np.array([np.nan if v is None else v for v in out], dtype=float)

    def _count_le(self, x: float) -> int:
        if self.count == 0:
            return 0
        if self._values is not None:
            return int(sum(1 for v in self._values if v <= x))
        if x < self.min:
            return 0
        if x >= self.max:
            return self.count
        return int(sum(n for i, n in self._bins.items() if self._representative(i) <= x))

    def _count_lt(self, x: float) -> int:
        if self.count == 0:
            return 0
        if self._values is not None:
            return int(sum(1 for v in self._values if v < x))
        if x <= self.min:
            return 0
        if x > self.max:
            return self.count
        return int(sum(n for i, n in self._bins.items() if self._representative(i) < x))

    def cdf(self, x: float) -> float:
        """Fraction of the values ``<= x`` (0 when empty).

        Exact while the values are kept; otherwise a bin counts when its
        representative value is ``<= x``, so only values within
        ``relative_error`` of ``x`` can be miscounted.
        """
        v = _finite_number(x, "x", "LogHistogram.cdf")
        return self._count_le(v) / self.count if self.count else 0.0

    def count_between(self, lo: float, hi: float) -> int:
        """Number of values ``x`` with ``lo <= x <= hi`` (estimated as :meth:`cdf`)."""
        a = _finite_number(lo, "lo", "LogHistogram.count_between")
        b = _finite_number(hi, "hi", "LogHistogram.count_between")
        if b < a:
            return 0
        return max(0, self._count_le(b) - self._count_lt(a))

    @property
    def mean(self) -> float | None:
        """Mean of the values (``None`` when empty)."""
        return self.sum / self.count if self.count else None

    # ------------------------------------------------------------- export
    def to_dict(self) -> dict[str, Any]:
        """JSON-safe, sparse state.

        Keys: ``relative_error``, ``low``, ``high``, ``exact_capacity``,
        ``bins`` (indices of the non-empty bins, increasing; -1 = underflow,
        ``n_bins`` = overflow), ``counts`` (values per listed bin), ``count``,
        ``min``, ``max``, ``sum`` and ``values`` (the values in the order added
        while at most ``exact_capacity``, else ``None``).
        """
        keys = sorted(self._bins)
        return {
            "relative_error": self.relative_error,
            "low": self.low,
            "high": self.high,
            "exact_capacity": self.exact_capacity,
            "bins": [int(k) for k in keys],
            "counts": [int(self._bins[k]) for k in keys],
            "count": int(self.count),
            "min": self.min,
            "max": self.max,
            "sum": float(self.sum),
            "values": None if self._values is None else [float(v) for v in self._values],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> LogHistogram:
        """Inverse of :meth:`to_dict` (``from_dict(d).to_dict() == d``).

        Raises
        ------
        ConfigurationError
            A missing or malformed field; the message names it.
        """
        where = "LogHistogram record"
        if not isinstance(d, Mapping):
            raise ConfigurationError(f"{where}: expected a mapping, got {type(d).__name__}")
        for key in ("bins", "counts", "count"):
            if key not in d:
                raise ConfigurationError(f"{where}: missing field {key!r}")
        h = cls(d.get("relative_error", 0.01), d.get("low", 1e-3), d.get("high", 1e3),
                d.get("exact_capacity", 0))
        bins, counts = d["bins"], d["counts"]
        if not isinstance(bins, list) or not isinstance(counts, list) or len(bins) != len(counts):
            raise ConfigurationError(f"{where}: fields 'bins' and 'counts' must be lists of equal length")
        for k, (i, n) in enumerate(zip(bins, counts)):
            if isinstance(i, bool) or not isinstance(i, int) or not UNDERFLOW <= i <= h.n_bins:
                raise ConfigurationError(
                    f"{where}: field 'bins'[{k}] must be an integer in -1..{h.n_bins}, got {i!r}")
            if i in h._bins:
                raise ConfigurationError(f"{where}: field 'bins' repeats bin {i}")
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise ConfigurationError(f"{where}: field 'counts'[{k}] must be an integer >= 1, got {n!r}")
            h._bins[i] = n
        count = d["count"]
        if isinstance(count, bool) or not isinstance(count, int) or count != sum(h._bins.values()):
            raise ConfigurationError(
                f"{where}: field 'count' must equal the sum of 'counts' ({sum(h._bins.values())}), "
                f"got {count!r}")
        h.count = count
        if count:
            for key in ("min", "max"):
                _finite_number(d.get(key), key, where)
            h.min, h.max = float(d["min"]), float(d["max"])
            if not 0.0 <= h.min <= h.max:
                raise ConfigurationError(f"{where}: fields 'min'/'max' must satisfy 0 <= min <= max, "
                                         f"got {h.min!r}/{h.max!r}")
            h.sum = _finite_number(d.get("sum"), "sum", where)
        elif d.get("min") is not None or d.get("max") is not None:
            raise ConfigurationError(f"{where}: fields 'min'/'max' must be null when 'count' is 0")
        values = d.get("values")
        if values is None:
            if h.exact_capacity and count <= h.exact_capacity:
                raise ConfigurationError(
                    f"{where}: field 'values' must list the {count} values (count <= exact_capacity)")
            h._values = None
        else:
            if not isinstance(values, list) or len(values) != count or count > h.exact_capacity:
                raise ConfigurationError(
                    f"{where}: field 'values' must be null or a list of 'count' ({count}) numbers "
                    f"with count <= exact_capacity ({h.exact_capacity})")
            h._values = [nonnegative_value(v, f"{where}: field 'values'") for v in values]
        return h

    def __repr__(self) -> str:
        return (f"LogHistogram(relative_error={self.relative_error}, low={self.low}, "
                f"high={self.high}, count={self.count})")
