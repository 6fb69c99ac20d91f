"""The one learning path: classified actions learned, in time order, into a scene's knowledge.

Every command that reads a recording -- ``analyze``, ``replay``, ``evaluate``
(and the monitor to come) -- learns the same from it, because every one of them
goes through the same three steps:

1. **Classify** the measured actions of the recordings read together
   (:func:`knowledge.pipeline.analysis.classify_actions`): mode, path, rotation
   per action. The one batch step of the method lives there: with a
   ``paper-*`` preset the rotation features are normalised per object over the
   actions classified together (the paper's method, Section II-C-1b);
   ``default`` decides each action on its own.
2. **Order** them: :func:`learning_order`, by release time (``t_end``), then
   object, then the order in which the recordings were given, then the
   action's index in its recording: an action is learned once it is complete,
   as a robot watching live can learn it (the monitor learns in this order too).
3. **Learn** them one by one with :meth:`SceneKnowledge.learn
   <knowledge.maps.scene_knowledge.SceneKnowledge.learn>`: Location Areas
   (online clustering: created, moved, fused, split), the acceleration class,
   the Object Container, the map edge. Objects are registered first with the
   same rule everywhere: the scene file's objects before any action, in the
   scene file's order, any other object at its first action; each with the
   priors a :data:`PriorLookup` gives (the Atlas's
   :meth:`~atlas.loader.Atlas.registration_prior`).

The Working Memory (``working_memory.store.WorkingMemory.learn``) runs step 3
inside its transactions, answering a split's look-back (:data:`History`) from
its action rows; :class:`SceneLearner` runs it in process, keeping the same
history in memory (:class:`ActionHistory`). Both therefore end with the same
Object Containers and the same Functionality Map, and print the same fields
for every action (a test replays and analyzes the same recordings and compares).

**When an acceleration class is decided.** An action's acceleration class is
decided once, when the action is learned, from the equal-count boundaries of
the scene's streaming sketch (:class:`~knowledge.acceleration_classes.streaming.StreamingAccelerationClasses`)
over the maximal accelerations learned so far, this one included. The
action keeps that class: it is what the action line prints and what its
Object Container counted in its acceleration table. Classes decided early, on
few actions, can differ from the classes a batch would give (the boundaries
settle as the sketch fills). How a class can change later: only the
boundaries move (``SceneKnowledge.acceleration.boundaries_`` are the current
ones, ``SceneKnowledge.acceleration.predict`` classifies any value against
them, and the tables print them); an action already learned is not
reclassified, so history stays as it was learned and a revision never
changes behind a reader's back.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import replace
from typing import Any

from knowledge.maps.handling_prior import HandlingPrior
from knowledge.maps.scene_knowledge import KnowledgeUpdate, SceneKnowledge
from knowledge.records.action import ActionRecord
from knowledge.records.scene import ObjectSpec, Scene

logger = logging.getLogger(__name__)

#: The priors an object is registered with: ``(class_name, grasp) -> HandlingPrior or None``.
PriorLookup = Callable[[str | None, str | None], HandlingPrior | None]


def learning_order(record: ActionRecord, recording: int, index: int) -> tuple[Any, ...]:
    """Sort key of an action in the one learning order: by release, then object.

    An action is learned when it is complete -- at its release (``t_end``) --
    which is what a robot watching the scene live can do: the live monitor
    (:mod:`integration.monitor`) learns an action once no other object can
    still produce a not yet complete action that ends earlier, and ``replay``,
    ``analyze`` and ``evaluate`` learn the same recordings in the same order.
    One object's actions do not overlap, so per object this is also the order
    of their grasps.

    Parameters
    ----------
    record : ActionRecord
    recording : int
        Position (or store id, assigned in the same order) of the action's
        recording among the recordings read together.
    index : int
        The action's index in its recording (assigned in this order: by
        ``t_end``, then object).

    Returns
    -------
    tuple
        ``(t_end, object, recording, index)``.
    """
    return (record.t_end, record.object, recording, index)


def register_object(knowledge: SceneKnowledge, name: str, class_name: str | None,
                    grasp: str | None, priors: PriorLookup | None) -> tuple[KnowledgeUpdate,
                                                                           HandlingPrior | None]:
    """Register an object with the priors of its class (the one registration rule).

    Returns
    -------
    update : KnowledgeUpdate
    prior : HandlingPrior or None
        The prior the container was seeded with.
    """
    prior = priors(class_name, grasp) if priors is not None else None
    update = knowledge.register_object(name, class_name=class_name,
                                       state=prior.state if prior else "default", prior=prior)
    return update, prior


class ActionHistory:
    """The learned actions of a scene held in process: the :data:`History` of a split.

    What the Working Memory answers from its action rows, in memory: the
    records as learned (the areas of their time), in learning order, with the
    areas a later split moved them to written back (:meth:`reassign`).
    References are positions in learning order.
    """

    def __init__(self) -> None:
        self._records: list[ActionRecord] = []

    def __len__(self) -> int:
        return len(self._records)

    def __call__(self, areas: set[str]) -> Iterator[tuple[int, ActionRecord]]:
        """Earlier actions that start or end in one of ``areas`` (as stored: ids of their time)."""
        for i, r in enumerate(self._records):
            if r.start_area in areas or r.end_area in areas:
                yield i, r

    def add(self, record: ActionRecord) -> int:
        """Keep a learned record; returns its reference."""
        self._records.append(record)
        return len(self._records) - 1

    def reassign(self, reassigned: Iterable[tuple[Any, str, str]]) -> None:
        """Write back ``(reference, "start_area" | "end_area", area)`` from a split."""
        for ref, name, area in reassigned:
            self._records[ref] = replace(self._records[ref], **{name: area})

    def records(self) -> list[ActionRecord]:
        """The records in learning order, with their areas as stored now."""
        return list(self._records)


class SceneLearner:
    """Learns classified actions into a :class:`SceneKnowledge` in process.

    What the Working Memory does inside its transactions, without a store:
    registration with priors, :meth:`SceneKnowledge.learn`, and the history a
    split looks back on.

    Parameters
    ----------
    scene : Scene
        Names the knowledge; its objects are registered at once, in order.
    preset : Preset
        Location Area and acceleration-class parameters.
    priors : callable, optional
        :data:`PriorLookup`; ``None``: no priors (containers hold evidence only).
    knowledge : SceneKnowledge, optional
        Knowledge to go on learning into (e.g. one seeded by a transfer from a
        similar scene); ``None``: start from nothing. The scene's objects that
        it does not know yet are registered.

    Attributes
    ----------
    knowledge : SceneKnowledge
    history : ActionHistory
        The actions learned by this learner (a split looks back on them only).
    """

    def __init__(self, scene: Scene, preset: Any, *, priors: PriorLookup | None = None,
                 knowledge: SceneKnowledge | None = None):
        self.scene = scene
        self.preset = preset
        self.priors = priors
        self.knowledge = knowledge if knowledge is not None else SceneKnowledge(scene.name, preset)
        self.history = ActionHistory()
        self.register_objects(scene.objects)

    def register_objects(self, objects: Mapping[str, ObjectSpec]) -> list[str]:
        """Register the objects not known yet, in order; returns their names."""
        new = [n for n in objects if n not in self.knowledge.containers]
        for name in new:
            spec = objects[name]
            register_object(self.knowledge, name, spec.class_name, spec.grasp, self.priors)
        return new

    def learn(self, action: ActionRecord) -> ActionRecord:
        """Learn one classified action; returns it with areas and acceleration class set."""
        k = self.knowledge
        if action.object not in k.containers:
            register_object(k, action.object, action.class_name, action.grasp, self.priors)
        update = k.learn(action, history=self.history)
        self.history.reassign(update.reassigned)
        assert update.record is not None
        self.history.add(update.record)
        return update.record

    def learn_all(self, actions: Sequence[ActionRecord]) -> list[ActionRecord]:
        """Learn actions already in learning order; returns the learned records."""
        return [self.learn(a) for a in actions]
