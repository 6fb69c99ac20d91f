"""Exception hierarchy of the knowledge module.

Every error the package raises on purpose derives from :class:`KnowledgeError`.
Each subclass also derives from the matching built-in exception, so callers that
already catch ``ValueError`` or ``KeyError`` keep working.
"""

from __future__ import annotations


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


class NotFittedError(KnowledgeError, ValueError, AttributeError):
    """A learned component was used before ``fit``."""
