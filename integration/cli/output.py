"""What every command shares for its output: errors, JSON lines, plain-text tables, output paths.

Imports nothing of the project but :mod:`knowledge.errors`, so every command
module can use it and it imports none of them.
"""

from __future__ import annotations

import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from knowledge.errors import KnowledgeError


class CommandError(KnowledgeError, ValueError):
    """Bad command-line usage that argparse cannot catch."""


def one_line(text: object) -> str:
    """``text`` on one line: line breaks and runs of blanks become single spaces."""
    return " ".join(str(text).split())


def emit(obj: Any) -> None:
    """Write ``obj`` as one JSON line on stdout (``--json``; NaN and infinities refused)."""
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")


class StderrHandler(logging.Handler):
    """Log records as ``knowledge <cmd>: <level>: <message>`` on the *current* ``sys.stderr``.

    Looked up at every record, so in-process callers that swap ``sys.stderr``
    (tests) see the messages.

    Parameters
    ----------
    prog : str
        ``knowledge <cmd>``.
    verbose : int
        With ``> 0`` each line also names its logger.
    """

    def __init__(self, prog: str, verbose: int):
        super().__init__()
        self.prog = prog
        self.verbose = verbose

    def emit(self, record: logging.LogRecord) -> None:
        """Write one record as one line."""
        try:
            where = f" [{record.name}]" if self.verbose else ""
            sys.stderr.write(f"{self.prog}: {record.levelname.lower()}{where}: "
                             f"{record.getMessage()}\n")
        except Exception:  # pragma: no cover - logging must never raise
            self.handleError(record)


def format_table(header: Sequence[str], rows: Sequence[Sequence[object]], title: str | None = None) -> str:
    """Align columns; numbers right-aligned, text left-aligned.

    Parameters
    ----------
    header : sequence of str
    rows : sequence of sequences, each as long as ``header``
    title : str, optional
        A line above the table.
    """
    cells = [[str(h) for h in header]] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]

    def is_num(s: str) -> bool:
        return s.replace(".", "", 1).replace("%", "").replace("-", "", 1).strip().isdigit()

    lines = []
    if title:
        lines.append(title)
    for k, r in enumerate(cells):
        parts = [c.rjust(w) if (k and is_num(c)) else c.ljust(w) for c, w in zip(r, widths)]
        lines.append("  ".join(parts).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def pct(x: float | None) -> str:
    """A rate as ``97.8%`` (``-`` for none)."""
    return "-" if x is None else f"{100 * x:.1f}%"


def output_dir(path: str | Path, what: str) -> Path:
    """Create (if needed) the directory ``path`` for ``what``; a clear error if that is impossible.

    Raises
    ------
    CommandError
        ``path`` exists and is no directory, or cannot be created.
    """
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise CommandError(f"{out}: cannot write {what} there: exists and is not a directory") from None
    except OSError as exc:
        raise CommandError(f"{out}: cannot create the directory for {what}: "
                           f"{exc.strerror or exc}") from None
    return out


def file_in(out_dir: Path, name: str) -> Path:
    """The file ``name`` directly in ``out_dir``, refused when it would resolve anywhere else.

    The second guard behind the validated names (scene names, export stems):
    a name with a path separator, ``..`` or a link that leads out of
    ``out_dir`` never becomes a path that is written.

    Raises
    ------
    CommandError
        ``out_dir / name`` resolves outside ``out_dir`` (or to ``out_dir`` itself).
    """
    base = out_dir.resolve()
    path = out_dir / name
    resolved = path.resolve()
    if resolved.parent != base:
        raise CommandError(f"{path}: refusing to write outside the output directory {out_dir} "
                           f"(the name {name!r} leads to {resolved})")
    return path
