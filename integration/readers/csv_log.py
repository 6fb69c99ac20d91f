"""Observation logs in the CSV long format: one row per object per sample.

The format (``shared/interfaces.md``, "Observation log, CSV")::

    t,object,x,y,z,qx,qy,qz,qw[,grasped][,grasp]

* ``t`` seconds on the recording's own clock; ``x, y, z`` metres in the world
  frame; ``qx, qy, qz, qw`` the body-to-world orientation, scalar last;
* ``object`` the tracked body's name (no comma, unless quoted); objects are
  interleaved and a missing sample is simply an absent row;
* ``grasped`` (optional) ``0``/``1``, 1 while a hand holds the object;
* ``grasp`` (optional, this project's extension) the grasp type while the object
  is held (e.g. ``handle``), empty where none is known.

Column order is free, names are case-insensitive, extra columns are ignored and
lines starting with ``#`` are comments. Line numbers in messages are 1-based
physical lines of the file (header, comments and blank lines included; ``\\n``,
``\\r\\n`` and a lone ``\\r`` each end a line).

How a log is read
-----------------
The header, and any comment or blank line before it, is read line by line. The
data rows are split and converted by pandas' C parser and checked with numpy
masks, so that a clean log costs about one ``pandas.read_csv`` of it:

1. *Fast path.* The data is parsed with quotes taken literally and
   ``skip_blank_lines=False``, so that row ``i`` is physical line
   ``header + 1 + i`` without looking for line breaks. It must parse with float
   columns for the numbers and no ``"`` anywhere: a row with more fields than
   the header, a non-numeric value, a comment or white-space line, a quote or
   a byte that is not UTF-8 send the file to the general path. A row with fewer
   fields has a NaN number or an empty text in its last field: rows with a NaN
   (blank lines among them) have their commas counted in the file's bytes; rows
   with an empty last text field only if the file's comma count says that some
   row is short.
2. *General path.* The line breaks, commas and quotes of the data are located
   with numpy; comment and blank lines, rows with the wrong number of fields
   and lines ending inside a quoted field are set aside (the last two as bad
   rows); the other lines are parsed together, numbers inferred per column.

Every row whose numbers did not all parse is then split with :mod:`csv` and its
numbers converted with :class:`float`, so that the accepted numbers and the
message naming the first bad value are what a row-by-row reader gives.
"""

from __future__ import annotations

import codecs
import csv
import io
import logging
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from os import PathLike
from typing import BinaryIO

import numpy as np
import pandas as pd

from knowledge.errors import RecordingError, TrajectoryError
from knowledge.formatting import plain, plural
from knowledge.trajectories.recording import Recording, RecordingIssue, TrackedBody
from knowledge.trajectories.trajectory import QUATERNION_NORM_TOLERANCE, Trajectory

logger = logging.getLogger(__name__)

#: Columns every log must have, in the order they are written.
REQUIRED_COLUMNS = ("t", "object", "x", "y", "z", "qx", "qy", "qz", "qw")
#: The optional grasp flag column.
GRASPED_COLUMN = "grasped"
#: The optional grasp type column (an extension of the contract).
GRASP_TYPE_COLUMN = "grasp"
#: The numeric columns, in the order of the internal (N, 8) value array.
NUMERIC_COLUMNS = ("t", "x", "y", "z", "qx", "qy", "qz", "qw")

_HEADER_TEXT = ",".join(REQUIRED_COLUMNS) + "[,grasped]"
_GRASP_VALUES = {"0": False, "1": True, "0.0": False, "1.0": True,
                 "false": False, "true": True}
#: Numeric fields the parser reads as NaN; each such row is then checked with float().
_NAN_TOKENS = ["", "nan", "NaN", "NAN", "-nan", "+nan", "-NaN", "+NaN"]
_LINE_BREAK = re.compile(rb"\r\n|\r|\n")
#: First bytes of a line that str.lstrip() may remove (then the line may be blank or a comment).
_MAYBE_SPACE = np.array([9, 11, 12, 28, 29, 30, 31, 32], dtype=np.uint8)
_COMMA, _QUOTE, _NEWLINE, _HASH = 44, 34, 10, 35
_HEAD_BYTES = 1 << 16
_CHUNK = 1 << 22  # bytes per numpy pass over a file's bytes (cache-sized)
_FEW_LINES = 10_000  # lines looked at one by one rather than by numpy passes over the file
_UTF8_CHUNK = 1 << 24


@dataclass(frozen=True)
class _Layout:
    """Where the known columns are, from the header.

    Attributes
    ----------
    columns : dict of str to int
        Field index of each known column present.
    n_fields : int
        Fields in the header; a row may have at most this many.
    needed : int
        One more than the largest known field index; a row needs at least this many.
    header_line : int
        Physical line of the header, 1-based.
    start : int
        Byte offset of the first data line (just after the header's line break).
    """

    columns: dict[str, int]
    n_fields: int
    needed: int
    header_line: int
    start: int

    @property
    def numeric(self) -> list[int]:
        """Field indices of :data:`NUMERIC_COLUMNS`, in that order."""
        return [self.columns[c] for c in NUMERIC_COLUMNS]

    @property
    def text(self) -> list[int]:
        """Field indices of the known text columns (object, grasped, grasp)."""
        return [self.columns[c] for c in ("object", GRASPED_COLUMN, GRASP_TYPE_COLUMN)
                if c in self.columns]

    def fields_message(self, count: int) -> str:
        """The issue of a row with ``count`` fields."""
        return f"expected {self.n_fields} comma-separated fields as in the header, got {count}"


@dataclass
class _Table:
    """The well-formed data rows of a log, as parsed, before their values are checked.

    Attributes
    ----------
    values : ndarray, shape (N, 8)
        ``t`` s, ``x, y, z`` m, ``qx, qy, qz, qw``; NaN where the parser read no
        number (those rows are read again one by one).
    lines : ndarray of int, shape (N,)
        Physical line of each row.
    text : dict of int to (ndarray of int, list of str)
        Per text column's field index: the category code of each row, shape
        (N,), and the categories (raw field text); code -1 is an empty field.
    n_rows : int
        Data rows of the file (not blank, not comments), including the rows
        already rejected in ``issues``.
    issues : list of (int, str)
        Rows rejected while parsing (wrong number of fields, open quote).
    line_text : callable
        Physical line number -> that line's text, without its line break.
    """

    values: np.ndarray
    lines: np.ndarray
    text: dict[int, tuple[np.ndarray, list[str]]]
    n_rows: int
    issues: list[tuple[int, str]]
    line_text: Callable[[int], str]


class _Lines:
    """Index of the physical lines of the data part of a log (after the header).

    Parameters
    ----------
    data : bytes
        The whole file.
    start : int
        Byte offset where the data part starts.
    first_line : int
        Physical line number (1-based) of the line starting at ``start``.

    Attributes
    ----------
    region : memoryview
        The data part, with every line break made ``\\n``.
    buf : ndarray of uint8, shape (len(region),)
        ``region`` as bytes.
    starts, ends : ndarray of int, shape (L,)
        Byte range of each line in ``region``, without its line break.
    """

    def __init__(self, data: bytes, start: int, first_line: int):
        if data.find(b"\r", start) >= 0:  # one "\n" per line break keeps the numbering
            data = data[start:].replace(b"\r\n", b"\n").replace(b"\r", b"\n")
            start = 0
        self.region = memoryview(data)[start:]
        self.first_line = first_line
        self.buf = np.frombuffer(data, dtype=np.uint8, offset=start)
        breaks = _positions(self.buf, _NEWLINE)
        ends = breaks if not len(self.buf) or self.buf[-1] == _NEWLINE else np.append(
            breaks, len(self.buf))
        self.ends = ends
        self.starts = np.concatenate([[0], breaks + 1])[:len(ends)]
        self._commas: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.ends)

    def text(self, line: int) -> str:
        """The text of physical line ``line`` (1-based), without its line break."""
        i = line - self.first_line
        return str(self.region[self.starts[i]:self.ends[i]], "utf-8", errors="replace")

    def commas(self, which: np.ndarray | None = None) -> np.ndarray:
        """Commas on each line (or on lines ``which``, 0-based), quotes not considered.

        Returns
        -------
        ndarray of int, shape (L,) or ``which.shape``
        """
        if which is not None and len(which) <= _FEW_LINES and self._commas is None:
            return np.array([self.buf[self.starts[i]:self.ends[i]].tobytes().count(b",")
                             for i in which.tolist()], dtype=np.int64)
        if self._commas is None:
            self._commas = _positions(self.buf, _COMMA)
        starts, ends = (self.starts, self.ends) if which is None else (self.starts[which],
                                                                       self.ends[which])
        return np.searchsorted(self._commas, ends) - np.searchsorted(self._commas, starts)


def _positions(buf: np.ndarray, byte: int) -> np.ndarray:
    """Indices of ``byte`` in ``buf`` (uint8, shape (B,)), found a few MB at a time."""
    parts = [np.flatnonzero(buf[lo:lo + _CHUNK] == byte) + lo for lo in range(0, len(buf), _CHUNK)]
    return np.concatenate(parts) if parts else np.empty(0, dtype=np.intp)


def _count(buf: np.ndarray, byte: int) -> int:
    """How often ``byte`` occurs in ``buf`` (uint8, shape (B,)), counted a few MB at a time."""
    return sum(int(np.count_nonzero(buf[lo:lo + _CHUNK] == byte))
               for lo in range(0, len(buf), _CHUNK))


def _split(text: str) -> list[str]:
    """The fields of one line, as :mod:`csv` splits them (quotes too)."""
    try:
        return next(csv.reader([text]), [])
    except csv.Error:  # e.g. a field over csv.field_size_limit()
        return text.split(",")


def _is_blank(fields: list[str]) -> bool:
    """A line without content (no field, or one field of white space)."""
    return not fields or (len(fields) == 1 and not fields[0].strip())


def read_csv_log(path: str | PathLike[str], *, strict: bool = False) -> Recording:
    """Read an observation log in the CSV long format.

    Parameters
    ----------
    path : str or path-like
        The ``.csv`` file (UTF-8, optional BOM; ``\\n``, ``\\r\\n`` or ``\\r``
        line breaks).
    strict : bool
        If true, any skipped row (or dropped body) makes the whole read fail
        with a :class:`RecordingError` naming the earliest offending line.

    Returns
    -------
    Recording
        ``source=str(path)``; ``bodies`` in order of first appearance, each a
        :class:`TrackedBody` whose trajectory has ``t`` (T,) s, ``position``
        (T, 3) m and ``orientation`` (T, 4) xyzw (near-unit quaternions are
        normalised), and ``grasped`` (T,) bool when the file has the column,
        else ``None``; ``issues`` the skipped rows, by line number.

    Raises
    ------
    RecordingError
        The file is missing or unreadable, not UTF-8 (naming the line and byte
        offset), empty, header-only, lacks a required column, has no valid row,
        or (``strict``) has any bad row.

    Notes
    -----
    A row is skipped, with a :class:`RecordingIssue` naming its line, when it
    has the wrong number of fields (more than the header, or too few to reach
    every known column), a quoted field not closed on its line, an empty or
    non-numeric or non-finite value, an empty object name, a ``grasped`` value
    other than 0/1 (``true``/``false`` and ``0.0``/``1.0`` are accepted), a zero
    quaternion or one whose norm is more than
    :data:`knowledge.trajectories.trajectory.QUATERNION_NORM_TOLERANCE` from 1,
    or a time before the previous valid sample of the same object. A row
    repeating the time of the object's previous valid sample (the same body
    twice in one frame: NatNet bridges repeat bodies) is dropped without an
    issue, keeping the first, with one summary warning for the file.
    A body left with a single valid sample is dropped (a trajectory needs two).
    Blank lines and ``#`` comment lines are skipped silently. Fields and names
    are stripped of surrounding white space; quoted fields follow :mod:`csv`.
    """
    source = str(path)
    try:
        handle = open(path, "rb")  # noqa: SIM115 - closed below
    except FileNotFoundError:
        raise RecordingError("no such file", source=source) from None
    except OSError as exc:
        raise RecordingError(f"cannot open file: {exc.strerror or exc}", source=source) from None
    try:
        with handle:
            layout = _read_header(handle, source)
            table = _parse_fast(handle, layout)
            if table is None:
                logger.debug("%s: not a plain log; reading it on the general path", source)
                table = _parse_general(_read_all(handle), layout, source)
    except OSError as exc:
        raise RecordingError(f"cannot read file: {exc.strerror or exc}", source=source) from None
    if table.n_rows == 0:
        raise RecordingError(f"no data rows after the header (line {layout.header_line}); "
                             f"expected one row per object per sample: {_HEADER_TEXT}",
                             source=source)
    bodies, issues = _check_rows(table, layout, source)

    issues.sort(key=lambda item: item[0])
    if strict and issues:
        line, reason = issues[0]
        more = f" ({plural(len(issues) - 1, 'more bad row')})" if len(issues) > 1 else ""
        raise RecordingError(f"{reason}{more}", source=source, line=line)
    if not bodies:
        first = f"; first problem: line {issues[0][0]}: {issues[0][1]}" if issues else ""
        raise RecordingError(f"no valid rows: {plural(table.n_rows, 'data row')} read, none "
                             f"usable{first}", source=source)
    if issues:
        logger.warning("%s: skipped %s (first at line %d: %s)", source,
                       plural(len(issues), "bad row"), issues[0][0], issues[0][1])
    return Recording(source=source, bodies=bodies,
                     issues=[RecordingIssue(source, line, reason) for line, reason in issues])


def _read_all(handle: BinaryIO) -> bytes:
    """The whole file."""
    handle.seek(0)
    return handle.read()


def _not_utf8(data: bytes, exc: UnicodeDecodeError, offset: int, source: str) -> RecordingError:
    """The error for an invalid UTF-8 byte at file offset ``offset + exc.start``."""
    where = offset + exc.start
    line = len(_LINE_BREAK.findall(data, 0, where)) + 1
    return RecordingError(f"not UTF-8 text: {exc.reason} at byte {where}", source=source,
                          line=line)


def _read_header(handle: BinaryIO, source: str) -> _Layout:
    """Find the header (the first line with content that is not a comment) and read it.

    Reads from the start of ``handle`` only as far as the header.

    Raises
    ------
    RecordingError
        No header, a required column missing or a column twice, or a line up to
        the header that is not UTF-8.
    """
    data = b""
    while True:
        chunk = handle.read(max(len(data), _HEAD_BYTES))
        data += chunk
        found = _scan_header(data, not chunk, source)
        if found is not None:
            header, line, start = found
            columns = _column_indices(header, line, source)
            return _Layout(columns, len(header), max(columns.values()) + 1, line, start)
        if not chunk:
            raise RecordingError(f"empty file; expected a header line {_HEADER_TEXT}",
                                 source=source)


def _scan_header(data: bytes, complete: bool,
                 source: str) -> tuple[list[str], int, int] | None:
    """The header in the first bytes ``data`` of the file.

    Parameters
    ----------
    data : bytes
        The start of the file.
    complete : bool
        ``data`` is the whole file (else its last line may be cut).

    Returns
    -------
    (list of str, int, int) or None
        The header's fields, its physical line number and the byte offset just
        after its line break; ``None`` when ``data`` ends before the header.
    """
    pos = 3 if data.startswith(b"\xef\xbb\xbf") else 0
    line = 0
    while pos < len(data):
        found = _LINE_BREAK.search(data, pos)
        if not complete and (found is None or found.end() == len(data)):
            return None  # the line may go on (or "\r" be the start of "\r\n")
        end, after = (found.start(), found.end()) if found else (len(data), len(data))
        line += 1
        try:
            text = data[pos:end].decode("utf-8")
        except UnicodeDecodeError as exc:
            raise _not_utf8(data, exc, pos, source) from None
        pos = after
        if text.lstrip().startswith("#"):
            continue
        row = _split(text)
        if any(cell.strip() for cell in row):
            return row, line, pos
    return None


def _column_indices(header: list[str], line: int, source: str) -> dict[str, int]:
    """Map the known column names to their field index; check required ones."""
    names = [cell.strip().lower() for cell in header]
    columns: dict[str, int] = {}
    for index, name in enumerate(names):
        if name in (*REQUIRED_COLUMNS, GRASPED_COLUMN, GRASP_TYPE_COLUMN):
            if name in columns:
                raise RecordingError(f"column {name!r} appears twice in the header",
                                     source=source, line=line)
            columns[name] = index
    missing = [c for c in REQUIRED_COLUMNS if c not in columns]
    if missing:
        raise RecordingError(
            f"missing required column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(repr(c) for c in missing)}; expected header {_HEADER_TEXT}, "
            f"got {','.join(names)}", source=source, line=line)
    return columns


def _categories(frame: pd.DataFrame, index: int) -> tuple[np.ndarray, list[str]]:
    """Codes, shape (N,), and categories (raw text) of a categorical column."""
    values = frame[index].array
    return np.asarray(values.codes), [str(c) for c in values.categories]


def _parse_fast(handle: BinaryIO, layout: _Layout) -> _Table | None:
    """Parse the data of a log without quotes, comments or malformed rows.

    Returns
    -------
    _Table or None
        ``None`` when the log needs :func:`_parse_general` (see the module
        docstring).
    """
    numeric = layout.numeric
    dtype: dict[int, object] = {i: "category" for i in range(layout.n_fields)}
    dtype.update({i: np.float64 for i in numeric})
    handle.seek(layout.start)
    try:
        with warnings.catch_warnings():
            # a first row longer than the header is only a warning: then it is not plain
            warnings.simplefilter("error", pd.errors.ParserWarning)
            frame = pd.read_csv(handle, header=None, names=list(range(layout.n_fields)),
                                index_col=False, dtype=dtype, skip_blank_lines=False,
                                keep_default_na=False, na_values=dict.fromkeys(numeric, _NAN_TOKENS),
                                quoting=csv.QUOTE_NONE, encoding="utf-8", engine="c")
    except (ValueError, pd.errors.ParserWarning):  # incl. ParserError, UnicodeDecodeError
        return None
    text = {i: _categories(frame, i) for i in range(layout.n_fields) if i not in numeric}
    if any('"' in category for _, categories in text.values() for category in categories):
        return None
    values = frame[numeric].to_numpy(dtype=np.float64)
    n = len(values)
    lines = np.arange(layout.header_line + 1, layout.header_line + 1 + n, dtype=np.int64)

    # No row has more fields than the header (else the parse fails). One with
    # fewer has NaN or an empty text in its last field: see _field_counts.
    nan_rows = np.flatnonzero(~np.isfinite(values).all(axis=1))
    maybe_short = np.zeros(n, dtype=bool)
    last = layout.n_fields - 1
    if last in text:
        codes, categories = text[last]
        maybe_short = np.array([c == "" for c in categories] + [True])[codes]
        maybe_short[nan_rows] = False
    keep = np.ones(n, dtype=bool)
    issues: list[tuple[int, str]] = []
    index = None
    if len(nan_rows) or maybe_short.any():
        index, rows, fields = _field_counts(_read_all(handle), layout, nan_rows, maybe_short)
        if index is not None:
            if len(index) != n:  # pragma: no cover - the parser and the index cannot disagree
                return None
            blank = index.starts[rows] == index.ends[rows]
            short = ~blank & (fields < layout.needed)
            keep[rows[blank | short]] = False
            issues = [(int(lines[r]), layout.fields_message(int(f)))
                      for r, f in zip(rows[short].tolist(), fields[short].tolist(), strict=True)]
    n_rows = int(np.count_nonzero(keep)) + len(issues)
    text = {i: text[i] for i in layout.text}
    if not keep.all():
        values, lines = values[keep], lines[keep]
        text = {i: (codes[keep], categories) for i, (codes, categories) in text.items()}
    # every row with a NaN is unsure, so the index exists whenever a line is asked for
    return _Table(values, lines, text, n_rows, issues,
                  index.text if index is not None else _no_line_text)


def _field_counts(data: bytes, layout: _Layout, nan_rows: np.ndarray,
                  maybe_short: np.ndarray) -> tuple[_Lines | None, np.ndarray, np.ndarray]:
    """Field counts of the fast path's rows that may be short, from the file's bytes.

    Rows with a NaN are counted one by one (they are read again anyway). Rows
    whose last field is an empty text are counted only if the file's commas do
    not add up to full rows for all rows but those with a NaN.

    Parameters
    ----------
    data : bytes
        The whole file.
    layout : _Layout
    nan_rows : ndarray of int, shape (K,)
        Rows with a NaN number.
    maybe_short : ndarray of bool, shape (N,)
        The other rows whose last field is an empty text.

    Returns
    -------
    index : _Lines or None
        The line index, if it was needed (``None`` only when ``rows`` is empty).
    rows : ndarray of int, shape (R,)
        The rows counted: ``nan_rows``, and those of ``maybe_short`` if needed.
    fields : ndarray of int, shape (R,)
        Their field counts.
    """
    index = _Lines(data, layout.start, layout.header_line + 1) if len(nan_rows) else None
    commas = index.commas(nan_rows) if index is not None else np.empty(0, dtype=np.int64)
    if maybe_short.any():
        full = (len(maybe_short) - len(nan_rows)) * (layout.n_fields - 1)
        if _count(np.frombuffer(data, dtype=np.uint8, offset=layout.start),
                  _COMMA) - int(commas.sum()) != full:
            if index is None:
                index = _Lines(data, layout.start, layout.header_line + 1)
            rows = np.union1d(nan_rows, np.flatnonzero(maybe_short))
            return index, rows, index.commas(rows) + 1
    return index, nan_rows, commas + 1


def _no_line_text(line: int) -> str:  # pragma: no cover - never called: see _parse_fast
    raise AssertionError(f"line {line} was not indexed")


def _check_utf8(data: bytes, start: int, source: str) -> None:
    """Raise a :class:`RecordingError` naming the first byte after ``start`` that is not UTF-8.

    Decodes in chunks, so that a large file is never held as text.
    """
    if data.isascii():
        return
    decoder = codecs.getincrementaldecoder("utf-8")()
    view = memoryview(data)
    for pos in range(start, len(data), _UTF8_CHUNK):
        pending = len(decoder.getstate()[0])
        try:
            decoder.decode(view[pos:pos + _UTF8_CHUNK], final=pos + _UTF8_CHUNK >= len(data))
        except UnicodeDecodeError as exc:
            raise _not_utf8(data, exc, pos - pending, source) from None


def _parse_general(data: bytes, layout: _Layout, source: str) -> _Table:
    """Parse any log: set aside comment, blank and malformed lines, parse the rest together.

    Raises
    ------
    RecordingError
        The data is not UTF-8.
    """
    _check_utf8(data, layout.start, source)
    index = _Lines(data, layout.start, layout.header_line + 1)
    buf, starts, ends = index.buf, index.starts, index.ends
    n_lines = len(index)
    lines = np.arange(index.first_line, index.first_line + n_lines, dtype=np.int64)

    fields = index.commas() + 1
    has_quote = np.zeros(n_lines, dtype=bool)
    if data.find(b'"', layout.start) >= 0:
        quotes = _positions(buf, _QUOTE)
        has_quote = np.searchsorted(quotes, ends) > np.searchsorted(quotes, starts)
    blank = starts == ends
    first = np.full(n_lines, _NEWLINE, dtype=np.uint8)
    first[~blank] = buf[starts[~blank]]
    comment = first == _HASH
    open_quote = np.zeros(n_lines, dtype=bool)
    # Lines with quotes, or that may start with white space: look at each.
    for i in np.flatnonzero(has_quote | np.isin(first, _MAYBE_SPACE) | (first >= 0x80)).tolist():
        text = index.text(int(lines[i]))
        if text.lstrip().startswith("#"):
            comment[i] = True
        elif has_quote[i]:
            reader = csv.reader([text + "\n", ""])
            try:
                row = next(reader, [])
            except csv.Error:  # e.g. a field over csv.field_size_limit()
                row = text.split(",")
            open_quote[i] = reader.line_num > 1  # the quoted field ran on into the next line
            fields[i] = len(row)
            blank[i] = _is_blank(row)
        else:
            blank[i] = fields[i] == 1 and not text.strip()
    data_line = ~(comment | blank)
    wrong = data_line & ~open_quote & ((fields < layout.needed) | (fields > layout.n_fields))
    issues = [(int(lines[i]), "a quoted field is not closed on this line; expected the closing "
                              "'\"' before the line ends (line breaks inside a field are not "
                              "supported)") for i in np.flatnonzero(data_line & open_quote)]
    issues += [(int(lines[i]), layout.fields_message(int(fields[i])))
               for i in np.flatnonzero(wrong)]
    good = data_line & ~open_quote & ~wrong
    n_good = int(np.count_nonzero(good))
    if n_good:
        frame = _read_lines(index, good, layout, source)
        if len(frame) != n_good:  # pragma: no cover - defensive
            raise RecordingError(f"malformed CSV: {len(frame)} rows parsed from {n_good} lines",
                                 source=source)
        values = np.empty((len(NUMERIC_COLUMNS), n_good)).T  # F order, as on the fast path
        for k, i in enumerate(layout.numeric):
            values[:, k] = _as_numbers(frame[i])
        text = {i: _categories(frame, i) for i in layout.text}
    else:
        values = np.empty((0, len(NUMERIC_COLUMNS)))
        text = {i: (np.empty(0, dtype=np.int8), []) for i in layout.text}
    return _Table(values, lines[good], text, int(np.count_nonzero(data_line)), issues,
                  index.text)


def _read_lines(index: _Lines, good: np.ndarray, layout: _Layout, source: str) -> pd.DataFrame:
    """Parse the lines flagged ``good``: the known columns, numbers inferred."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], good.astype(np.int8), [0]])))
    pieces = []
    for a, b in zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True):
        pieces += [index.region[index.starts[a]:index.ends[b - 1]], b"\n"]
    numeric = layout.numeric
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", pd.errors.DtypeWarning)
            return pd.read_csv(io.BytesIO(b"".join(pieces)), header=None,
                               names=list(range(layout.n_fields)),
                               usecols=sorted(layout.columns.values()), index_col=False,
                               dtype=dict.fromkeys(layout.text, "category"),
                               skip_blank_lines=False, keep_default_na=False,
                               na_values=dict.fromkeys(numeric, _NAN_TOKENS),
                               encoding="utf-8", engine="c")
    except ValueError as exc:  # pragma: no cover - the lines were checked above
        raise RecordingError(f"malformed CSV: {exc}", source=source) from None


def _as_numbers(column: pd.Series) -> np.ndarray:
    """A parsed column as float64, shape (N,), NaN where it holds no number."""
    kind = column.dtype.kind
    if kind in "fiu":
        return column.to_numpy(dtype=np.float64)
    if kind == "b":  # "True"/"False": not numbers
        return np.full(len(column), np.nan)
    return pd.to_numeric(column, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)


def _read_numbers(fields: list[str], columns: dict[str, int]) -> tuple[list[float] | None, str]:
    """The numbers of one row converted by :class:`float`, or why not.

    Returns
    -------
    values : list of float (8,) or None
        ``None`` when a field is empty or not a number.
    reason : str
        Names the first such field (in :data:`NUMERIC_COLUMNS` order), else ``""``.
    """
    values = []
    for name in NUMERIC_COLUMNS:
        text = fields[columns[name]]
        if not text.strip():
            return None, f"empty value in column {name!r}; expected a number"
        try:
            values.append(float(text))
        except ValueError:
            return None, f"value {text!r} in column {name!r} is not a number"
    return values, ""


def _check_rows(table: _Table, layout: _Layout,
                source: str) -> tuple[dict[str, TrackedBody], list[tuple[int, str]]]:
    """Check the values of the parsed rows and build the bodies.

    Each rejected row gets one issue, for the first check it fails, in this
    order: its numbers, its object name, its ``grasped`` flag, finite values,
    its quaternion, its time.

    Returns
    -------
    bodies : dict of str to TrackedBody
        In order of first appearance among the rows whose fields could be read.
    issues : list of (int, str)
        ``table.issues`` and the rows rejected here, unsorted.
    """
    columns = layout.columns
    values, lines = table.values, table.lines
    issues = list(table.issues)
    readable = np.ones(len(values), dtype=bool)
    unsure = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if len(unsure) and not values.flags.writeable:
        values = values.copy()
    for row in unsure.tolist():
        numbers, reason = _read_numbers(_split(table.line_text(int(lines[row]))), columns)
        if numbers is None:
            readable[row] = False
            issues.append((int(lines[row]), reason))
        else:
            values[row] = numbers

    codes, raw = table.text[columns["object"]]
    names = [name.strip() for name in raw] + [""]  # code -1: an empty field
    unique = list(dict.fromkeys(name for name in names if name))
    small = np.int16 if len(unique) < 2**15 else np.int64  # int16 sorts by radix
    number = {name: k for k, name in enumerate(unique)}
    body = np.array([number.get(name, -1) for name in names], dtype=small)[codes]
    for row in np.flatnonzero(readable & (body < 0)).tolist():
        issues.append((int(lines[row]), "empty value in column 'object'; "
                                        "expected the tracked body's name"))
    readable &= body >= 0

    grasped = None
    if GRASPED_COLUMN in columns:
        codes, raw = table.text[columns[GRASPED_COLUMN]]
        raw = [*raw, ""]
        flag_of = np.array([_GRASP_VALUES.get(v.strip().lower(), -1) for v in raw], dtype=np.int8)
        flags = flag_of[codes]
        for row in np.flatnonzero(readable & (flags < 0)).tolist():
            issues.append((int(lines[row]), f"value {raw[codes[row]]!r} in column 'grasped'; "
                                            "expected 0 or 1"))
        readable &= flags >= 0
        grasped = flags == 1
    types = None
    if GRASP_TYPE_COLUMN in columns:
        codes, raw = table.text[columns[GRASP_TYPE_COLUMN]]
        types = np.array([v.strip() for v in raw] + [""], dtype=str)[codes]

    keep = _check_values(values, lines, readable, issues)
    # each body's readable rows in file order, bodies by their first readable row
    order = np.flatnonzero(readable)
    order = order[np.argsort(body[order], kind="stable")]
    groups = np.split(order, np.flatnonzero(np.diff(body[order])) + 1) if len(order) else []
    bodies: dict[str, TrackedBody] = {}
    repeated = 0
    for group in sorted(groups, key=lambda g: int(g[0])):
        name = unique[body[group[0]]]
        rows, backwards, repeats = _in_time_order(group[keep[group]], values[:, 0], lines, name,
                                                  issues)
        repeated += repeats
        if len(rows) == 0:
            continue
        if len(rows) == 1:
            issues.append((int(lines[rows[0]]), _single_sample_message(name, backwards)))
            continue
        try:
            trajectory = Trajectory(values[rows, 0], values[rows, 1:4], values[rows, 4:8],
                                    name=name)
        except TrajectoryError as exc:  # pragma: no cover - rows were checked above
            raise RecordingError(str(exc), source=source) from None
        bodies[name] = TrackedBody(name, trajectory,
                                   None if grasped is None else grasped[rows],
                                   None if types is None else types[rows])
    if repeated:
        logger.warning("%s: dropped %s repeating an object's time stamp (the same body twice in "
                       "one frame, as NatNet bridges write); kept the first of each", source,
                       plural(repeated, "row"))
    return bodies, issues


def _check_values(data: np.ndarray, lines: np.ndarray, rows: np.ndarray,
                  issues: list[tuple[int, str]]) -> np.ndarray:
    """Flag rows with non-finite values or unusable quaternions.

    Parameters
    ----------
    data : ndarray, shape (N, 8)
        ``t, x, y, z, qx, qy, qz, qw`` per row.
    lines : ndarray of int, shape (N,)
        File line of each row.
    rows : ndarray of bool, shape (N,)
        The rows to check; the others are rejected already.
    issues : list of (int, str)
        Appended to.

    Returns
    -------
    ndarray of bool, shape (N,)
        True for the rows of ``rows`` that passed.
    """
    finite = np.isfinite(data)
    keep = rows & finite.all(axis=1)
    for row in np.flatnonzero(rows & ~keep).tolist():
        col = int(np.argmin(finite[row]))
        issues.append((int(lines[row]), f"non-finite value {plain(data[row, col])} in column "
                                        f"{NUMERIC_COLUMNS[col]!r}; expected a finite number"))
    q = data[:, 4:8]
    with np.errstate(invalid="ignore"):
        norm = np.sqrt(np.einsum("ij,ij->i", q, q))
    zero = keep & (norm == 0)
    off = keep & ~zero & (np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE)
    for row in np.flatnonzero(zero).tolist():
        issues.append((int(lines[row]), "zero quaternion (qx, qy, qz, qw all 0); "
                                        "expected a unit quaternion"))
    for row in np.flatnonzero(off).tolist():
        issues.append((int(lines[row]),
                       f"quaternion norm {norm[row]:.6g}; expected a unit quaternion (norm within "
                       f"{QUATERNION_NORM_TOLERANCE} of 1)"))
    return keep & ~zero & ~off


@dataclass(frozen=True)
class _Backwards:
    """The first row of a body rejected for its time, and the valid sample before it.

    Attributes
    ----------
    line, t : int, float
        The rejected row's line and time (s).
    previous_line, previous_t : int, float
        Line and time (s) of the body's previous valid sample.
    """

    line: int
    t: float
    previous_line: int
    previous_t: float


def _in_time_order(rows: np.ndarray, t: np.ndarray, lines: np.ndarray, name: str,
                   issues: list[tuple[int, str]]) -> tuple[np.ndarray, _Backwards | None, int]:
    """Drop the rows of one body whose time is not after its previous valid sample.

    A row is rejected when its ``t`` is at most the largest ``t`` of the body's
    earlier rows (rejected rows never raise that maximum, so it is the time of
    the last kept sample). A row whose ``t`` equals that time is the same body
    written twice in one frame (NatNet bridges repeat bodies): it is dropped
    without an issue (the first is kept) and only counted.

    Parameters
    ----------
    rows : ndarray of int, shape (R,)
        The body's valid rows, in file order.
    t : ndarray, shape (N,)
        Time of every row, s.
    lines : ndarray of int, shape (N,)
        File line of every row.
    name : str
        The body, for the messages.
    issues : list of (int, str)
        Appended to.

    Returns
    -------
    rows : ndarray of int, shape (R',)
        The rows kept.
    first : _Backwards or None
        The first row rejected for a decreasing time, if any.
    repeated : int
        Rows dropped for repeating the last kept time.
    """
    if len(rows) < 2:
        return rows, None, 0
    tg = t[rows]
    before = np.maximum.accumulate(tg)[:-1]
    bad = np.flatnonzero(tg[1:] <= before) + 1
    if not len(bad):
        return rows, None, 0
    repeated = tg[bad] == before[bad - 1]
    rises = np.concatenate([[True], tg[1:] > before])
    last_rise = np.maximum.accumulate(np.where(rises, np.arange(len(tg)), 0))
    first = None
    for i in bad[~repeated].tolist():
        row, prev = rows[i], rows[last_rise[i - 1]]
        step = _Backwards(int(lines[row]), float(t[row]), int(lines[prev]), float(t[prev]))
        first = first or step
        how = (f"the times decrease (the previous valid sample, line {step.previous_line}, "
               f"has t={plain(step.previous_t)})")
        issues.append((step.line, f"time t={plain(step.t)} of object {name!r} does not "
                                  f"increase: {how}; expected strictly increasing times per "
                                  "object"))
    return np.delete(rows, bad), first, int(repeated.sum())


def _single_sample_message(name: str, backwards: _Backwards | None) -> str:
    """Why body ``name`` is dropped with one valid sample (naming decreasing times if so)."""
    if backwards is None:
        return (f"object {name!r} has only this one valid sample; a trajectory needs at least 2, "
                "so the object is dropped")
    what = (f"the times of object {name!r} decrease after this sample (first at line "
            f"{backwards.line}: t={plain(backwards.t)} after t="
            f"{plain(backwards.previous_t)})")
    return (f"{what}, which leaves it the object's only valid sample; a trajectory needs at "
            "least 2, so the object is dropped")


def _check_name(name: str, path: str) -> None:
    """Refuse object names that would not read back unchanged."""
    if not name or name != name.strip() or any(c in name for c in ',"\r\n'):
        raise RecordingError(
            f"object name {name!r} cannot be written: expected a non-empty name without commas, "
            "quotes, line breaks or surrounding spaces", source=path)


def write_csv_log(path: str | PathLike[str], recording: Recording, *,
                  digits: int | None = None) -> None:
    """Write a recording as a CSV long-format observation log.

    Rows are in time order (ties in body order); the ``grasped`` column is
    written iff any body has grasp flags (bodies without flags get 0), the
    ``grasp`` column iff any body has grasp types (others get an empty value).

    Parameters
    ----------
    path : str or path-like
        File to create or overwrite.
    recording : Recording
        Its bodies' trajectories (t s, position m, orientation xyzw).
    digits : int, optional
        Significant digits for positions and quaternions (at least 9). By
        default every value is written in the shortest form that reads back
        to the identical float64; times always are.

    Raises
    ------
    RecordingError
        No bodies, a name that would not read back, or the file cannot be written.
    """
    target = str(path)
    bodies = list(recording.bodies.values())
    if not bodies:
        raise RecordingError("nothing to write: the recording has no bodies", source=target)
    if digits is not None and digits < 9:
        raise RecordingError(f"digits must be at least 9, got {digits}", source=target)
    for body in bodies:
        _check_name(body.name, target)
    with_grasp = any(body.grasped is not None for body in bodies)
    with_types = any(body.grasp_type is not None for body in bodies)
    for body in bodies:
        if body.grasp_type is not None:
            for value in np.unique(body.grasp_type):
                if value != value.strip() or any(c in value for c in ',"\r\n'):
                    raise RecordingError(f"grasp type {value!r} of {body.name!r} cannot be written: "
                                         "expected no commas, quotes, line breaks or surrounding "
                                         "spaces", source=target)

    t = np.concatenate([body.trajectory.t for body in bodies])
    index = np.concatenate([np.full(len(body.trajectory), i) for i, body in enumerate(bodies)])
    order = np.lexsort((index, t))
    pose = np.concatenate([np.hstack([body.trajectory.position, body.trajectory.orientation])
                           for body in bodies])[order].tolist()
    flags = None
    if with_grasp:
        flags = np.concatenate([
            body.grasped if body.grasped is not None else np.zeros(len(body.trajectory), bool)
            for body in bodies]).astype(int)[order].tolist()
    types = None
    if with_types:
        types = np.concatenate([
            body.grasp_type if body.grasp_type is not None else np.full(len(body.trajectory), "")
            for body in bodies])[order].tolist()
    fmt = repr if digits is None else (lambda v, _f=f"{{:.{digits}g}}": _f.format(v))
    names = [bodies[i].name for i in index[order].tolist()]
    times = t[order].tolist()

    header = (",".join(REQUIRED_COLUMNS) + (f",{GRASPED_COLUMN}" if with_grasp else "")
              + (f",{GRASP_TYPE_COLUMN}" if with_types else ""))
    try:
        with open(path, "w", newline="\n", encoding="utf-8") as out:
            out.write(header + "\n")
            chunk: list[str] = []
            for k, (time, name, values) in enumerate(zip(times, names, pose, strict=True)):
                line = f"{time!r},{name},{','.join(map(fmt, values))}"
                if flags is not None:
                    line += f",{flags[k]}"
                if types is not None:
                    line += f",{types[k]}"
                chunk.append(line)
                if len(chunk) >= 10000:
                    out.write("\n".join(chunk) + "\n")
                    chunk.clear()
            if chunk:
                out.write("\n".join(chunk) + "\n")
    except OSError as exc:
        raise RecordingError(f"cannot write file: {exc.strerror or exc}", source=target) from None
    logger.info("%s: wrote %d rows of %d bodies", target, len(times), len(bodies))


__all__ = ["read_csv_log", "write_csv_log", "REQUIRED_COLUMNS", "GRASPED_COLUMN", "GRASP_TYPE_COLUMN"]
