"""The error every Atlas problem is reported as."""

from __future__ import annotations

from typing import Any

from knowledge.errors import ConfigurationError


class AtlasError(ConfigurationError):
    """A bad Atlas file, class or reference.

    ``str(error)`` reads ``file:line: key.path: message`` (the line and the key
    path are left out where they do not apply), the form the ``knowledge atlas
    check`` command prints.

    Parameters
    ----------
    message : str
        What was wrong, and what was expected.
    source : str, optional
        The file (or folder) the problem was found in.
    key_path : str, optional
        Dotted path of the offending key inside the file's ``classes`` mapping,
        e.g. ``"cup.states.filled.max_acceleration"`` or ``"cup.grasps[1].approach"``;
        ``""`` for the file as a whole.
    line : int, optional
        1-based YAML line of that key, when known.

    Attributes
    ----------
    source : str or None
    key_path : str
    line : int or None
    reason : str
        ``message`` alone, without the location.
    """

    def __init__(self, message: str, *, source: str | None = None, key_path: str = "",
                 line: int | None = None):
        self.source = source
        self.key_path = key_path
        self.line = line
        self.reason = message
        where = ""
        if source is not None:
            where = source + (f":{line}" if line is not None else "") + ": "
        if key_path:
            where += f"{key_path}: "
        super().__init__(where + message)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields: ``file``, ``line``, ``key_path``, ``message``."""
        return {"file": self.source, "line": self.line, "key_path": self.key_path,
                "message": self.reason}
