"""A scene's history: what caused each revision, what changed between two, and reverts.

Pure functions over what the store reads (revision rows, action rows), used by
:class:`working_memory.store.WorkingMemory` (``revisions``, ``diff``, ``revert``);
``docs/revisions.md`` describes the semantics.

**The effective actions of a revision.** The knowledge right after revision
``N`` is a deterministic function of the sequence of learning steps effective
at ``N``: the object registrations and learned actions of revisions ``1..N`` in
revision order, where a ``reverted`` revision's sequence is the one of the
revision it reverted to (its change record says which: ``"reverted_to"``) and
a ``transferred`` revision starts a sequence from the knowledge it seeded (its
change record keeps that knowledge whole: ``"seed"``, :func:`seed_state`).
:func:`effective_steps` follows that chain; :func:`relearn` learns such a
sequence into a fresh :class:`~knowledge.maps.scene_knowledge.SceneKnowledge`
(or into the seed) exactly as the store learned it (the registration rule of
:func:`knowledge.pipeline.learning.register_object`, the in-process history of
:class:`knowledge.pipeline.learning.ActionHistory`).

**A learning step** writes several revisions (structural changes, the action,
hypotheses confirmed), all linked to the action's row. Only the state after a
whole step is one that re-learning reproduces, so a revert targets the last
revision of a step (:func:`check_target`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import networkx as nx

from knowledge.errors import ConfigurationError
from knowledge.maps.functionality_map import PROPERTIES
from knowledge.maps.revisions import area_summary, edge_summary, object_summary
from knowledge.records.action import ActionRecord

if TYPE_CHECKING:
    from knowledge.maps.scene_knowledge import EdgeId, KnowledgeUpdate, SceneKnowledge
    from knowledge.pipeline.learning import PriorLookup
    from knowledge.pipeline.presets import Preset
    from knowledge.surprise.events import Hypothesis


@dataclass(frozen=True)
class RevisionRow:
    """What the history needs of one stored revision.

    Attributes
    ----------
    number : int
    kind : str
        One of :data:`knowledge.maps.revisions.REVISION_KINDS`.
    action_id : int or None
        The action row whose learning step wrote the revision.
    changes : dict
        Its change record (:mod:`knowledge.maps.revisions`).
    """

    number: int
    kind: str
    action_id: int | None
    changes: Mapping[str, Any]


@dataclass(frozen=True)
class Step:
    """One learning step of an effective sequence: a registration or an action.

    Attributes
    ----------
    revision : int
        The revision that wrote it (``object_registered`` or ``action``).
    object : str or None
        The object registered (``None`` for an action).
    registered : dict
        ``{"class", "grasp"}`` the object was registered with (may be empty
        for a registration stored before migration 0003).
    action_id : int or None
        The action's row id (``None`` for a registration).
    seed : dict or None
        The :func:`seed_state` a ``transferred`` revision started the scene's
        knowledge from (always the first step of a sequence).
    """

    revision: int
    object: str | None = None
    registered: Mapping[str, Any] = field(default_factory=dict)
    action_id: int | None = None
    seed: Mapping[str, Any] | None = None


# ------------------------------------------------------------------- the map


def _pair(before: Any, after: Any) -> dict[str, Any]:
    return {"before": before, "after": after}


def _shift(a: Sequence[float], b: Sequence[float]) -> float:
    return math.sqrt(sum((float(x) - float(y)) ** 2 for x, y in zip(a, b)))


def _area(node: str, d: Mapping[str, Any]) -> dict[str, Any]:
    return {"id": node, "center": list(d["center"]), "radius": d.get("radius"),
            "count": d.get("count")}


def _edge(u: str, v: str, key: str, d: Mapping[str, Any]) -> dict[str, Any]:
    return {"source": u, "target": v, "key": key, "object": d.get("object"),
            "grasp": d.get("grasp"), "count": d.get("count")}


#: Edge attributes compared by :func:`diff_maps` besides ``count`` (``relevance`` follows them).
EDGE_FIELDS = (*PROPERTIES, "pickup_speed")


def diff_maps(before: nx.MultiDiGraph, after: nx.MultiDiGraph) -> dict[str, Any]:
    """What changed from one map to another (both as :func:`~knowledge.maps.revisions.map_as_of` builds them).

    Parameters
    ----------
    before, after : networkx.MultiDiGraph
        Maps with per-object summaries in ``graph["objects"]``.

    Returns
    -------
    dict
        ``actions`` and ``unassigned_actions`` (``{"before", "after"}``);
        ``objects``: per object whose summary differs, ``object``, ``state``
        (``{"before", "after"}``, ``None`` where the object is unknown) and
        ``fields`` (each other summary field that differs, ``{"before",
        "after"}``); ``areas``: ``added`` and ``removed`` (``id``, ``center``
        [m], ``radius`` [m], ``count``) and ``moved`` (areas in both whose
        centre, radius or count differ: ``id``, ``shift_m`` (centre shift, m),
        ``center``, ``radius``, ``count`` as ``{"before", "after"}``);
        ``edges``: ``added`` and ``removed`` (``source``, ``target``, ``key``,
        ``object``, ``grasp``, ``count``) and ``changed`` (edges in both whose
        count or property counts differ: ``count`` as ``{"before", "after"}``
        and ``fields``, each of :data:`EDGE_FIELDS` that differs). Lists are
        sorted by object, area id and edge.
    """
    out: dict[str, Any] = {name: _pair(before.graph.get(name, 0), after.graph.get(name, 0))
                           for name in ("actions", "unassigned_actions")}
    ob, oa = before.graph.get("objects", {}), after.graph.get("objects", {})
    objects = []
    for name in sorted(set(ob) | set(oa)):
        b, a = ob.get(name), oa.get(name)
        if b == a:
            continue
        b, a = b or {}, a or {}
        fields = {f: _pair(b.get(f), a.get(f)) for f in sorted(set(b) | set(a))
                  if f != "state" and b.get(f) != a.get(f)}
        objects.append({"object": name,
                        "state": _pair(b.get("state") if name in ob else None,
                                       a.get("state") if name in oa else None),
                        "fields": fields})
    out["objects"] = objects
    moved = []
    for n in sorted(set(before.nodes) & set(after.nodes)):
        b, a = before.nodes[n], after.nodes[n]
        if list(b["center"]) == list(a["center"]) and b.get("radius") == a.get("radius") \
                and b.get("count") == a.get("count"):
            continue
        moved.append({"id": n, "shift_m": _shift(b["center"], a["center"]),
                      "center": _pair(list(b["center"]), list(a["center"])),
                      "radius": _pair(b.get("radius"), a.get("radius")),
                      "count": _pair(b.get("count"), a.get("count"))})
    out["areas"] = {
        "added": [_area(n, after.nodes[n]) for n in sorted(set(after.nodes) - set(before.nodes))],
        "removed": [_area(n, before.nodes[n]) for n in sorted(set(before.nodes) - set(after.nodes))],
        "moved": moved}
    eb = {(u, v, k): d for u, v, k, d in before.edges(keys=True, data=True)}
    ea = {(u, v, k): d for u, v, k, d in after.edges(keys=True, data=True)}
    changed = []
    for e in sorted(set(eb) & set(ea)):
        b, a = eb[e], ea[e]
        fields = {f: _pair(b.get(f), a.get(f)) for f in EDGE_FIELDS if b.get(f) != a.get(f)}
        if fields or b.get("count") != a.get("count"):
            changed.append({"source": e[0], "target": e[1], "key": e[2], "object": a.get("object"),
                            "count": _pair(b.get("count"), a.get("count")), "fields": fields})
    out["edges"] = {"added": [_edge(*e, ea[e]) for e in sorted(set(ea) - set(eb))],
                    "removed": [_edge(*e, eb[e]) for e in sorted(set(eb) - set(ea))],
                    "changed": changed}
    return out


def is_empty(diff: Mapping[str, Any]) -> bool:
    """Whether a :func:`diff_maps` result names no difference at all."""
    return (all(diff[n]["before"] == diff[n]["after"] for n in ("actions", "unassigned_actions"))
            and not diff["objects"] and not any(diff["areas"].values())
            and not any(diff["edges"].values()))


# ----------------------------------------------------------------- the causes


def cause_of(kind: str, changes: Mapping[str, Any], action: tuple[str, float] | None) -> \
        dict[str, Any] | None:
    """What caused a revision, for ``revisions``.

    Parameters
    ----------
    kind : str
    changes : mapping
        The revision's change record.
    action : (object, t_start) or None
        The action whose learning step wrote the revision (``t_start`` in s,
        recording clock).

    Returns
    -------
    dict or None
        ``{"object", "t_start"}`` of the action (with ``hypothesis`` for a
        ``hypothesis_confirmed`` revision); ``{"object"}`` for a registration;
        ``{"reverted_to": N}`` for a revert; ``{"transferred_from": scene,
        "revision": N}`` for a transfer; ``None`` when nothing is known.
    """
    out: dict[str, Any] = {}
    if action is not None:
        out = {"object": action[0], "t_start": action[1]}
    if kind == "hypothesis_confirmed" and changes.get("hypothesis") is not None:
        out["hypothesis"] = changes["hypothesis"]
    elif kind == "reverted":
        out["reverted_to"] = changes.get("reverted_to")
    elif kind == "transferred":
        source = dict(changes.get("transferred_from") or {})
        out = {"transferred_from": source.get("scene"), "revision": source.get("revision")}
    elif kind == "object_registered" and not out and changes.get("objects"):
        out["object"] = next(iter(changes["objects"]))
    return out or None


# ------------------------------------------------------------------ reverting


def check_target(scene: str, revisions: Sequence[RevisionRow], target: int) -> None:
    """Refuse a revert target that is not the state after a whole learning step.

    Parameters
    ----------
    scene : str
    revisions : sequence of RevisionRow
        The scene's revisions ``1..head`` in order.
    target : int

    Raises
    ------
    ConfigurationError
        ``target`` is outside ``1 .. head - 1``, or another revision of its
        learning step follows it (the message names the revisions to revert
        to instead).
    """
    head = revisions[-1].number if revisions else 0
    if not 1 <= target <= head - 1:
        raise ConfigurationError(f"scene {scene!r}: cannot revert to revision {target}: give a "
                                 f"revision in 1..{head - 1} (the head is {head})"
                                 if head > 1 else f"scene {scene!r}: cannot revert to revision "
                                 f"{target}: the scene has {head} revision(s), nothing to revert")
    action_id = revisions[target - 1].action_id
    if action_id is None:
        return
    step = [r.number for r in revisions if r.action_id == action_id]
    if max(step) > target:
        raise ConfigurationError(
            f"scene {scene!r}: revision {target} is in the middle of the learning step of one "
            f"action (revisions {min(step)}..{max(step)}); revert to {min(step) - 1} (before the "
            f"action) or {max(step)} (after it)")


def effective_steps(revisions: Iterable[RevisionRow], target: int) -> list[Step]:
    """The registrations and actions effective right after revision ``target``, in order.

    Parameters
    ----------
    revisions : iterable of RevisionRow
        The scene's revisions in increasing order (those after ``target`` are
        not read).
    target : int

    Returns
    -------
    list of Step
    """
    # Each revision's sequence is a cell (previous cell, step): a revert shares its target's.
    cells: dict[int, tuple[Any, Step] | None] = {0: None}
    cell: tuple[Any, Step] | None = None
    for r in revisions:
        if r.number > target:
            break
        if r.kind == "reverted":
            cell = cells[int(r.changes["reverted_to"])]
        elif r.kind == "transferred":  # the scene's knowledge starts from the seed
            cell = (None, Step(r.number, seed=dict(r.changes["seed"])))
        elif r.kind == "object_registered":
            name = next(iter(r.changes.get("objects") or {}))
            cell = (cell, Step(r.number, object=name,
                               registered=dict(r.changes.get("registered") or {})))
        elif r.kind == "action":
            cell = (cell, Step(r.number, action_id=r.action_id))
        cells[r.number] = cell
    steps: list[Step] = []
    node = cells.get(target, cell)
    while node is not None:
        node, step = node
        steps.append(step)
    return steps[::-1]


@dataclass
class Relearned:
    """A scene's knowledge rebuilt from its effective steps.

    Attributes
    ----------
    knowledge : SceneKnowledge
    records : dict of int to ActionRecord
        Per action row id, the record as learned, with its areas as they are
        at the end (a later split may have moved an end).
    hypotheses : dict of str to Hypothesis
        Every hypothesis the steps opened, in its last status, numbered as the
        store numbered it (``opened_revision``, ``revision``).
    """

    knowledge: SceneKnowledge
    records: dict[int, ActionRecord] = field(default_factory=dict)
    hypotheses: dict[str, Hypothesis] = field(default_factory=dict)


def relearn(scene: str, preset: Preset, steps: Sequence[Step], actions: Mapping[int, ActionRecord],
            revisions: Mapping[int, int], priors: PriorLookup | None,
            fallback: Mapping[str, tuple[str | None, str | None]],
            confirmed_at: Mapping[tuple[int, str], int]) -> Relearned:
    """Learn effective steps into a fresh knowledge, as the store learned them.

    Parameters
    ----------
    scene : str
    preset : Preset
    steps : sequence of Step
        From :func:`effective_steps`.
    actions : mapping of int to ActionRecord
        Per action row id, the action as stored (areas and acceleration class
        are assigned again).
    revisions : mapping of int to int
        Per action row id, its action revision.
    priors : callable or None
        :data:`knowledge.pipeline.learning.PriorLookup` (the Atlas's).
    fallback : mapping of str to (class, grasp)
        What an object was registered with when its registration revision
        does not say (stored before migration 0003).
    confirmed_at : mapping of (action id, hypothesis id) to int
        The ``hypothesis_confirmed`` revisions, to number the hypotheses.

    Returns
    -------
    Relearned
    """
    from knowledge.maps.scene_knowledge import SceneKnowledge  # the learner, where it learns
    from knowledge.pipeline.learning import ActionHistory, register_object

    k = SceneKnowledge(scene, preset)
    if steps and steps[0].seed is not None:
        k = knowledge_from_seed(scene, preset, steps[0].seed)
        steps = steps[1:]
    history = ActionHistory()
    out = Relearned(k)
    learned: list[tuple[int, KnowledgeUpdate]] = []
    for step in steps:
        if step.object is not None:
            cls, grasp = fallback.get(step.object, (None, None))
            lookup = priors
            if step.registered:
                cls, grasp = step.registered.get("class"), step.registered.get("grasp")
                if "prior" in step.registered:  # the prior it was registered with, as it was
                    lookup = _stored_prior(step.registered["prior"])
            register_object(k, step.object, cls, grasp, lookup)
            if step.registered.get("provenance"):
                k.container(step.object).provenance = str(step.registered["provenance"])
            continue
        assert step.action_id is not None
        update = k.learn(actions[step.action_id], history=history)
        history.reassign(update.reassigned)
        assert update.record is not None
        history.add(update.record)
        learned.append((step.action_id, update))
    for (action_id, _), record in zip(learned, history.records()):
        out.records[action_id] = record
    for action_id, update in learned:
        number = revisions[action_id]
        for h in update.hypotheses:
            opened = out.hypotheses[h.id].opened_revision if h.id in out.hypotheses else None
            at = confirmed_at.get((action_id, h.id), number) if h.status == "confirmed" else number
            h = replace(h, opened_revision=opened if opened is not None else h.opened_revision)
            out.hypotheses[h.id] = h.with_revision(at)
    return out


def _stored_prior(record: Mapping[str, Any] | None) -> PriorLookup:
    """A :data:`~knowledge.pipeline.learning.PriorLookup` giving the prior of a registration record."""
    from knowledge.maps.handling_prior import HandlingPrior

    prior = None if record is None else HandlingPrior.from_dict(dict(record))
    return lambda class_name, grasp: prior


def seed_state(k: SceneKnowledge) -> dict[str, Any]:
    """The whole learner state of ``k`` (JSON-safe): what a ``transferred`` revision keeps as ``"seed"``.

    Returns
    -------
    dict
        ``areas`` (:meth:`OnlineLocationAreas.to_dict`, with the areas'
        records), ``acceleration``, ``containers`` (:meth:`ObjectContainer.to_dict`
        records), ``edges`` (edge attribute records), ``aliases``,
        ``n_actions``, ``unassigned_actions`` and ``surprise``; the inverse is
        :func:`knowledge_from_seed`.
    """
    from knowledge.maps.export import jsonable

    return jsonable({
        "areas": k.areas.to_dict(), "acceleration": k.acceleration.to_dict(),
        "containers": [c.to_dict() for c in k.containers.values()],
        "edges": [k.edge_data(e) for e in k.graph.edges(keys=True)],
        "aliases": dict(k.aliases), "n_actions": int(k.n_actions),
        "unassigned_actions": int(k.graph.graph.get("unassigned_actions", 0)),
        "surprise": k.surprise_state()})


def knowledge_from_seed(scene: str, preset: Preset, seed: Mapping[str, Any]) -> SceneKnowledge:
    """The knowledge a :func:`seed_state` record describes (of scene ``scene``)."""
    from knowledge.maps.scene_knowledge import SceneKnowledge

    return SceneKnowledge.from_state(
        scene, preset, areas_state=seed.get("areas"), acceleration_state=seed.get("acceleration"),
        containers=seed.get("containers") or [], edges=seed.get("edges") or [],
        n_actions=int(seed.get("n_actions", 0)),
        unassigned_actions=int(seed.get("unassigned_actions", 0)), aliases=seed.get("aliases"),
        surprise_state=seed.get("surprise"))


def whole_map_changes(k: SceneKnowledge, areas: Iterable[str], edges: Iterable[EdgeId],
                      objects: Iterable[str]) -> dict[str, Any]:
    """A change record holding the whole map of ``k`` (a revert's, a transfer's).

    Parameters
    ----------
    k : SceneKnowledge
    areas, edges, objects : iterable
        The head's active area ids, edges and known objects before: those
        ``k`` does not have are set to ``null`` (areas, objects) or removed
        (edges). Empty for a new scene.

    Returns
    -------
    dict
        Folded after the head's revisions (:func:`~knowledge.maps.revisions.map_as_of`),
        gives the map of ``k``.
    """
    ids = [a.id for a in k.areas.areas_]
    mine = sorted(k.graph.edges(keys=True))
    return {
        "areas": {**{a: None for a in sorted(set(areas) - set(ids))},
                  **{a: area_summary(k.areas.area(a)) for a in ids}},
        "edges": [{"source": s, "target": t, "key": key, "removed": True}
                  for s, t, key in sorted(set(edges) - set(mine))]
        + [edge_summary(s, t, key, k.edge_data((s, t, key))) for s, t, key in mine],
        "objects": {**{n: None for n in sorted(set(objects) - set(k.containers))},
                    **{n: object_summary(c) for n, c in k.containers.items()}},
        "actions": int(k.n_actions),
        "unassigned_actions": int(k.graph.graph.get("unassigned_actions", 0)),
    }


def revert_changes(k: SceneKnowledge, target: int, areas: Iterable[str], edges: Iterable[EdgeId],
                   objects: Iterable[str]) -> dict[str, Any]:
    """The change record of a ``reverted`` revision: the whole map of ``k``.

    Parameters
    ----------
    k : SceneKnowledge
        The knowledge re-learned for revision ``target``.
    target : int
    areas, edges, objects : iterable
        The head's active area ids, edges and known objects before the revert:
        those ``k`` does not have are set to ``null`` (areas, objects) or
        removed (edges).

    Returns
    -------
    dict
        Folded after the head's revisions (:func:`~knowledge.maps.revisions.map_as_of`), gives the map of ``k``.
    """
    return {**whole_map_changes(k, areas, edges, objects), "reverted_to": int(target)}


def transfer_changes(k: SceneKnowledge, source: str, source_revision: int,
                     match: Mapping[str, Any]) -> dict[str, Any]:
    """The change record of a ``transferred`` revision (the first of a new scene).

    Parameters
    ----------
    k : SceneKnowledge
        The new scene's seeded knowledge.
    source : str
        The scene it was transferred from.
    source_revision : int
        That scene's head revision it was read at.
    match : mapping
        The surface match (``SurfaceMatch.to_json_dict()``).

    Returns
    -------
    dict
        The whole map of ``k`` (:func:`whole_map_changes`), ``transferred_from``
        (``{"scene", "revision", "score", "transform"}``) and ``seed``
        (:func:`seed_state`: what a revert re-learns from).
    """
    return {**whole_map_changes(k, (), (), ()),
            "transferred_from": {"scene": source, "revision": int(source_revision),
                                 "score": match.get("score"), "transform": match.get("transform")},
            "seed": seed_state(k)}

