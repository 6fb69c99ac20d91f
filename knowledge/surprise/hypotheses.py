"""Hypotheses: what a surprise suggests changed, confirmed or refuted by the object's next actions.

A surprise on an object that has no open hypothesis opens one
(:class:`HypothesisTracker`), named from the Atlas where it can be:

* ``unknown_area`` / ``unexpected_target`` -> ``function_change``: the object
  has a new usual target (a cup that goes to the floor or the sink is not a
  drinking cup any more). ``from`` is its usual target from that start,
  ``to`` the area it went to.
* ``rotation_change``, ``mode_change``, ``acceleration_change`` ->
  ``state_change`` when one of the class's Atlas states explains the observed
  value and another explains the evidence before it: ``from`` is the state
  that best explains the object's past (:func:`~knowledge.surprise.predictive.state_weights`),
  ``to`` a state whose prior allows what was seen (rotation allowed, the
  observed mode, a higher or lower acceleration limit). A cup carried upright
  that is suddenly tilted supports ``filled -> empty``.
* otherwise (and always for ``path_change``) ``handling_change``: ``from``
  and ``to`` name the property's old and new value (``upright -> tilted``,
  ``lift -> push``, ``usual -> faster``).

**Confirmation.** Every later action of the object is judged against the open
hypothesis: it *supports* it when it shows the changed value again (tilted
again, pushed again, again much faster than the old expectation, again to the
new target from elsewhere), *contradicts* it when it shows the old one, and is
*neutral* for a function change when it starts at the new place (leaving it,
or moved within it: that one is not even counted among the window's actions). The hypothesis is confirmed
when ``confirm_support`` actions support it (default 2: the opening one and
one more) within ``confirm_window`` actions of the object (default 3; a move
within the new place, a nudge, is not one of them), and refuted as soon as that
can no longer happen. Two supporting actions out of
three: under "nothing changed" each is a surprise of at least the threshold
(probability ``2^-bits``, below 1/32), so two within three are below
``3 * 2^(-2 bits)``: about one in 300 even at the lowest threshold; one
classifier error among the changed actions does not stop a real change from
being confirmed at its third action.

**Where the actions go meanwhile.** The object's actions are learned into the
map at once (areas and connections are about places), but into its Object
Container only once the hypothesis is decided: the actions it held go to the
new state's container when it is confirmed, back to the old one when it is
refuted -- so a refuted one-off changes nothing but the hypothesis's own
counts, and the old state's knowledge is not diluted by the new state's
actions.

**A confirmed hypothesis** switches the object's container: the old one is
kept under its state's name (the state that explained it), the new state
starts from the container kept for it earlier (a cup filled again returns to
its filled knowledge, not to zero) or from that state's Atlas prior (with the
object's connections: places do not change with a state). A function or
handling change goes on with the same container, renamed after the change
(``"filled, target LA5"``, ``"empty, mode push"``).
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from knowledge.maps.handling_prior import HandlingPrior
from knowledge.maps.object_container import ObjectContainer, _welford, path_key
from knowledge.records.action import ActionRecord
from knowledge.statistics import student_t_sf
from knowledge.surprise.events import PROPERTY_OF_KIND, Hypothesis, SurpriseEvent
from knowledge.surprise.predictive import (
    ActionJudgement,
    DurationExpectation,
    Moments,
    PropertyScore,
    RecentAction,
    SurpriseParams,
    _unwelford,
    acceleration_score,
    combine_tails,
    duration_key,
    log_duration,
    log_peak,
    mode_score,
    peak_predictive,
    rotation_score,
    state_weights,
)

logger = logging.getLogger(__name__)

#: The words a handling change uses for a property's old and new value.
_ROTATION_WORDS = {True: "tilted", False: "upright"}

SUPPORTS, NEUTRAL, CONTRADICTS = 1, 0, -1
#: A verdict that does not count among the ``confirm_window`` actions: moved within the new place.
WITHIN = 2


@dataclass
class Resolution:
    """What :meth:`HypothesisTracker.observe` decided for one action.

    Attributes
    ----------
    surprises : list of SurpriseEvent
        The action's surprise events, each with the hypothesis it opened or supports.
    changed : list of Hypothesis
        Hypotheses whose status changed at this action (opened, confirmed, refuted).
    to_container : list of ActionRecord
        The actions to add to the object's (possibly new) Object Container now,
        in order; empty while a hypothesis holds them.
    switched : bool
        The object's container was switched to another state.
    """

    surprises: list[SurpriseEvent] = field(default_factory=list)
    changed: list[Hypothesis] = field(default_factory=list)
    to_container: list[ActionRecord] = field(default_factory=list)
    switched: bool = False


def _record_to_dict(r: ActionRecord) -> dict[str, Any]:
    """A held action, exactly (no rounding: a reloaded tracker must learn what this one would)."""
    return {"object": r.object, "class": r.class_name, "t_start": float(r.t_start),
            "t_end": float(r.t_end), "start_area": r.start_area, "end_area": r.end_area,
            "mode": r.mode, "path": r.path, "rotation": bool(r.rotation),
            "max_acceleration": float(r.max_acceleration),
            "acceleration_class": r.acceleration_class, "pickup_speed": float(r.pickup_speed),
            "grasp": r.grasp, "start_position": [float(v) for v in r.start_position],
            "end_position": [float(v) for v in r.end_position], "revision": r.revision}


def _record_from_dict(d: Mapping[str, Any]) -> ActionRecord:
    return ActionRecord(
        object=str(d["object"]), class_name=d.get("class"), t_start=float(d["t_start"]),
        t_end=float(d["t_end"]), mode=str(d["mode"]), path=str(d["path"]),
        rotation=bool(d["rotation"]), max_acceleration=float(d["max_acceleration"]),
        pickup_speed=float(d["pickup_speed"]), start_position=tuple(d["start_position"]),
        end_position=tuple(d["end_position"]), start_area=d.get("start_area"),
        end_area=d.get("end_area"), acceleration_class=d.get("acceleration_class"),
        grasp=d.get("grasp"), revision=d.get("revision"))


def _explains(prior: HandlingPrior, score: PropertyScore, reference: HandlingPrior | None) -> bool:
    """Whether a state's prior allows the observed value of ``score`` (and ``reference`` does not)."""
    if score.kind == "rotation_change":
        ok = prior.allow_rotation == bool(score.observed)
        return ok and (reference is None or reference.allow_rotation != prior.allow_rotation)
    if score.kind == "mode_change":
        ok = prior.mode == score.observed
        return ok and (reference is None or reference.mode != prior.mode)
    if score.kind == "acceleration_change" and reference is not None:
        if score.direction == "faster":
            return prior.max_acceleration > reference.max_acceleration
        return prior.max_acceleration < reference.max_acceleration
    return False


class HypothesisTracker:
    """Open hypotheses of a scene's objects, the actions they hold, and the containers of other states.

    Parameters
    ----------
    params : SurpriseParams

    Attributes
    ----------
    next_id : int
        Number of the next hypothesis id (``"H<next_id>"``).
    open : dict of str to Hypothesis
        The open hypothesis of each object (at most one per object).
    held : dict of str to list of ActionRecord
        The actions an open hypothesis holds back from the object's container.
    kept : dict of str to dict of str to ObjectContainer
        Per object, its containers of other states (kept for when it returns).
    recent : dict of str to list of RecentAction
        Per object, its last ``sequence_actions - 1`` actions in its current
        container (a switch of state starts them again): the runs that are
        judged with the next action.
    durations : dict of str to dict of str to (float, float, float)
        Per object, the moments ``(n, mean, m2)`` of ``ln(duration)`` of the
        actions in its current container, per mode, path shape and rotation
        (:func:`~knowledge.surprise.predictive.duration_key`): learned as the
        container learns (the actions a hypothesis holds once it is decided),
        started again with the container at a switch of state; each
        ``ln(duration)`` winsorized as the peaks are (``clipped``).
    clipped : dict of str to list of (str, str or None, float, float)
        Per object, the actions of its current container whose ``ln`` peak
        was more than ``peak_learn_clip`` predictive scales from what was expected
        when it was learned: ``(mode, path, ln peak, ln peak winsorized)``.
        The container counts the peak as it was; the expectation
        (:meth:`robust_view`) counts it winsorized (robust moments: one
        strongly unusual action does not widen the spread). Started again
        with the container at a switch of state.
    """

    def __init__(self, params: SurpriseParams):
        self.params = params
        self.next_id = 1
        self.open: dict[str, Hypothesis] = {}
        self.held: dict[str, list[ActionRecord]] = {}
        self.kept: dict[str, dict[str, ObjectContainer]] = {}
        self.recent: dict[str, list[RecentAction]] = {}
        self.durations: dict[str, dict[str, Moments]] = {}
        self.clipped: dict[str, list[tuple[str, str | None, float, float]]] = {}

    # ------------------------------------------------------------- observing
    def duration_expectation(self, obj: str, *, held: bool = True) -> DurationExpectation:
        """The object's durations as expected: its container's actions, with those held (``held``)."""
        own = dict(self.durations.get(obj, {}))
        if held:
            for r in self.held.get(obj, ()):
                key = duration_key(r.mode, r.path, bool(r.rotation))
                own[key] = _welford(own.get(key, (0.0, 0.0, 0.0)), log_duration(r))
        scene = [own, *(m for o, m in self.durations.items() if o != obj)]
        return DurationExpectation(own, scene)

    def _learn_durations(self, obj: str, records: list[ActionRecord],
                         clip: Mapping[int, float] | None = None) -> None:
        """Count the durations of the actions that go to the object's container now.

        ``clip``: the winsorized ``ln`` duration of a record (by its position in
        ``records``) where it differs from its own.
        """
        mine = self.durations.setdefault(obj, {})
        for i, r in enumerate(records):
            key = duration_key(r.mode, r.path, bool(r.rotation))
            d = log_duration(r) if clip is None or i not in clip else clip[i]
            mine[key] = _welford(mine.get(key, (0.0, 0.0, 0.0)), d)

    def robust_view(self, container: ObjectContainer) -> ObjectContainer:
        """The container with its peak moments robust: each clipped action counted winsorized.

        Returns ``container`` itself when none of its actions was clipped; else
        a shallow copy whose ``log_acceleration`` moments (overall, per mode,
        per mode and path) count those actions' winsorized peaks.
        """
        fixes = self.clipped.get(container.object)
        if not fixes:
            return container
        every = container.log_acceleration
        by_mode = dict(container.log_acceleration_by_mode)
        by_path = dict(container.log_acceleration_by_path)
        for mode, path, raw, clipped in fixes:
            every = _welford(_unwelford(every, raw), clipped)
            if mode in by_mode:
                by_mode[mode] = _welford(_unwelford(by_mode[mode], raw), clipped)
            key = path_key(mode, path)
            if key in by_path:
                by_path[key] = _welford(_unwelford(by_path[key], raw), clipped)
        view = copy.copy(container)
        view.log_acceleration, view.log_acceleration_by_mode, view.log_acceleration_by_path = \
            every, by_mode, by_path
        return view

    def _winsorize(self, records: list[ActionRecord], container: ObjectContainer | None,
                   scene: list[ObjectContainer]) -> dict[int, float]:
        """Clip the tempo of actions going to their object's container (``learn_clip``, ``peak_learn_clip``).

        Each record's ``ln`` duration and ``ln`` peak are compared with the
        object's expectation without them (the durations as learned, the
        robust container); one more than ``learn_clip`` (the duration) or
        ``peak_learn_clip`` (the peak) predictive scales away is counted at
        that bound: its peak in ``clipped``, its duration in the returned mapping (position in ``records`` -> winsorized
        ``ln`` duration) for :meth:`_learn_durations`.
        """
        k = self.params.learn_clip
        out: dict[int, float] = {}
        if container is None or not records:
            return out
        obj = records[0].object
        view = self.robust_view(container)
        scene = [view if c.object == obj and c.state == container.state else c for c in scene]
        durations = self.duration_expectation(obj, held=False) if self.params.use_duration else None
        for i, r in enumerate(records):
            t = peak_predictive(view, self.params, r.mode, r.path, scene)
            x = log_peak(r)
            kp = self.params.peak_learn_clip
            xc = min(max(x, t.loc - kp * t.scale), t.loc + kp * t.scale)
            td = None if durations is None else durations.predictive(r.mode, r.path, bool(r.rotation),
                                                                     self.params)
            d = dc = log_duration(r)
            if td is not None:
                dc = min(max(d, td.loc - k * td.scale), td.loc + k * td.scale)
            if xc != x:
                self.clipped.setdefault(obj, []).append((r.mode, r.path, x, xc))
            if dc != d:
                out[i] = dc
            if xc != x or dc != d:  # its runs leave it out as it is counted
                mine = self.recent.get(obj, [])
                for j, w in enumerate(mine):
                    if w.log_acceleration == x and w.log_duration == d:
                        mine[j] = replace(w, counted_peak=xc if xc != x else None,
                                          counted_duration=dc if dc != d else None)
        return out

    def expectation(self, container: ObjectContainer) -> ObjectContainer:
        """What the object's next action is judged against: its container plus the actions held.

        Held actions happened: the second ordinary visit of a place must not
        look like a first one. Returns ``container`` itself when nothing is held.
        """
        held = self.held.get(container.object)
        if not held:
            return container
        view = ObjectContainer.from_dict(container.to_dict())
        for r in held:
            view.add(r)
        return view

    def observe(self, record: ActionRecord, judgement: ActionJudgement,
                containers: dict[str, ObjectContainer],
                area_of: Callable[[str | None], str | None]) -> Resolution:
        """Judge a learned action against its object's hypothesis; open, confirm or refute.

        Parameters
        ----------
        record : ActionRecord
            The action as learned (areas and acceleration class set).
        judgement : ActionJudgement
            Its properties scored before it was learned.
        containers : dict of str to ObjectContainer
            The scene's current containers; a confirmation replaces the object's.
        area_of : callable
            Area id -> the id it goes by now.

        Returns
        -------
        Resolution
        """
        p = self.params
        obj = record.object
        out = Resolution()
        scene = self._with_scene(record, judgement, containers, area_of)
        surprising = judgement.surprises(p)
        h = self.open.get(obj)
        if h is None:
            if surprising:
                h = self._open(record, judgement, surprising[0], containers.get(obj), area_of)
                self.open[obj] = h
                self.held[obj] = []
                out.changed.append(h)
        else:
            old = containers.get(obj)
            verdict = self._verdict(h, record, judgement, area_of,
                                    None if old is None else self.robust_view(old), scene)
            # the window counts the object's trips (not a move within the new place)
            h = replace(h, seen=h.seen + (verdict != WITHIN), support=h.support + (verdict == SUPPORTS),
                        against=h.against + (verdict == CONTRADICTS))
            self.open[obj] = h
        if h is not None:
            for s in surprising:
                linked = self._supports(h, s, containers.get(obj))
                out.surprises.append(SurpriseEvent(s.kind, obj, s.score, s.expected, s.observed,
                                                   h.id if linked else None))
        else:
            out.surprises = [SurpriseEvent(s.kind, obj, s.score, s.expected, s.observed)
                             for s in surprising]
        self._remember(record, judgement)
        if h is None:
            out.to_container = [record]
            self._learn_durations(obj, out.to_container,
                                  self._winsorize(out.to_container, containers.get(obj), scene))
            return out
        self.held[obj].append(record)
        if h.support >= p.confirm_support:
            out.switched = self._confirm(h, containers)
            if out.switched and h.kind == "state_change":
                self.recent.pop(obj, None)  # the runs are of the container they are in
                self.durations.pop(obj, None)  # and so are the durations
                self.clipped.pop(obj, None)  # and the robust moments
            h = replace(h, status="confirmed")
        elif h.support + (p.confirm_window - h.seen) < p.confirm_support:
            h = replace(h, status="refuted")
        else:
            return out
        if out.changed and out.changed[-1].id == h.id:
            out.changed[-1] = h  # opened and decided at one action
        else:
            out.changed.append(h)
        out.to_container = self.held.pop(obj)
        # a refuted one-off goes back to the old container robustly; a confirmed change as it is
        clip = (self._winsorize(out.to_container, containers.get(obj), self._scene(containers))
                if h.status == "refuted" else None)
        self._learn_durations(obj, out.to_container, clip)
        del self.open[obj]
        logger.info("hypothesis %s on %r %s: %s %s -> %s", h.id, obj, h.status, h.kind, h.from_, h.to)
        return out

    def _scene(self, containers: Mapping[str, ObjectContainer]) -> list[ObjectContainer]:
        """Every container of the scene: each object's current one (robust: :meth:`robust_view`) and those of its other states."""
        out = [self.robust_view(c) for c in containers.values()]
        for states in self.kept.values():
            out.extend(states.values())
        return out

    def _with_scene(self, record: ActionRecord, judgement: ActionJudgement,
                    containers: Mapping[str, ObjectContainer],
                    area_of: Callable[[str | None], str | None]) -> list[ObjectContainer]:
        """Score the mode and the peak acceleration again with the scene's level and the object's runs.

        :func:`~knowledge.surprise.predictive.judge_action` is called before
        the action is learned with the object's container alone; the scene's
        other objects and the object's last actions are known here (nothing
        of this action is learned yet). Returns the scene's containers.
        """
        obj = record.object
        if "mode_change" not in judgement.scores or obj not in containers:
            return self._scene(containers)
        mine = list(containers).index(obj)  # its current container's place in the scene
        view = self.expectation(self.robust_view(containers[obj]))
        scene = [view if i == mine else c for i, c in enumerate(self._scene(containers))]
        recent = self.recent.get(obj, [])
        connection = None
        if judgement.start_area is not None and judgement.end_area is not None:
            connection = view.connection_counts(area_of).get((judgement.start_area, judgement.end_area))
        judgement.scores["mode_change"] = mode_score(record, view, connection, judgement.state_weights,
                                                     self.params, scene=scene, recent=recent)
        judgement.scores["acceleration_change"] = acceleration_score(
            record, view, self.params, scene=scene, recent=recent, durations=self.duration_expectation(obj))
        if "rotation_change" in judgement.scores:
            judgement.scores["rotation_change"] = rotation_score(record, view, judgement.state_weights,
                                                                 self.params, scene=scene, recent=recent)
        return scene

    def _remember(self, record: ActionRecord, judgement: ActionJudgement) -> None:
        """Keep the action among the object's last ones (for the runs of the next)."""
        keep = self.params.sequence_actions - 1
        score = judgement.scores.get("mode_change")
        if keep <= 0 or score is None:
            return
        bits = score.single if score.single is not None else score.score
        rot = judgement.scores.get("rotation_change")
        rot_bits = 0.0 if rot is None else (rot.single if rot.single is not None else rot.score)
        mine = self.recent.setdefault(record.object, [])
        mine.append(RecentAction(record.mode, log_peak(record), float(bits), record.path,
                                 bool(record.rotation), float(rot_bits), log_duration(record)))
        del mine[:-keep]

    def _open(self, record: ActionRecord, judgement: ActionJudgement, first: PropertyScore,
              container: ObjectContainer | None,
              area_of: Callable[[str | None], str | None]) -> Hypothesis:
        hid = f"H{self.next_id}"
        self.next_id += 1
        prop = PROPERTY_OF_KIND[first.kind]
        obj = record.object
        if prop == "target":
            usual = self._usual_target(container, judgement.start_area, area_of)
            at_start = judgement.scores.get("start") is first  # picked up in no known area
            to = area_of(record.start_area if at_start else record.end_area)
            return Hypothesis(hid, obj, "function_change", "target", usual or "none", str(to),
                              observed=str(to))
        states = container.prior.states() if container is not None and container.prior else {}
        weights = judgement.state_weights
        if states and weights and prop == "rotation" and first.support > 1:
            # a run of tilts: the state that explained the object before it
            weights = state_weights(container, self.params, without_tilts=first.support - 1)
        if states and weights and prop in ("rotation", "mode", "acceleration"):
            old = max(weights, key=lambda s: (weights[s], s == container.state))
            candidates = [s for s, st in states.items()
                          if s != old and _explains(st, first, states[old])]
            if candidates:
                to = max(candidates, key=lambda s: (weights.get(s, 0.0), s))
                return Hypothesis(hid, obj, "state_change", prop, old, to,
                                  observed=self._observed(first), support=first.support,
                                  extra={"kind": first.kind})
        old_word, new_word = self._words(first, container)
        return Hypothesis(hid, obj, "handling_change", prop, old_word, new_word,
                          observed=self._observed(first), support=first.support,
                          extra={"kind": first.kind})

    @staticmethod
    def _observed(score: PropertyScore) -> Any:
        return score.direction if score.kind == "acceleration_change" else score.observed

    @staticmethod
    def _words(score: PropertyScore, container: ObjectContainer | None) -> tuple[str, str]:
        if score.kind == "rotation_change":
            return _ROTATION_WORDS[not bool(score.observed)], _ROTATION_WORDS[bool(score.observed)]
        if score.kind == "mode_change":
            return ("push" if score.observed == "lift" else "lift"), str(score.observed)
        if score.kind == "path_change":
            return ("arbitrary" if score.observed == "constrained" else "constrained"), str(score.observed)
        return "usual", str(score.direction)

    @staticmethod
    def _usual_target(container: ObjectContainer | None, start: str | None,
                      area_of: Callable[[str | None], str | None]) -> str | None:
        if container is None:
            return None
        counts: dict[str, int] = {}
        for (s, t), c in container.connection_counts(area_of).items():
            if start is None or s == start:
                counts[t] = counts.get(t, 0) + int(c["count"])
        return min(counts, key=lambda a: (-counts[a], a)) if counts else None

    def _verdict(self, h: Hypothesis, record: ActionRecord, judgement: ActionJudgement,
                 area_of: Callable[[str | None], str | None], container: ObjectContainer | None = None,
                 scene: list[ObjectContainer] | None = None) -> int:
        """Whether the action supports, contradicts or says nothing about ``h``.

        A new target is supported by another trip to it from elsewhere; an
        action that starts there says nothing: leaving it (``NEUTRAL``) or
        moved within it (``WITHIN``, a nudge on the floor: not even one of the
        window's actions). A peak acceleration and a duration are judged
        against the old expectation: the object's container and durations
        without the actions the hypothesis holds.
        """
        if h.property == "target":
            if area_of(record.start_area) == h.to:  # leaving it, or moved within it: no new trip there
                return WITHIN if area_of(record.end_area) == h.to else NEUTRAL
            return SUPPORTS if area_of(record.end_area) == h.to else CONTRADICTS
        if h.property == "rotation":
            return SUPPORTS if bool(record.rotation) == h.observed else CONTRADICTS
        if h.property == "mode":
            return SUPPORTS if record.mode == h.observed else CONTRADICTS
        if h.property == "path":
            return SUPPORTS if record.path == h.observed else CONTRADICTS
        # again far in the same tail of the old expectation (peak and duration): half the threshold
        if container is not None:
            t = peak_predictive(container, self.params, record.mode, record.path, scene or [])
            up = student_t_sf((log_peak(record) - t.loc) / t.scale, t.dof)
            td = (self.duration_expectation(record.object, held=False).predictive(
                record.mode, record.path, bool(record.rotation), self.params)
                  if self.params.use_duration else None)
            if td is not None:
                up = combine_tails(up, student_t_sf((td.loc - log_duration(record)) / td.scale, td.dof),
                                   self.params)
            direction = "faster" if up <= 0.5 else "slower"
            bits = -math.log2(max(min(up, 1.0 - up), 1e-300))
        else:
            score = judgement.scores.get("acceleration_change")
            if score is None:
                return CONTRADICTS
            direction = score.direction
            bits = score.single if score.single is not None else score.score
        if direction == h.observed and bits >= 0.5 * self.params.acceleration_bits:
            return SUPPORTS
        return CONTRADICTS

    def _supports(self, h: Hypothesis, score: PropertyScore,
                  container: ObjectContainer | None) -> bool:
        """Whether a surprise is what ``h`` says (its property, or explained by its new state)."""
        if PROPERTY_OF_KIND[score.kind] == h.property:
            return True
        if h.kind == "state_change" and container is not None and container.prior is not None:
            states = container.prior.states()
            if h.to in states and h.from_ in states:
                return _explains(states[h.to], score, states[h.from_])
        return False

    # --------------------------------------------------------- confirmation
    def _confirm(self, h: Hypothesis, containers: dict[str, ObjectContainer]) -> bool:
        """Switch the object's container for a confirmed hypothesis; returns True.

        A state change keeps the old container (under the state that explained
        it) and goes on with the new state's: kept from earlier, else a new one
        from that state's Atlas prior that knows the object's connections
        (places and ways of moving do not change with the state). A function or
        handling change goes on with the same container under a new name.
        """
        obj = h.object
        old = containers[obj]
        if h.kind != "state_change":
            word = "target" if h.property == "target" else h.property
            old.state = f"{old.state.split(', ')[0]}, {word} {h.to}"
            return True
        kept = self.kept.setdefault(obj, {})
        old_state = h.from_ if h.from_ not in kept else old.state  # never overwrite kept knowledge
        old.state = old_state
        kept[old_state] = old
        new = kept.pop(h.to, None)
        if new is None:
            new = ObjectContainer(obj, old.class_name, n_acceleration_classes=old.n_acceleration_classes,
                                  rotation_threshold=old.rotation_threshold,
                                  acceleration_quantile=old.acceleration_quantile)
            if old.prior is not None:
                states = old.prior.states()
                if h.to in states:
                    others = tuple(s for name, s in states.items() if name != h.to)
                    new.prior = replace(states[h.to], alternatives=others)
            new.connections = {k: dict(v) for k, v in old.connections.items()}
            new.state = h.to
        containers[obj] = new
        return True

    # -------------------------------------------------------------- storage
    def to_dict(self) -> dict[str, Any]:
        """JSON-safe state: ``next_id``, ``open``, ``held``, ``kept`` (container records), ``recent``, ``durations``, ``clipped``."""
        return {"next_id": self.next_id,
                "open": {o: h.to_dict() for o, h in sorted(self.open.items())},
                "held": {o: [_record_to_dict(r) for r in rs] for o, rs in sorted(self.held.items())},
                "kept": {o: {s: c.to_dict() for s, c in sorted(cs.items())}
                         for o, cs in sorted(self.kept.items()) if cs},
                "recent": {o: [r.to_dict() for r in rs] for o, rs in sorted(self.recent.items()) if rs},
                "durations": {o: {k: [float(v) for v in m] for k, m in sorted(ms.items())}
                              for o, ms in sorted(self.durations.items()) if ms},
                "clipped": {o: [[m, p, float(x), float(c)] for m, p, x, c in fs]
                            for o, fs in sorted(self.clipped.items()) if fs}}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None, params: SurpriseParams) -> HypothesisTracker:
        """Inverse of :meth:`to_dict` (``None``: a tracker with nothing yet)."""
        t = cls(params)
        if not d:
            return t
        t.next_id = int(d.get("next_id", 1))
        t.open = {str(o): Hypothesis.from_dict(h) for o, h in dict(d.get("open") or {}).items()}
        t.held = {str(o): [_record_from_dict(r) for r in rs]
                  for o, rs in dict(d.get("held") or {}).items()}
        t.kept = {str(o): {str(s): ObjectContainer.from_dict(c) for s, c in dict(cs).items()}
                  for o, cs in dict(d.get("kept") or {}).items()}
        t.recent = {str(o): [RecentAction.from_dict(r) for r in rs]
                    for o, rs in dict(d.get("recent") or {}).items()}
        t.durations = {str(o): {str(k): (float(m[0]), float(m[1]), float(m[2])) for k, m in dict(ms).items()}
                       for o, ms in dict(d.get("durations") or {}).items()}  # none kept before: {}
        t.clipped = {str(o): [(str(m), None if p is None else str(p), float(x), float(c)) for m, p, x, c in fs]
                     for o, fs in dict(d.get("clipped") or {}).items()}  # none kept before: {}
        return t

