"""A recording: the tracked bodies of one observation log, plus what was skipped.

Readers in ``integration.readers`` produce :class:`Recording` objects from CSV
logs and ROS bags; everything downstream works on them and never on files.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from knowledge.trajectories.trajectory import Trajectory


@dataclass(frozen=True)
class RecordingIssue:
    """One input record that was skipped while reading.

    Attributes
    ----------
    source : str
        File, or bag file plus topic.
    line : int or None
        1-based CSV line (``None`` for bag messages).
    reason : str
        What was wrong with it.
    """

    source: str
    line: int | None
    reason: str

    def __str__(self) -> str:
        where = self.source if self.line is None else f"{self.source}, line {self.line}"
        return f"{where}: {self.reason}"


@dataclass(frozen=True)
class TrackedBody:
    """The samples of one named rigid body.

    Attributes
    ----------
    name : str
        Object (or hand) name as tracked.
    trajectory : Trajectory
        Its poses, shape (T,).
    grasped : ndarray of bool, shape (T,), or None
        ``True`` while a hand holds the body; ``None`` when the recording does
        not say.
    grasp_type : ndarray of str, shape (T,), or None
        The grasp type the recording names per sample (``""`` where it names
        none), e.g. ``"handle"``; ``None`` when the recording has no such field.
    """

    name: str
    trajectory: Trajectory
    grasped: np.ndarray | None = None
    grasp_type: np.ndarray | None = None

    def __post_init__(self):
        for name, dtype in (("grasped", bool), ("grasp_type", str)):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=dtype)
            if arr.shape != (len(self.trajectory),):
                raise ValueError(
                    f"{self.name}: {name} must have shape ({len(self.trajectory)},), got {arr.shape}"
                )
            object.__setattr__(self, name, arr)

    def grasp_during(self, start: int, stop: int) -> str | None:
        """The grasp type the recording names most often in samples ``start .. stop - 1``.

        ``None`` when the recording names none there.
        """
        if self.grasp_type is None:
            return None
        named = self.grasp_type[start:stop]
        named = named[named != ""]
        if named.size == 0:
            return None
        values, counts = np.unique(named, return_counts=True)
        return str(values[int(np.argmax(counts))])


@dataclass
class Recording:
    """All bodies of one recording.

    Attributes
    ----------
    source : str
        Where it came from (a path, or a label for generated data).
    bodies : dict of str to TrackedBody
        In the order they first appear.
    issues : list of RecordingIssue
        Records skipped while reading (empty for clean input).
    """

    source: str
    bodies: dict[str, TrackedBody] = field(default_factory=dict)
    issues: list[RecordingIssue] = field(default_factory=list)

    @property
    def t_start(self) -> float:
        """Earliest sample time over all bodies, seconds."""
        return min(float(b.trajectory.t[0]) for b in self.bodies.values())

    @property
    def t_end(self) -> float:
        """Latest sample time over all bodies, seconds."""
        return max(float(b.trajectory.t[-1]) for b in self.bodies.values())
