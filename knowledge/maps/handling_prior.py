"""A-priori handling knowledge of one object class in one state.

The Atlas (paper Section I and II-A, ref. [1]) knows, before anything is
observed, how an object of a class is usually handled. :class:`HandlingPrior`
is the part of that knowledge the learning core needs: the Working Memory seeds
a newly registered object's Object Container with it, weighted as ``weight``
pseudo-observations, so the first queries are answered from the Atlas and real
observations take over as they accumulate (see
:meth:`knowledge.maps.object_container.ObjectContainer.set_prior`).

The class lives in :mod:`knowledge` (not in :mod:`atlas`) because the core
consumes it; the Atlas builds it from its YAML classes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from knowledge.errors import ConfigurationError
from knowledge.records.action import MODES


@dataclass(frozen=True)
class HandlingPrior:
    """Handling priors of an object class in one state.

    Attributes
    ----------
    class_name : str
        Atlas class, e.g. ``"cup"``.
    state : str
        Physical state, e.g. ``"filled"``.
    max_acceleration : float
        Largest acceleration the object should see, m/s^2.
    allow_rotation : bool
        Whether the object may be tilted against gravity.
    mode : {"lift", "push"}
        How the object is usually moved.
    grasp : str or None
        Preferred grasp type (a GRASP-taxonomy name, Feix et al.).
    approach_vector : tuple of 3 floats or None
        Unit approach direction of the preferred grasp, object frame.
    weight : float
        Pseudo-observations the prior counts for (>= 0; 0 = no prior influence
        once one action is observed).
    alternatives : tuple of HandlingPrior
        The class's other states (each without alternatives of its own): what
        a state change can lead to (:mod:`knowledge.surprise`). Empty when
        the class has one state or the prior is not from the Atlas.
    """

    class_name: str
    state: str
    max_acceleration: float
    allow_rotation: bool
    mode: str = "lift"
    grasp: str | None = None
    approach_vector: tuple[float, float, float] | None = None
    weight: float = 3.0
    alternatives: tuple[HandlingPrior, ...] = ()

    def __post_init__(self):
        where = f"handling prior of class {self.class_name!r}, state {self.state!r}"
        a = self.max_acceleration
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) or a <= 0:
            raise ConfigurationError(f"{where}: max_acceleration must be a number > 0 m/s^2, got {a!r}")
        if not isinstance(self.allow_rotation, bool):
            raise ConfigurationError(f"{where}: allow_rotation must be true or false, "
                                     f"got {self.allow_rotation!r}")
        if self.mode not in MODES:
            raise ConfigurationError(f"{where}: mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        w = self.weight
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
            raise ConfigurationError(f"{where}: weight must be a number >= 0, got {w!r}")
        if self.approach_vector is not None:
            v = tuple(float(x) for x in self.approach_vector)
            n = math.sqrt(sum(x * x for x in v))
            if len(v) != 3 or not math.isfinite(n) or n == 0:
                raise ConfigurationError(f"{where}: approach_vector must be a non-zero 3-vector, "
                                         f"got {self.approach_vector!r}")
            object.__setattr__(self, "approach_vector", tuple(x / n for x in v))
        object.__setattr__(self, "max_acceleration", float(a))
        object.__setattr__(self, "weight", float(w))
        alternatives = tuple(self.alternatives)
        for alt in alternatives:
            if not isinstance(alt, HandlingPrior) or alt.class_name != self.class_name \
                    or alt.alternatives:
                raise ConfigurationError(f"{where}: alternatives must be priors of other states of "
                                         f"class {self.class_name!r} without alternatives, got {alt!r}")
        object.__setattr__(self, "alternatives", alternatives)

    def states(self) -> dict[str, HandlingPrior]:
        """This state and its alternatives by state name (each without alternatives)."""
        out = {self.state: replace(self, alternatives=())}
        out.update((a.state, a) for a in self.alternatives if a.state not in out)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields."""
        return {
            "class": self.class_name, "state": self.state,
            "max_acceleration": self.max_acceleration, "allow_rotation": self.allow_rotation,
            "mode": self.mode, "grasp": self.grasp,
            "approach_vector": None if self.approach_vector is None else list(self.approach_vector),
            "weight": self.weight,
            "alternatives": [a.to_dict() for a in self.alternatives],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HandlingPrior:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ConfigurationError
            A missing or malformed field.
        """
        try:
            av = d.get("approach_vector")
            return cls(class_name=str(d["class"]), state=str(d["state"]),
                       max_acceleration=d["max_acceleration"], allow_rotation=d["allow_rotation"],
                       mode=d.get("mode", "lift"), grasp=d.get("grasp"),
                       approach_vector=None if av is None else tuple(av),
                       weight=d.get("weight", 3.0),
                       alternatives=tuple(cls.from_dict(a) for a in d.get("alternatives") or ()))
        except KeyError as exc:
            raise ConfigurationError(f"handling prior record: missing field {exc.args[0]!r}") from None
