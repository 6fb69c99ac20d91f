"""An action segment: the samples of one object between grasp and release."""

from __future__ import annotations

from dataclasses import dataclass

from knowledge.trajectories.trajectory import Trajectory


@dataclass(frozen=True)
class Segment:
    """One observed manipulation action (grasp .. release) of one object.

    Attributes
    ----------
    object : str
        Name of the manipulated body.
    body : Trajectory
        The body's whole trajectory in the recording (shape (T,)); the action is
        ``body[start:stop]``. Kept so that extractors can look at the rest poses
        before and after the action.
    start, stop : int
        Sample indices into ``body``: the action is samples ``start .. stop - 1``.
    method : str
        How the segment was found: ``"grasped"`` (the log's grasp flag),
        ``"hands"`` (a tracked hand), ``"motion"`` (the object's own motion) or
        ``"whole"`` (the recording is one action).
    hand : str or None
        Name of the tracked hand that held the object, when known.
    grasp : str or None
        Grasp type named by the recording for this action, when it names one.
    """

    object: str
    body: Trajectory
    start: int
    stop: int
    method: str = "whole"
    hand: str | None = None
    grasp: str | None = None

    def __post_init__(self):
        if not (0 <= self.start < self.stop <= len(self.body)):
            raise ValueError(
                f"{self.object}: segment [{self.start}, {self.stop}) outside 0..{len(self.body)}"
            )

    @property
    def trajectory(self) -> Trajectory:
        """The action's samples, shape (stop - start,)."""
        return self.body.slice(self.start, self.stop)

    @property
    def t_start(self) -> float:
        """Time of the grasp, seconds."""
        return float(self.body.t[self.start])

    @property
    def t_end(self) -> float:
        """Time of the release, seconds."""
        return float(self.body.t[self.stop - 1])

    @property
    def before(self) -> Trajectory | None:
        """Samples before the grasp (the object at rest), or ``None`` if there are none."""
        return self.body.slice(0, self.start) if self.start > 0 else None

    @property
    def after(self) -> Trajectory | None:
        """Samples after the release, or ``None`` if there are none."""
        return self.body.slice(self.stop, len(self.body)) if self.stop < len(self.body) else None

    @classmethod
    def whole(cls, name: str, trajectory: Trajectory) -> Segment:
        """The whole trajectory as one action (a pre-cut sequence)."""
        return cls(name, trajectory, 0, len(trajectory), "whole")
