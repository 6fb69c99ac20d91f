"""Streaming acceleration classes: Table III's equal-count classes learned one value at a time.

:class:`StreamingAccelerationClasses` is the incremental counterpart of
:class:`knowledge.acceleration_classes.batch.AccelerationClasses` (the paper's Table III:
``n`` classes, each an about equal share of the observed maximal
accelerations): the class boundaries are the ``k / n`` quantiles of a bounded
quantile sketch, :class:`~knowledge.acceleration_classes.sketch.LogHistogram`
(also importable from here), so the state stays the same size however many
values were seen.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from knowledge.acceleration_classes.sketch import LogHistogram, nonnegative_value
from knowledge.errors import ConfigurationError, not_fitted
from knowledge.estimator import Estimator

__all__ = ["LogHistogram", "StreamingAccelerationClasses"]

logger = logging.getLogger(__name__)


class StreamingAccelerationClasses(Estimator):
    """Equal-count acceleration classes (Table III) learned one value at a time.

    A scikit-learn estimator (:class:`knowledge.estimator.Estimator`): the
    constructor stores the hyper-parameters untouched (``get_params``,
    ``set_params`` and ``sklearn.base.clone`` work); :meth:`fit` learns values from scratch, :meth:`partial_fit` and
    :meth:`merge` continue. The learned state, ``sketch_``, exists only after
    one of them (or :meth:`from_dict`); reading (``boundaries_``,
    :meth:`to_dict`) never creates it.

    Parameters
    ----------
    n_classes : int
        Number of classes (the paper: 3); class 1 is the gentlest.
    relative_error : float
        Relative accuracy of the class boundaries (see :class:`LogHistogram`).
    exact_capacity : int
        Passed to the sketch: while at most that many values are seen, the
        boundaries are exactly those of
        :class:`knowledge.acceleration_classes.batch.AccelerationClasses`.

    Attributes
    ----------
    sketch_ : LogHistogram
        The observed maximal accelerations, m/s^2.
    """

    def __init__(self, n_classes: int = 3, relative_error: float = 0.01, *, exact_capacity: int = 0):
        self.n_classes = n_classes
        self.relative_error = relative_error
        self.exact_capacity = exact_capacity

    def _check_params(self) -> None:
        n = self.n_classes
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigurationError(
                f"StreamingAccelerationClasses: n_classes must be an integer >= 1, got {n!r}")

    def _empty_sketch(self) -> LogHistogram:
        """A sketch of no value with this estimator's parameters (validated)."""
        self._check_params()
        return LogHistogram(self.relative_error, exact_capacity=self.exact_capacity)

    def _sketch(self) -> LogHistogram:
        """The learned sketch, created (empty) when learning starts."""
        if not hasattr(self, "sketch_"):
            self.sketch_ = self._empty_sketch()
        return self.sketch_

    def fit(self, max_accelerations, y=None) -> StreamingAccelerationClasses:
        """Forget what was learned, then learn every value (as :meth:`partial_fit`).

        Parameters
        ----------
        max_accelerations : array_like, shape (N,)
            m/s^2, each finite and >= 0; all are checked before any is learned.
        y : ignored

        Returns
        -------
        self
        """
        values = self._checked(max_accelerations)
        self.sketch_ = self._empty_sketch()
        return self.partial_fit(values)

    @staticmethod
    def _checked(max_accelerations) -> list[float]:
        return [nonnegative_value(x, f"StreamingAccelerationClasses value at index {k}") for k, x in
                enumerate(np.asarray(max_accelerations, dtype=object).reshape(-1).tolist())]

    def partial_fit(self, max_acceleration, y=None) -> StreamingAccelerationClasses:
        """Account for more observed maximal accelerations; returns self.

        Parameters
        ----------
        max_acceleration : float or array_like, shape (N,)
            m/s^2, each finite and >= 0; all are checked before any is learned.
        y : ignored

        Raises
        ------
        ConfigurationError
            A negative or non-finite value, or an invalid ``n_classes``
            (nothing is learned then).
        """
        values = self._checked(max_acceleration)
        sketch = self._sketch()
        for v in values:
            sketch.add(v)
        return self

    def merge(self, other: StreamingAccelerationClasses) -> StreamingAccelerationClasses:
        """Add the values seen by ``other`` (same parameters); returns self."""
        if int(other.n_classes) != int(self.n_classes):
            raise ConfigurationError(
                f"StreamingAccelerationClasses.merge: n_classes differ ({self.n_classes} vs "
                f"{other.n_classes})")
        if hasattr(other, "sketch_"):
            self._sketch().merge(other.sketch_)
        else:
            self._sketch()
        return self

    @property
    def n_seen(self) -> int:
        """Values seen so far."""
        return self.sketch_.count if hasattr(self, "sketch_") else 0

    @property
    def boundaries_(self) -> np.ndarray:
        """Upper bounds of classes 1 .. n-1, m/s^2, shape (n_classes - 1,).

        The ``k / n_classes`` quantiles of the values seen; empty (shape (0,))
        before any value.
        """
        self._check_params()
        if self.n_seen == 0:
            return np.zeros(0)
        qs = np.arange(1, int(self.n_classes)) / int(self.n_classes)
        return self.sketch_.quantiles(qs)

    def predict(self, x):
        """Class (1 .. n_classes) of a maximal acceleration (or of each of an array).

        A value equal to a boundary goes to the lower class, as
        :meth:`knowledge.acceleration_classes.batch.AccelerationClasses.predict`.

        Parameters
        ----------
        x : float or array_like, shape (N,)
            m/s^2.

        Returns
        -------
        int or ndarray of int, shape (N,)

        Raises
        ------
        NotFittedError
            Before any :meth:`partial_fit`.
        """
        if self.n_seen == 0:
            raise not_fitted("StreamingAccelerationClasses.predict called before partial_fit")
        b = self.boundaries_
        a = np.asarray(x, dtype=float)
        cls = np.searchsorted(b, a.reshape(-1), side="left").astype(int) + 1
        return int(cls[0]) if a.ndim == 0 else cls.reshape(a.shape)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe state: ``n_classes``, ``boundaries`` (derived, for readers) and ``sketch``.

        Before learning: an empty sketch (no state is created).
        """
        sketch = self.sketch_ if hasattr(self, "sketch_") else self._empty_sketch()
        return {"n_classes": int(self.n_classes),
                "boundaries": [float(v) for v in self.boundaries_],
                "sketch": sketch.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> StreamingAccelerationClasses:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ConfigurationError
            A missing or malformed field (named).
        """
        if not isinstance(d, Mapping) or "sketch" not in d or "n_classes" not in d:
            raise ConfigurationError(
                "streaming acceleration classes record: missing field "
                f"{'n_classes' if isinstance(d, Mapping) and 'sketch' in d else 'sketch'!r}")
        sketch = LogHistogram.from_dict(d["sketch"])
        self = cls(d["n_classes"], sketch.relative_error, exact_capacity=sketch.exact_capacity)
        try:
            self._check_params()
        except ConfigurationError as exc:
            raise ConfigurationError(f"streaming acceleration classes record: field 'n_classes': {exc}") \
                from None
        self.sketch_ = sketch
        return self

    def __repr__(self) -> str:
        return f"StreamingAccelerationClasses(n_classes={self.n_classes}, n_seen={self.n_seen})"
