"""Observation logs in the CSV long format: one row per object per sample.

The format (``shared/interfaces.md``, "Observation log, CSV")::

    t,object,x,y,z,qx,qy,qz,qw[,grasped][,grasp]

* ``t`` seconds on the recording's own clock; ``x, y, z`` metres in the world
  frame; ``qx, qy, qz, qw`` the body-to-world orientation, scalar last;
* ``object`` the tracked body's name (no comma); objects are interleaved and a
  missing sample is simply an absent row;
* ``grasped`` (optional) ``0``/``1``, 1 while a hand holds the object;
* ``grasp`` (optional, this project's extension) the grasp type while the object
  is held (e.g. ``handle``), empty where none is known.

Column order is free, names are case-insensitive, extra columns are ignored and
lines starting with ``#`` are comments. Line numbers in messages are 1-based
physical lines of the file (header and comments included).
"""

from __future__ import annotations

import csv
import logging
from array import array
from collections.abc import Iterable, Iterator
from operator import itemgetter
from os import PathLike

import numpy as np

from knowledge.errors import RecordingError, TrajectoryError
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


def _uncommented(lines: Iterable[str]) -> Iterator[str]:
    """Yield the lines of a file with comment lines blanked.

    Blanking (rather than dropping) keeps ``csv.reader.line_num`` equal to the
    physical line number.
    """
    for line in lines:
        if line.lstrip().startswith("#"):
            yield "\n"
        else:
            yield line


def _describe_number_error(row: list[str], columns: dict[str, int]) -> str:
    """Say which numeric field of ``row`` is empty or not a number."""
    for name in NUMERIC_COLUMNS:
        text = row[columns[name]]
        if not text.strip():
            return f"empty value in column {name!r}; expected a number"
        try:
            float(text)
        except ValueError:
            return f"value {text!r} in column {name!r} is not a number"
    return "unreadable number"  # pragma: no cover - only reached if float() is inconsistent


def read_csv_log(path: str | PathLike[str], *, strict: bool = False) -> Recording:
    """Read an observation log in the CSV long format.

    Parameters
    ----------
    path : str or path-like
        The ``.csv`` file (UTF-8, optional BOM).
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
        The file is missing or unreadable, empty, header-only, lacks a required
        column, has no valid row, or (``strict``) has any bad row.

    Notes
    -----
    A row is skipped, with a :class:`RecordingIssue` naming its line, when it
    has the wrong number of fields, an empty or non-numeric or non-finite
    value, an empty object name, a ``grasped`` value other than 0/1, a zero
    quaternion or one whose norm is more than
    :data:`knowledge.trajectories.trajectory.QUATERNION_NORM_TOLERANCE` from 1, or a time
    not strictly after the previous valid sample of the same object. A body
    left with a single valid sample is dropped (a trajectory needs two).
    Blank lines and ``#`` comment lines are skipped silently.
    """
    source = str(path)
    try:
        handle = open(path, newline="", encoding="utf-8-sig")  # noqa: SIM115 - closed below
    except FileNotFoundError:
        raise RecordingError("no such file", source=source) from None
    except OSError as exc:
        raise RecordingError(f"cannot open file: {exc.strerror or exc}", source=source) from None

    issues: list[tuple[int, str]] = []
    codes: dict[str, int] = {}
    values = array("d")
    body_codes = array("q")
    line_numbers = array("q")
    grasp = array("b")
    grasp_types: list[str] = []
    with handle:
        reader = csv.reader(_uncommented(handle))
        try:
            header, header_line = _read_header(reader, source)
            columns = _column_indices(header, header_line, source)
            has_grasp = GRASPED_COLUMN in columns
            get_numbers = itemgetter(*(columns[c] for c in NUMERIC_COLUMNS))
            object_index = columns["object"]
            grasp_index = columns.get(GRASPED_COLUMN, -1)
            type_index = columns.get(GRASP_TYPE_COLUMN, -1)
            needed = max(columns.values()) + 1
            n_fields = len(header)
            n_rows = 0
            for row in reader:
                if len(row) < needed or len(row) > n_fields:
                    if not row or (len(row) == 1 and not row[0].strip()):
                        continue  # blank or comment line
                    n_rows += 1
                    issues.append((reader.line_num,
                                   f"expected {n_fields} comma-separated fields as in the header, "
                                   f"got {len(row)}"))
                    continue
                n_rows += 1
                try:
                    numbers = tuple(map(float, get_numbers(row)))
                except ValueError:
                    issues.append((reader.line_num, _describe_number_error(row, columns)))
                    continue
                name = row[object_index].strip()
                if not name:
                    issues.append((reader.line_num, "empty value in column 'object'; "
                                                    "expected the tracked body's name"))
                    continue
                if has_grasp:
                    flag = _GRASP_VALUES.get(row[grasp_index].strip().lower())
                    if flag is None:
                        issues.append((reader.line_num,
                                       f"value {row[grasp_index]!r} in column 'grasped'; "
                                       "expected 0 or 1"))
                        continue
                    grasp.append(flag)
                if type_index >= 0:
                    grasp_types.append(row[type_index].strip())
                code = codes.get(name)
                if code is None:
                    code = codes[name] = len(codes)
                values.extend(numbers)
                body_codes.append(code)
                line_numbers.append(reader.line_num)
        except csv.Error as exc:
            raise RecordingError(f"malformed CSV: {exc}", source=source,
                                 line=reader.line_num) from None
        except UnicodeDecodeError as exc:
            raise RecordingError(f"not UTF-8 text: {exc.reason} at byte {exc.start}",
                                 source=source, line=reader.line_num + 1) from None

    if n_rows == 0:
        raise RecordingError(f"no data rows after the header (line {header_line}); expected "
                             f"one row per object per sample: {_HEADER_TEXT}", source=source)

    data = np.frombuffer(values, dtype=float).reshape(-1, len(NUMERIC_COLUMNS))
    code_arr = np.frombuffer(body_codes, dtype=np.int64)
    lines = np.frombuffer(line_numbers, dtype=np.int64)
    grasped = np.frombuffer(grasp, dtype=np.int8).astype(bool) if has_grasp else None
    types = np.array(grasp_types, dtype=str) if type_index >= 0 else None

    keep = _check_values(data, lines, issues)
    keep &= _check_time_order(data[:, 0], code_arr, keep, lines, codes, issues)

    names = list(codes)
    bodies: dict[str, TrackedBody] = {}
    for code, name in enumerate(names):
        rows = np.flatnonzero(keep & (code_arr == code))
        if len(rows) == 0:
            continue
        if len(rows) == 1:
            issues.append((int(lines[rows[0]]),
                           f"object {name!r} has only this one valid sample; a trajectory needs "
                           "at least 2, so the object is dropped"))
            continue
        try:
            trajectory = Trajectory(data[rows, 0], data[rows, 1:4], data[rows, 4:8], name=name)
        except TrajectoryError as exc:  # pragma: no cover - rows were checked above
            raise RecordingError(str(exc), source=source) from None
        bodies[name] = TrackedBody(name, trajectory,
                                   None if grasped is None else grasped[rows].copy(),
                                   None if types is None else types[rows])

    issues.sort(key=lambda item: item[0])
    if strict and issues:
        line, reason = issues[0]
        more = f" ({len(issues) - 1} more bad rows)" if len(issues) > 1 else ""
        raise RecordingError(f"{reason}{more}", source=source, line=line)
    if not bodies:
        first = f"; first problem: line {issues[0][0]}: {issues[0][1]}" if issues else ""
        raise RecordingError(f"no valid rows: {n_rows} data rows read, none usable{first}",
                             source=source)
    if issues:
        logger.warning("%s: skipped %d bad rows (first at line %d: %s)", source, len(issues),
                       issues[0][0], issues[0][1])
    return Recording(source=source, bodies=bodies,
                     issues=[RecordingIssue(source, line, reason) for line, reason in issues])


def _read_header(reader, source: str) -> tuple[list[str], int]:
    """The first non-blank, non-comment row and its line number."""
    for row in reader:
        if row and any(cell.strip() for cell in row):
            return row, reader.line_num
    raise RecordingError(f"empty file; expected a header line {_HEADER_TEXT}", source=source)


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


def _check_values(data: np.ndarray, lines: np.ndarray, issues: list[tuple[int, str]]) -> np.ndarray:
    """Flag rows with non-finite values or unusable quaternions.

    Parameters
    ----------
    data : ndarray, shape (N, 8)
        ``t, x, y, z, qx, qy, qz, qw`` per row.
    lines : ndarray of int, shape (N,)
        File line of each row.
    issues : list of (int, str)
        Appended to.

    Returns
    -------
    ndarray of bool, shape (N,)
        True for rows that passed.
    """
    finite = np.isfinite(data)
    keep = finite.all(axis=1)
    for row in np.flatnonzero(~keep):
        col = int(np.argmin(finite[row]))
        issues.append((int(lines[row]), f"non-finite value {float(data[row, col])!r} in column "
                                        f"{NUMERIC_COLUMNS[col]!r}; expected a finite number"))
    with np.errstate(invalid="ignore"):
        norm = np.linalg.norm(data[:, 4:8], axis=1)
    zero = keep & (norm == 0)
    off = keep & ~zero & (np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE)
    for row in np.flatnonzero(zero):
        issues.append((int(lines[row]), "zero quaternion (qx, qy, qz, qw all 0); "
                                        "expected a unit quaternion"))
    for row in np.flatnonzero(off):
        issues.append((int(lines[row]),
                       f"quaternion norm {norm[row]:.6g}; expected a unit quaternion (norm within "
                       f"{QUATERNION_NORM_TOLERANCE} of 1)"))
    return keep & ~zero & ~off


def _check_time_order(t: np.ndarray, codes: np.ndarray, keep: np.ndarray, lines: np.ndarray,
                      names: dict[str, int], issues: list[tuple[int, str]]) -> np.ndarray:
    """Flag rows whose time is not after the previous valid sample of the same body.

    A row is rejected when its ``t`` is at most the largest ``t`` of the body's
    earlier valid rows (rejected rows never raise that maximum, so it equals
    the time of the last kept sample).

    Returns
    -------
    ndarray of bool, shape (N,)
        True for rows in time order (and for rows already rejected).
    """
    ok = np.ones(len(t), dtype=bool)
    by_name = list(names)
    valid = np.flatnonzero(keep)
    order = valid[np.argsort(codes[valid], kind="stable")]
    bounds = np.flatnonzero(np.diff(codes[order])) + 1
    for group in np.split(order, bounds):
        if len(group) < 2:
            continue
        tg = t[group]
        before = np.maximum.accumulate(tg)[:-1]
        bad = np.flatnonzero(tg[1:] <= before) + 1
        for i in bad:
            row = group[i]
            issues.append((int(lines[row]),
                           f"time t={tg[i]!r} of object {by_name[codes[row]]!r} does not "
                           f"increase (previous valid sample at t={before[i - 1]!r}); "
                           "expected strictly increasing times per object"))
        ok[group[bad]] = False
    return ok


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
