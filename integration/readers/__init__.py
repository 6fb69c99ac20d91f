"""Readers that turn observation files into :class:`knowledge.trajectories.recording.Recording` objects.

* :func:`read_csv_log` / :func:`write_csv_log` - the CSV long format;
* :func:`read_rosbag` - ROS 1 ``.bag``, ROS 2 bag folders, ``.db3`` and ``.mcap``;
* :func:`read_recording` - either, chosen by suffix (or folder).
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path

from integration.readers.csv_log import read_csv_log, write_csv_log
from integration.readers.rosbag import BAG_SUFFIXES, read_rosbag
from knowledge.errors import RecordingError
from knowledge.trajectories.recording import Recording

#: File suffixes read as CSV logs.
CSV_SUFFIXES = (".csv",)


def read_recording(path: str | PathLike[str], *, strict: bool = False) -> Recording:
    """Read a recording, choosing the reader by its suffix.

    Parameters
    ----------
    path : str or path-like
        ``.csv`` (CSV long format); ``.bag``, ``.db3``, ``.mcap`` or a folder
        holding ``metadata.yaml`` (ROS bag). Suffixes are case-insensitive.
    strict : bool
        Fail on the first bad row / sample instead of skipping it.

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        The path does not exist, its format is unknown, or the reader fails.
    """
    source = str(path)
    p = Path(path)
    if not p.exists():
        raise RecordingError("no such file or directory", source=source)
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return read_rosbag(path, strict=strict)
        raise RecordingError("unknown recording format: a directory without metadata.yaml "
                             "(expected a ROS 2 bag folder)", source=source)
    suffix = p.suffix.lower()
    if suffix in CSV_SUFFIXES:
        return read_csv_log(path, strict=strict)
    if suffix in BAG_SUFFIXES:
        return read_rosbag(path, strict=strict)
    raise RecordingError(
        f"unknown recording format {p.suffix or '(no suffix)'!r}; expected "
        f"{', '.join(CSV_SUFFIXES + BAG_SUFFIXES)} or a ROS 2 bag folder", source=source)


__all__ = ["read_recording", "read_csv_log", "write_csv_log", "read_rosbag",
           "CSV_SUFFIXES", "BAG_SUFFIXES"]
