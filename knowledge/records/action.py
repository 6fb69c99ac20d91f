"""The abstract properties of one observed action (one line of ``knowledge analyze``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from knowledge.formatting import plain

MODES = ("lift", "push")
PATHS = ("constrained", "arbitrary")


@dataclass
class ActionRecord:
    """What was learned from one action, in the contract's field names.

    Attributes
    ----------
    object : str
        Tracked body name.
    class_name : str or None
        Atlas class (``"class"`` in JSON).
    t_start, t_end : float
        Grasp and release time, seconds (recording clock).
    start_area, end_area : str or None
        Location Area ids (``"LA1"``); ``None`` for a place that is no known area.
    mode : {"lift", "push"}
    path : {"constrained", "arbitrary"}
    rotation : bool
        Whether the object was tilted relative to gravity during the action.
    max_acceleration : float
        Maximal acceleration magnitude, m/s^2.
    acceleration_class : int or None
        1-based acceleration class (1 = gentlest).
    pickup_speed : float
        Maximal speed during the pick-up phase, m/s.
    grasp : str or None
        Grasp type, when the scene or the recording says.
    start_position, end_position : tuple of 3 floats
        Where the action started and ended, metres, world frame.
    surprises : list of dict
        The surprise events this action raised (``SurpriseEvent.to_json_dict``),
        empty for a command that does not learn (``analyze`` prints them too:
        it learns in process).
    hypotheses : list of dict
        Each hypothesis whose status changed at this action (``Hypothesis.to_json_dict``).
    revision : int or None
    """

    object: str
    class_name: str | None
    t_start: float
    t_end: float
    mode: str
    path: str
    rotation: bool
    max_acceleration: float
    pickup_speed: float
    start_position: tuple[float, float, float]
    end_position: tuple[float, float, float]
    start_area: str | None = None
    end_area: str | None = None
    acceleration_class: int | None = None
    grasp: str | None = None
    surprises: list[dict[str, Any]] = field(default_factory=list)
    hypotheses: list[dict[str, Any]] = field(default_factory=list)
    revision: int | None = None

    def describe(self) -> str:
        """``action on 'cup-7' at t=12.34 s``: how messages name the action."""
        return f"action on {self.object!r} at t={plain(self.t_start)} s"

    def to_json_dict(self) -> dict[str, Any]:
        """The contract's JSON fields (``interfaces.md``, "One action") plus positions."""
        return {
            "object": self.object,
            "class": self.class_name,
            "t_start": round(float(self.t_start), 6),
            "t_end": round(float(self.t_end), 6),
            "start_area": self.start_area,
            "end_area": self.end_area,
            "mode": self.mode,
            "path": self.path,
            "rotation": bool(self.rotation),
            "max_acceleration": round(float(self.max_acceleration), 6),
            "acceleration_class": self.acceleration_class,
            "pickup_speed": round(float(self.pickup_speed), 6),
            "grasp": self.grasp,
            "start_position": [round(float(v), 6) for v in self.start_position],
            "end_position": [round(float(v), 6) for v in self.end_position],
            "surprises": list(self.surprises),
            "hypotheses": list(self.hypotheses),
            "revision": self.revision,
        }
