"""scikit-learn's estimator contract without importing scikit-learn (issue 7).

Importing ``sklearn.base`` takes about a second (it pulls in ``sklearn.utils``
and, through it, ``scipy.stats``). The package's estimators only derived from
:class:`sklearn.base.BaseEstimator` for its parameter handling, so every
command that classifies with a packaged model or learns online paid for
scikit-learn at start-up without running any of its algorithms.
:class:`Estimator` gives the same contract in a few lines of plain Python:

* the hyper-parameters are the named arguments of ``__init__`` (no
  ``*args``), stored untouched as attributes of the same name;
* :meth:`Estimator.get_params` / :meth:`Estimator.set_params` with
  ``BaseEstimator``'s semantics (sorted names, nested ``<param>__<sub>`` keys
  for parameters that are estimators themselves);
* a ``repr`` listing the parameters that differ from their defaults, as
  scikit-learn's (``print_changed_only``), on one line (scikit-learn's pretty
  printer wraps past 80 columns and elides past 700 characters);
* ``__sklearn_tags__``, built on demand (scikit-learn is imported there, by
  which time the caller -- ``sklearn.base.is_classifier``, ``get_tags`` --
  has imported it anyway).

So ``sklearn.base.clone``, ``sklearn.utils.validation.check_is_fitted``
(learned attributes end in ``_``; an estimator may define
``__sklearn_is_fitted__``) and scikit-learn's model selection keep working.
:class:`ClassifierMixin` and :class:`ClusterMixin` stand for scikit-learn's
mixins of the same names: the estimator type (``_estimator_type`` and the
``estimator_type`` tag) and, for clusterers, ``fit_predict``.

``tests/test_import_cost.py`` holds every estimator of the package against
``sklearn.base.BaseEstimator``: the same ``get_params``, ``clone`` and tags.
"""

from __future__ import annotations

import inspect
import math
from collections import defaultdict
from typing import Any, ClassVar

from knowledge.errors import ConfigurationError

__all__ = ["ClassifierMixin", "ClusterMixin", "Estimator"]

#: (class, its ``__init__``) -> sorted parameter names; inspect.signature is slow.
_PARAM_NAMES: dict[tuple[type, Any], tuple[str, ...]] = {}


def _is_nan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


class Estimator:
    """Base of the package's estimators: ``BaseEstimator``'s parameter handling.

    Subclasses list every hyper-parameter as a named argument of ``__init__``
    and store it unchanged under its own name; learned state goes into
    attributes ending in ``_``, set by ``fit`` (or ``partial_fit``,
    ``from_dict``).
    """

    #: ``"classifier"``, ``"clusterer"`` or ``None``, as scikit-learn's mixins set it.
    _estimator_type: ClassVar[str | None] = None

    @classmethod
    def _get_param_names(cls) -> list[str]:
        """Names of the hyper-parameters: the arguments of ``__init__``, sorted.

        Raises
        ------
        RuntimeError
            ``__init__`` takes ``*args`` (as ``BaseEstimator``).
        """
        init = cls.__init__
        key = (cls, init)
        names = _PARAM_NAMES.get(key)
        if names is None:
            if init is object.__init__:
                names = ()
            else:
                parameters = [p for p in inspect.signature(init).parameters.values()
                              if p.name != "self" and p.kind != p.VAR_KEYWORD]
                if any(p.kind == p.VAR_POSITIONAL for p in parameters):
                    raise RuntimeError(
                        f"{cls.__name__}: an estimator lists its parameters in the signature "
                        f"of __init__ (no *args)")
                names = tuple(sorted(p.name for p in parameters))
            _PARAM_NAMES[key] = names
        return list(names)

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The hyper-parameters, by name.

        Parameters
        ----------
        deep : bool
            Also the parameters of parameters that are estimators, as
            ``<param>__<sub>``.

        Returns
        -------
        dict of str to object
        """
        out: dict[str, Any] = {}
        for key in self._get_param_names():
            value = getattr(self, key)
            if deep and hasattr(value, "get_params") and not isinstance(value, type):
                out.update((f"{key}__{k}", v) for k, v in value.get_params().items())
            out[key] = value
        return out

    def set_params(self, **params: Any) -> Estimator:
        """Set hyper-parameters (``<param>__<sub>`` for a nested estimator's); returns self.

        Nothing is checked here: as in scikit-learn, values are validated by ``fit``.

        Raises
        ------
        ConfigurationError
            A name that is not a parameter (also a ``ValueError``, as scikit-learn's).
        """
        if not params:
            return self
        valid = self.get_params(deep=True)
        nested: dict[str, dict[str, Any]] = defaultdict(dict)
        for key, value in params.items():
            name, delim, sub = key.partition("__")
            if name not in valid:
                raise ConfigurationError(
                    f"Invalid parameter {name!r} for estimator {self}. "
                    f"Valid parameters are: {self._get_param_names()!r}.")
            if delim:
                nested[name][sub] = value
            else:
                setattr(self, name, value)
                valid[name] = value
        for name, sub_params in nested.items():
            valid[name].set_params(**sub_params)
        return self

    def _changed_params(self) -> dict[str, Any]:
        """The parameters whose ``repr`` differs from their default's (as scikit-learn's repr)."""
        defaults = {name: p.default
                    for name, p in inspect.signature(type(self).__init__).parameters.items()}
        out = {}
        for k, v in self.get_params(deep=False).items():
            d = defaults.get(k, inspect.Parameter.empty)
            if d is inspect.Parameter.empty or (repr(v) != repr(d) and not (_is_nan(v) and _is_nan(d))):
                out[k] = v
        return out

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in sorted(self._changed_params().items()))
        return f"{type(self).__name__}({args})"

    def __sklearn_tags__(self):
        """scikit-learn's estimator tags (imports scikit-learn: only scikit-learn asks)."""
        from sklearn.utils import ClassifierTags, Tags, TargetTags

        tags = Tags(estimator_type=None, target_tags=TargetTags(required=False),
                    transformer_tags=None, regressor_tags=None, classifier_tags=None)
        if self._estimator_type == "classifier":
            tags.estimator_type = "classifier"
            tags.classifier_tags = ClassifierTags()
            tags.target_tags.required = True
        elif self._estimator_type == "clusterer":
            tags.estimator_type = "clusterer"
        return tags


class ClassifierMixin:
    """Marks a classifier, as ``sklearn.base.ClassifierMixin`` (put it before :class:`Estimator`).

    The classifier defines ``score`` itself (accuracy, computed with numpy).
    """

    _estimator_type: ClassVar[str | None] = "classifier"


class ClusterMixin:
    """Marks a clusterer, as ``sklearn.base.ClusterMixin`` (put it before :class:`Estimator`)."""

    _estimator_type: ClassVar[str | None] = "clusterer"

    def fit_predict(self, X, y=None, **kwargs):
        """``fit`` on ``X``, then the cluster label of each of its points (``labels_``).

        Parameters
        ----------
        X : array_like
            As for ``fit``.
        y : ignored
        **kwargs
            Passed to ``fit``.

        Returns
        -------
        ndarray of int, shape (n,)
        """
        self.fit(X, **kwargs)
        return self.labels_
