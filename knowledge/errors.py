"""Exception hierarchy of the knowledge module.

Every error the package raises on purpose derives from :class:`KnowledgeError`.
Each subclass also derives from the matching built-in exception, so callers that
already catch ``ValueError`` or ``KeyError`` keep working.

:class:`NotFittedError` also derives from scikit-learn's. Importing scikit-learn
takes about a second, and this module is imported by every command (``knowledge
--help`` too), so that class is made on first use of the name (PEP 562 module
``__getattr__``): ``from knowledge.errors import NotFittedError`` imports
scikit-learn, ``from knowledge.errors import KnowledgeError`` does not. It is
made once; every use gets the same class. The package's estimators raise it
through :func:`not_fitted`, which makes it only when one is raised: a module
that can raise it does not import scikit-learn.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING


class KnowledgeError(Exception):
    """Root of every error raised on purpose by this project."""


class TrajectoryError(KnowledgeError, ValueError):
    """A trajectory's arrays are malformed (shape, finiteness, time order, quaternions)."""


class RecordingError(KnowledgeError, ValueError):
    """A recording (CSV log, ROS bag, scene file) cannot be read.

    Parameters
    ----------
    message : str
        What was wrong, and what was expected.
    source : str, optional
        File (or bag topic) the problem was found in.
    line : int, optional
        1-based line number in ``source`` (CSV / YAML), when it applies.
    """

    def __init__(self, message: str, *, source: str | None = None, line: int | None = None):
        self.source = source
        self.line = line
        self.reason = message
        where = ""
        if source is not None:
            where = f"{source}"
            if line is not None:
                where += f", line {line}"
            where += ": "
        super().__init__(f"{where}{message}")


class ConfigurationError(KnowledgeError, ValueError):
    """A parameter, preset or model file is invalid."""


class UnknownNameError(KnowledgeError, KeyError):
    """A named thing (preset, object, scene, area) does not exist."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class TransferRefusedError(KnowledgeError, ValueError):
    """A scene's layout matches the source's too poorly to transfer knowledge to it.

    Parameters
    ----------
    message : str
        Names the match score and the threshold.
    score : float, optional
        The layout match score, in [0, 1].
    threshold : float, optional
        The threshold it fell below (``TransferParams.min_match_score``).
    """

    def __init__(self, message: str, *, score: float | None = None, threshold: float | None = None):
        super().__init__(message)
        self.score = score
        self.threshold = threshold


_NOT_FITTED_DOC = """A learned component was used before ``fit``.

    Also a :class:`sklearn.exceptions.NotFittedError`, so code written for
    scikit-learn estimators (``except sklearn.exceptions.NotFittedError``)
    treats this package's estimators alike, and, as scikit-learn's, a
    ``ValueError`` and an ``AttributeError``.
    """

_made_lock = threading.Lock()


def _make_not_fitted_error() -> type[KnowledgeError]:
    from sklearn.exceptions import NotFittedError as SklearnNotFittedError

    class NotFittedError(KnowledgeError, SklearnNotFittedError, ValueError, AttributeError):
        __doc__ = _NOT_FITTED_DOC

    NotFittedError.__qualname__ = "NotFittedError"
    return NotFittedError


if TYPE_CHECKING:
    from sklearn.exceptions import NotFittedError as _SklearnNotFittedError

    class NotFittedError(KnowledgeError, _SklearnNotFittedError, ValueError, AttributeError):
        """A learned component was used before ``fit`` (made on first use, see the module docstring)."""


def not_fitted(message: str) -> KnowledgeError:
    """A :class:`NotFittedError` with ``message``, to raise (imports scikit-learn then only).

    Parameters
    ----------
    message : str
        What was used before ``fit``, and what to call first.

    Returns
    -------
    NotFittedError
    """
    return __getattr__("NotFittedError")(message)


def __getattr__(name: str) -> type[KnowledgeError]:
    """Make :class:`NotFittedError` on first use (it imports scikit-learn)."""
    if name != "NotFittedError":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    with _made_lock:
        made = globals().get("NotFittedError")
        if made is None:
            made = globals()["NotFittedError"] = _make_not_fitted_error()
    return made
