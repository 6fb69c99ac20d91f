"""Learned surprises scored against the ground truth of :mod:`~integration.demonstrations.changes`.

The measures ``bench/bench_surprise.py`` reports (one definition, so a figure
in a report is the figure a test asserts). Learned actions are the contract's
action lines (``ActionRecord.to_json_dict()``, ``knowledge analyze --json``):
dicts with ``object``, ``t_start``, ``t_end`` (s, the recording's clock),
``surprises`` and ``hypotheses``, in learning order.

* **Which true action** a learned action is: the true action of its object it
  overlaps most (none: a spurious action); indices count the object's true
  actions from 0.
* **False surprises**: surprise events of every object after its first
  ``warm_up`` learned actions, away from the change (for the changed object,
  before its first changed action), per 100 such actions; also the
  hypotheses confirmed there.
* **Detection** of a change: the first surprise of the expected kind at the
  changed object at or after its first changed action, and how many of its
  actions later (``unknown_area`` counts only at the changed action itself).
* **Confirmation**: the action at which the hypothesis of that surprise is
  confirmed, in actions of the object after the first changed one.
* **Right hypothesis**: the confirmed hypothesis (that one, else the first one
  of the object confirmed after the change) is about the changed property
  and, where one of the class's Atlas states explains the change
  (:func:`explaining_states`), is the state change from a state that does not
  explain it to one that does.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from integration.demonstrations.changes import EXPECTED_SURPRISE, ChangeTruth
from integration.demonstrations.continuous import GroundTruthAction
from integration.demonstrations.scoring import _overlap

__all__ = ["CHANGED_PROPERTY", "Detection", "FalseSurprises", "StateLike", "WARM_UP", "explaining_states",
           "false_surprises", "score_change", "true_indices"]

#: Learned actions per object that are not judged for false surprises.
WARM_UP = 10
#: The action property each change changes (``Hypothesis.property``).
CHANGED_PROPERTY = {"tilted": "rotation", "new_place": "target", "pushed": "mode", "faster": "acceleration"}
#: ``faster``: a state explains it when its acceleration limit is at least this
#: many times the class's gentlest state's.
FASTER_STATE_RATIO = 2.0


class StateLike(Protocol):
    """What :func:`explaining_states` reads of an Atlas state (a ``HandlingPrior``)."""

    state: str
    max_acceleration: float
    allow_rotation: bool
    mode: str


def explaining_states(kind: str, states: Sequence[StateLike]) -> tuple[str, ...]:
    """The states of an object's class that explain a change, where some other state does not.

    Parameters
    ----------
    kind : str
        A change kind (:data:`~integration.demonstrations.changes.CHANGE_KINDS`).
    states : sequence of StateLike
        The class's states (the registration prior and its ``alternatives``).

    Returns
    -------
    tuple of str
        ``tilted``: the states that allow rotation, when one forbids it;
        ``pushed``: the states whose mode is ``push``, when one lifts;
        ``faster``: the states whose acceleration limit is at least
        :data:`FASTER_STATE_RATIO` times the gentlest state's; ``new_place``:
        none (a new target is no state). Empty when no state explains it.
    """
    if kind == "tilted":
        yes = [s.state for s in states if s.allow_rotation]
        explained = len(yes) < len(states)
    elif kind == "pushed":
        yes = [s.state for s in states if s.mode == "push"]
        explained = len(yes) < len(states)
    elif kind == "faster":
        lowest = min((s.max_acceleration for s in states), default=0.0)
        yes = [s.state for s in states if s.max_acceleration >= FASTER_STATE_RATIO * lowest]
        explained = True
    else:
        yes, explained = [], False
    return tuple(yes) if explained and yes else ()


def true_indices(records: Sequence[Mapping[str, Any]],
                 actions: Sequence[GroundTruthAction]) -> list[int | None]:
    """Per learned action, the index of the true action of its object it overlaps most.

    Parameters
    ----------
    records : sequence of dict
        Learned actions (``object``, ``t_start``, ``t_end``).
    actions : sequence of GroundTruthAction
        The log's true actions.

    Returns
    -------
    list of int or None
        Indices among the object's true actions in time order; ``None`` where
        no true action of the object overlaps.
    """
    mine: dict[str, list[GroundTruthAction]] = {}
    for a in sorted(actions, key=lambda a: a.t_start):
        mine.setdefault(a.object, []).append(a)
    out: list[int | None] = []
    for r in records:
        best, most = None, 0.0
        for i, a in enumerate(mine.get(r["object"], [])):
            ov = _overlap(r["t_start"], r["t_end"], a.t_start, a.t_end)
            if ov > most:
                best, most = i, ov
        out.append(best)
    return out


def _after_change(record: Mapping[str, Any], index: int | None, truth: ChangeTruth | None) -> bool:
    """Whether a learned action is the changed object's, at or after the first changed action."""
    if truth is None or record["object"] != truth.object:
        return False
    if index is not None:
        return index >= truth.index
    return record["t_end"] > truth.t_start


@dataclass(frozen=True)
class FalseSurprises:
    """Surprises and confirmed hypotheses away from any change.

    Attributes
    ----------
    n_actions : int
        Learned actions judged (after each object's warm-up, away from the change).
    n_surprises : int
        Surprise events at them.
    n_confirmed : int
        Hypotheses confirmed at them.
    by_kind, by_object : Counter
        Surprise events per kind and per object.
    events : tuple of (str, float, str, float)
        ``(object, t_start, kind, score)`` of each event.
    """

    n_actions: int = 0
    n_surprises: int = 0
    n_confirmed: int = 0
    by_kind: Counter = field(default_factory=Counter)
    by_object: Counter = field(default_factory=Counter)
    events: tuple[tuple[str, float, str, float], ...] = ()

    @property
    def per_100(self) -> float:
        """Surprise events per 100 judged actions (nan without any)."""
        return 100.0 * self.n_surprises / self.n_actions if self.n_actions else float("nan")

    @property
    def confirmed_per_100(self) -> float:
        """Confirmed hypotheses per 100 judged actions (nan without any)."""
        return 100.0 * self.n_confirmed / self.n_actions if self.n_actions else float("nan")

    def __add__(self, other: FalseSurprises) -> FalseSurprises:
        return FalseSurprises(self.n_actions + other.n_actions, self.n_surprises + other.n_surprises,
                              self.n_confirmed + other.n_confirmed, self.by_kind + other.by_kind,
                              self.by_object + other.by_object, self.events + other.events)


def false_surprises(records: Sequence[Mapping[str, Any]], actions: Sequence[GroundTruthAction],
                    truth: ChangeTruth | None = None, warm_up: int = WARM_UP) -> FalseSurprises:
    """Count the surprises of a stream away from its change (see the module docstring).

    Parameters
    ----------
    records : sequence of dict
        Learned actions in learning order.
    actions : sequence of GroundTruthAction
    truth : ChangeTruth, optional
        The stream's change; ``None``: a stream without one.
    warm_up : int
        Each object's first learned actions not judged.

    Returns
    -------
    FalseSurprises
    """
    seen: Counter = Counter()
    n = n_confirmed = 0
    by_kind: Counter = Counter()
    by_object: Counter = Counter()
    events = []
    for r, index in zip(records, true_indices(records, actions), strict=True):
        seen[r["object"]] += 1
        if seen[r["object"]] <= warm_up or _after_change(r, index, truth):
            continue
        n += 1
        for s in r.get("surprises") or ():
            by_kind[s["kind"]] += 1
            by_object[r["object"]] += 1
            events.append((r["object"], float(r["t_start"]), s["kind"], float(s["score"])))
        n_confirmed += sum(h.get("status") == "confirmed" for h in r.get("hypotheses") or ())
    return FalseSurprises(n, len(events), n_confirmed, by_kind, by_object, tuple(events))


@dataclass(frozen=True)
class Detection:
    """How the learner met one injected change.

    Attributes
    ----------
    kind, object : str
        The change and the changed object.
    detected : bool
        A surprise of the expected kind came at or after the first changed
        action (``unknown_area``: at it).
    delay : int or None
        Actions of the object between the first changed action and that
        surprise (0: at it).
    score : float or None
        Its surprisal, bits.
    hypothesis : str or None
        The id of the hypothesis it opened or supports.
    confirmed_delay : int or None
        Actions of the object between the first changed action and the
        confirmation of :attr:`hypothesis` (None: not confirmed).
    confirmed : dict or None
        The hypothesis judged for :attr:`right_property`: :attr:`hypothesis`
        as confirmed, else the first of the object's hypotheses confirmed at or
        after the change (as the action line gives it).
    right_property : bool
        :attr:`confirmed` is about the changed property.
    right_state : bool or None
        Where :attr:`explaining` is not empty: :attr:`confirmed` is a
        ``state_change`` from a state not in it to one in it. ``None`` where
        no state explains the change.
    explaining : tuple of str
        The class's states that explain the change (:func:`explaining_states`).
    other_kinds : Counter
        Surprises of other kinds at the changed object from the change on.
    """

    kind: str
    object: str
    detected: bool
    delay: int | None
    score: float | None
    hypothesis: str | None
    confirmed_delay: int | None
    confirmed: dict[str, Any] | None
    right_property: bool
    right_state: bool | None
    explaining: tuple[str, ...] = ()
    other_kinds: Counter = field(default_factory=Counter)

    @property
    def right(self) -> bool:
        """The confirmed hypothesis names the right change (property, and state where one explains it)."""
        return self.right_property and self.right_state is not False

    def confirmed_within(self, n: int) -> bool:
        """:attr:`hypothesis` was confirmed at most ``n`` actions after the first changed one."""
        return self.confirmed_delay is not None and self.confirmed_delay <= n


def score_change(records: Sequence[Mapping[str, Any]], actions: Sequence[GroundTruthAction],
                 truth: ChangeTruth, explaining: Sequence[str] = ()) -> Detection:
    """Score the learner's surprises and hypotheses at one injected change.

    Parameters
    ----------
    records : sequence of dict
        Learned actions in learning order.
    actions : sequence of GroundTruthAction
    truth : ChangeTruth
    explaining : sequence of str
        The Atlas states that explain the change (:func:`explaining_states`).

    Returns
    -------
    Detection
    """
    expected = EXPECTED_SURPRISE[truth.kind]
    detected, delay, score, hyp = False, None, None, None
    confirmed_delay, confirmed = None, None
    first_confirmed = None
    other: Counter = Counter()
    for r, index in zip(records, true_indices(records, actions), strict=True):
        if not _after_change(r, index, truth):
            continue
        at = index - truth.index if index is not None else None
        for s in r.get("surprises") or ():
            if s["kind"] != expected:
                other[s["kind"]] += 1
            elif not detected and at is not None and (expected != "unknown_area" or at == 0):
                detected, delay, score, hyp = True, at, float(s["score"]), s.get("hypothesis")
        for h in r.get("hypotheses") or ():
            if h.get("status") != "confirmed":
                continue
            if first_confirmed is None:
                first_confirmed = h
            if hyp is not None and h.get("id") == hyp and confirmed is None:
                confirmed, confirmed_delay = h, at
    judged = confirmed if confirmed is not None else first_confirmed
    right_property = judged is not None and judged.get("property") == CHANGED_PROPERTY[truth.kind]
    right_state = None
    if explaining:
        right_state = (judged is not None and judged.get("kind") == "state_change"
                       and judged.get("to") in explaining and judged.get("from") not in explaining)
    return Detection(truth.kind, truth.object, detected, delay, score, hyp, confirmed_delay, judged,
                     right_property, right_state, tuple(explaining), other)
