"""What a surprise is and what it opens: the records of surprise events and hypotheses.

A **surprise event** (paper Sections I and II: "they signal the right moment to
update the stored information") is one property of one action whose observed
value was improbable under what the scene's knowledge predicted for it right
before the action was learned. Its ``score`` is the surprisal of the observed
value in bits, ``-log2 P(observed)`` under the posterior predictive (for a
continuous value, of the tail beyond it).

A **hypothesis** is what a surprise suggests: that the object's state
(``state_change``, named from the Atlas where one of the class's states
explains the observation), its function (``function_change``: a new usual
target) or simply its handling (``handling_change``) changed. Later actions of
the object confirm or refute it (:mod:`knowledge.surprise.hypotheses`).

Both records are plain data and serialise to the JSON fields of one action
line (``docs/json.md``): ``surprises`` and ``hypotheses``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

#: Kinds of surprise event, one per predicted property of an action.
SURPRISE_KINDS = ("unknown_area", "unexpected_target", "mode_change", "path_change",
                  "rotation_change", "acceleration_change")
#: Kinds of hypothesis.
HYPOTHESIS_KINDS = ("state_change", "function_change", "handling_change")
#: Life cycle of a hypothesis: opened by a surprise, then confirmed or refuted.
HYPOTHESIS_STATUSES = ("open", "confirmed", "refuted")

#: The action property each surprise kind is about (``unknown_area`` and
#: ``unexpected_target`` are both about where the object went).
PROPERTY_OF_KIND = {"unknown_area": "target", "unexpected_target": "target",
                    "mode_change": "mode", "path_change": "path",
                    "rotation_change": "rotation", "acceleration_change": "acceleration"}


@dataclass(frozen=True)
class SurpriseEvent:
    """One improbable property of one action.

    Attributes
    ----------
    kind : str
        One of :data:`SURPRISE_KINDS`.
    object : str
        The object the action moved.
    score : float
        Surprisal of the observed value, bits (``-log2`` of its predictive
        probability; for ``acceleration_change`` of the upper or lower tail).
    expected : dict
        The predictive distribution, e.g. ``{"true": 0.03, "false": 0.97}``;
        for ``acceleration_change`` its quantiles in m/s^2 (``p05``,
        ``median``, ``p95``) and the class probabilities (``classes``).
    observed : Any
        The observed value (an area id or ``None`` for a place in no known
        area, ``"push"``, ``True``, m/s^2).
    hypothesis : str or None
        Id of the hypothesis this surprise opened or supports.
    """

    kind: str
    object: str
    score: float
    expected: dict[str, Any]
    observed: Any
    hypothesis: str | None = None

    def to_json_dict(self) -> dict[str, Any]:
        """The contract's fields: ``kind``, ``score``, ``expected``, ``observed``, ``hypothesis``."""
        return {"kind": self.kind, "score": round(float(self.score), 3),
                "expected": self.expected, "observed": self.observed,
                "hypothesis": self.hypothesis}

    @classmethod
    def from_json_dict(cls, d: dict[str, Any], object: str) -> SurpriseEvent:
        """Inverse of :meth:`to_json_dict` (the object is not among the contract's fields)."""
        return cls(kind=str(d["kind"]), object=object, score=float(d["score"]),
                   expected=dict(d.get("expected") or {}), observed=d.get("observed"),
                   hypothesis=d.get("hypothesis"))


@dataclass(frozen=True)
class Hypothesis:
    """That an object's state, function or handling changed.

    Attributes
    ----------
    id : str
        Scene-unique id, ``"H1"``, ``"H2"``, ...
    object : str
    kind : str
        One of :data:`HYPOTHESIS_KINDS`.
    property : str
        The action property that changed (:data:`PROPERTY_OF_KIND` values).
    from_ : str
        What the object was: the Atlas state, the usual target area, or the
        property's old value (``"false"``, ``"lift"``, ``"class 1"``).
    to : str
        What it is now, in the same terms.
    observed : Any
        The value that supports the hypothesis (``True``, ``"push"``, an area
        id, a class ``"fast"`` for acceleration).
    status : str
        One of :data:`HYPOTHESIS_STATUSES`.
    support : int
        Actions of the object that supported it (the opening one included).
    against : int
        Actions of the object that contradicted it.
    seen : int
        Actions of the object judged since it was opened (the opening one
        included; not the moves within a new place).
    opened_revision, revision : int or None
        The revision of the action that opened it, and of its last status
        change (``None`` until a store numbers them).
    """

    id: str
    object: str
    kind: str
    property: str
    from_: str
    to: str
    observed: Any
    status: str = "open"
    support: int = 1
    against: int = 0
    seen: int = 1
    opened_revision: int | None = None
    revision: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def with_revision(self, revision: int | None) -> Hypothesis:
        """A copy whose last status change is at ``revision`` (and opened there, if open)."""
        opened = self.opened_revision
        if opened is None and self.status == "open":
            opened = revision
        return replace(self, revision=revision, opened_revision=opened)

    def to_json_dict(self) -> dict[str, Any]:
        """The contract's fields: ``id``, ``object``, ``kind``, ``from``, ``to``, ``status``, ``revision``.

        Also ``property``, ``support``, ``against``.
        """
        return {"id": self.id, "object": self.object, "kind": self.kind, "from": self.from_,
                "to": self.to, "status": self.status, "revision": self.revision,
                "property": self.property, "support": self.support, "against": self.against}

    def to_dict(self) -> dict[str, Any]:
        """Everything :meth:`from_dict` needs (JSON-safe)."""
        return {**self.to_json_dict(), "observed": self.observed, "seen": self.seen,
                "opened_revision": self.opened_revision, "extra": dict(self.extra)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Hypothesis:
        """Inverse of :meth:`to_dict`."""
        return cls(id=str(d["id"]), object=str(d["object"]), kind=str(d["kind"]),
                   property=str(d["property"]), from_=str(d["from"]), to=str(d["to"]),
                   observed=d.get("observed"), status=str(d["status"]),
                   support=int(d.get("support", 1)), against=int(d.get("against", 0)),
                   seen=int(d.get("seen", 1)), opened_revision=d.get("opened_revision"),
                   revision=d.get("revision"), extra=dict(d.get("extra") or {}))
