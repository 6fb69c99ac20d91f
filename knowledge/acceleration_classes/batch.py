"""Acceleration classes with equal-count boundaries, fitted on a batch (paper Table III)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from knowledge.errors import ConfigurationError, not_fitted
from knowledge.estimator import Estimator


class AccelerationClasses(Estimator):
    """Acceleration classes with equal-count boundaries (the paper's Table III).

    A scikit-learn estimator (:class:`knowledge.estimator.Estimator`): the
    constructor stores ``n_classes`` untouched (it is checked by :meth:`fit`),
    so ``get_params``, ``set_params`` and ``sklearn.base.clone`` work;
    ``boundaries_`` exists only after :meth:`fit` (or :meth:`from_dict`).

    Parameters
    ----------
    n_classes : int
        Number of classes, >= 1; each holds about the same share of the values
        seen in ``fit``. Class 1 is the gentlest.

    Attributes
    ----------
    boundaries_ : ndarray, shape (n_classes - 1,)
        Upper bounds of classes 1 .. n-1, m/s^2.
    """

    def __init__(self, n_classes: int = 3):
        self.n_classes = n_classes

    def fit(self, max_accelerations, y=None) -> AccelerationClasses:
        """Learn the boundaries from observed maximal accelerations.

        Parameters
        ----------
        max_accelerations : array_like, shape (N,)
            m/s^2, N >= 1.
        y : ignored

        Returns
        -------
        self

        Raises
        ------
        ConfigurationError
            No value, a non-finite value, or ``n_classes`` < 1.
        """
        a = np.asarray(max_accelerations, dtype=float).reshape(-1)
        if a.size == 0 or not np.isfinite(a).all():
            raise ConfigurationError("acceleration classes need at least one finite value to fit")
        if self.n_classes < 1:
            raise ConfigurationError(f"n_classes must be >= 1, got {self.n_classes}")
        qs = np.arange(1, self.n_classes) / self.n_classes
        self.boundaries_ = np.quantile(a, qs) if qs.size else np.zeros(0)
        return self

    def predict(self, max_accelerations) -> np.ndarray:
        """Class (1 .. n_classes) of each value; a value equal to a boundary goes to the lower class.

        Parameters
        ----------
        max_accelerations : array_like, shape (N,)
            m/s^2.

        Returns
        -------
        ndarray of int, shape (N,)

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        """
        if not hasattr(self, "boundaries_"):
            raise not_fitted("AccelerationClasses.predict called before fit")
        a = np.asarray(max_accelerations, dtype=float).reshape(-1)
        return np.searchsorted(self.boundaries_, a, side="left").astype(int) + 1

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe parameters and boundaries.

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        """
        if not hasattr(self, "boundaries_"):
            raise not_fitted("AccelerationClasses.to_dict called before fit")
        return {"n_classes": self.n_classes, "boundaries": self.boundaries_.tolist()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> AccelerationClasses:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ConfigurationError
            A missing or malformed field.
        """
        try:
            self = cls(int(d["n_classes"]))
            b = np.asarray(d["boundaries"], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigurationError(f"acceleration classes: bad field ({exc})") from exc
        if b.shape != (self.n_classes - 1,) or (np.diff(b) < 0).any():
            raise ConfigurationError(
                f"acceleration classes: boundaries must be {self.n_classes - 1} increasing numbers"
            )
        self.boundaries_ = b
        return self
