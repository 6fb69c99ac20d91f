"""Found actions scored against a generated log's ground truth.

The measures the acceptance tests and the benchmarks share (one definition, so
a figure in a report is the figure a test asserts):

* **found** -- a true action is found when exactly one found action of its
  object overlaps it, that one covers at least half of it, and it lies within
  ``slack_s`` of the true grasp .. release (an action cut in two, or merged
  with the next one beyond the slack, is not found);
* **spurious** -- a found action less than half of whose duration lies inside a
  true action of its object (a held-in-place episode, a hand passing by, a
  resting object jittering);
* **properties** -- over each true action and the found action that overlaps it
  most, the share whose ``mode``, ``path`` and ``rotation`` equal the truth;
* **Location Areas** -- per true place, the Location Area most of the true
  actions' endpoints at that place were assigned to; the share of endpoints in
  their place's majority area (and whether distinct places got distinct areas).

Found actions are duck-typed: anything with ``object``, ``t_start`` and
``t_end`` (seconds, the recording's clock) -- segments or action records --
and, for properties and Location Areas, ``mode``, ``path``, ``rotation``,
``start_area`` and ``end_area`` (action records).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from integration.demonstrations.continuous import GroundTruthAction

__all__ = ["PROPERTIES", "ActionScores", "combine_scores", "score_actions"]

#: The action properties scored against the truth.
PROPERTIES = ("mode", "path", "rotation")


def _overlap(a_start: float, a_end: float, b_start: float, b_end: float) -> float:
    """Length of the intersection of two time intervals (negative when disjoint), s."""
    return min(a_end, b_end) - max(a_start, b_start)


@dataclass(frozen=True)
class ActionScores:
    """Counts of one or several scored logs (see the module docstring).

    Attributes
    ----------
    n_true, n_found : int
        True actions, and those found.
    n_records, n_spurious : int
        Found actions, and the spurious ones among them.
    n_pairs : int
        True actions some found action overlaps (the property denominator).
    property_agree : dict of str to int
        Per property of :data:`PROPERTIES`, pairs that agree.
    area_agree, area_total : int
        Endpoints in their place's majority Location Area, and all endpoints
        (0 when the records carry no areas).
    areas_distinct : bool
        Every log gave its distinct places distinct majority areas.
    missed : tuple of GroundTruthAction
        The true actions not found.
    spurious : tuple
        The spurious found actions.
    """

    n_true: int
    n_found: int
    n_records: int
    n_spurious: int
    n_pairs: int
    property_agree: dict[str, int] = field(default_factory=dict)
    area_agree: int = 0
    area_total: int = 0
    areas_distinct: bool = True
    missed: tuple = ()
    spurious: tuple = ()

    @property
    def found_rate(self) -> float:
        """Share of the true actions found (1.0 for none)."""
        return self.n_found / self.n_true if self.n_true else 1.0

    @property
    def spurious_rate(self) -> float:
        """Share of the found actions that are spurious (0.0 for none)."""
        return self.n_spurious / self.n_records if self.n_records else 0.0

    def property_rate(self, name: str) -> float:
        """Share of the pairs whose property ``name`` agrees (1.0 for no pair)."""
        return self.property_agree.get(name, 0) / self.n_pairs if self.n_pairs else 1.0

    @property
    def area_rate(self) -> float:
        """Share of the endpoints in their place's majority Location Area (1.0 for none)."""
        return self.area_agree / self.area_total if self.area_total else 1.0

    def summary(self) -> dict[str, float]:
        """The rates as a flat dict (for tables and assertion messages)."""
        out = {"found": round(self.found_rate, 4), "spurious": round(self.spurious_rate, 4)}
        for name in PROPERTIES:
            out[name] = round(self.property_rate(name), 4)
        out["areas"] = round(self.area_rate, 4)
        out["n_true"] = self.n_true
        out["n_records"] = self.n_records
        return out


def score_actions(truth: Sequence[GroundTruthAction], found: Sequence, *,
                  slack_s: float = 0.5, with_properties: bool = True) -> ActionScores:
    """Score the actions found in one log against its true actions.

    Parameters
    ----------
    truth : sequence of GroundTruthAction
        The log's true actions.
    found : sequence
        Found actions (segments or action records; see the module docstring).
    slack_s : float
        How far outside the true grasp .. release a found action may start or
        end, s.
    with_properties : bool
        Also score properties and Location Areas (the found actions must be
        action records).

    Returns
    -------
    ActionScores
    """
    by_object: dict[str, list] = defaultdict(list)
    for r in found:
        by_object[r.object].append(r)
    n_found = 0
    missed = []
    pairs = []
    for gt in truth:
        hits = [r for r in by_object[gt.object]
                if _overlap(r.t_start, r.t_end, gt.t_start, gt.t_end) > 0]
        if hits:
            pairs.append((gt, max(hits, key=lambda r: _overlap(r.t_start, r.t_end,
                                                               gt.t_start, gt.t_end))))
        ok = (len(hits) == 1
              and _overlap(hits[0].t_start, hits[0].t_end, gt.t_start, gt.t_end)
              >= 0.5 * (gt.t_end - gt.t_start)
              and gt.t_start - slack_s <= hits[0].t_start
              and hits[0].t_end <= gt.t_end + slack_s)
        n_found += ok
        if not ok:
            missed.append(gt)
    truth_by_object: dict[str, list] = defaultdict(list)
    for gt in truth:
        truth_by_object[gt.object].append(gt)
    spurious = []
    for r in found:
        inside = max((_overlap(r.t_start, r.t_end, gt.t_start, gt.t_end)
                      for gt in truth_by_object[r.object]), default=0.0)
        if inside < 0.5 * (r.t_end - r.t_start):
            spurious.append(r)
    agree: dict[str, int] = {}
    area_agree = area_total = 0
    distinct = True
    if with_properties:
        for name in PROPERTIES:
            agree[name] = sum(getattr(gt, name) == getattr(r, name) for gt, r in pairs)
        by_place: dict[str, list] = defaultdict(list)
        for gt, r in pairs:
            by_place[gt.start_place].append(r.start_area)
            by_place[gt.end_place].append(r.end_area)
        majority = {place: Counter(areas).most_common(1)[0] for place, areas in by_place.items()}
        area_agree = sum(n for area, n in majority.values() if area is not None)
        area_total = sum(len(v) for v in by_place.values())
        areas = [area for area, _ in majority.values()]
        distinct = None not in areas and len(set(areas)) == len(areas)
    return ActionScores(len(truth), n_found, len(found), len(spurious), len(pairs), agree,
                        area_agree, area_total, distinct, tuple(missed), tuple(spurious))


def combine_scores(scores: Iterable[ActionScores]) -> ActionScores:
    """The scores of several logs together (counts summed).

    Parameters
    ----------
    scores : iterable of ActionScores

    Returns
    -------
    ActionScores
    """
    scores = list(scores)
    agree: Counter = Counter()
    for s in scores:
        agree.update(s.property_agree)
    return ActionScores(
        sum(s.n_true for s in scores), sum(s.n_found for s in scores),
        sum(s.n_records for s in scores), sum(s.n_spurious for s in scores),
        sum(s.n_pairs for s in scores), dict(agree),
        sum(s.area_agree for s in scores), sum(s.area_total for s in scores),
        all(s.areas_distinct for s in scores),
        tuple(m for s in scores for m in s.missed), tuple(r for s in scores for r in s.spurious))
