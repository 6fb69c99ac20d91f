"""The explored knowledge of one scene, learned action by action.

:class:`SceneKnowledge` is the learning core of the Working Memory (paper
Section I: "the explored representation of the current scene"). It holds

* the scene's Location Areas, clustered online (:class:`OnlineLocationAreas`):
  every start and end position moves its area, creates one, or makes areas
  split or fuse;
* the acceleration classes, learned as a bounded streaming sketch
  (:class:`StreamingAccelerationClasses`);
* one Object Container per object (:class:`ObjectContainer`), seeded with the
  Atlas priors of its class when it is registered;
* the Functionality Map (a ``networkx.MultiDiGraph``, see
  :mod:`knowledge.maps.functionality_map`).

:meth:`SceneKnowledge.learn` takes one classified action (an
:class:`ActionRecord` whose areas and acceleration class are not yet set) and
returns a :class:`KnowledgeUpdate` naming exactly what changed, so that a store
writes only those rows: the cost of an action does not grow with the number of
earlier actions. Everything here is bounded in size by the scene's map, not by
its history, and serialises to plain JSON.

Location Areas change structure as evidence grows; each change comes with the
state it left (:class:`StructuralChange`), for a revision of its own:

* **created** -- an end of the action lies in no known area;
* **fused** -- two areas came together, or are close and share their
  connection properties; the retired id's edges are folded into the kept
  area's and :attr:`SceneKnowledge.aliases` remembers where it went;
* **split** -- an area's recent points form two places. The one step that
  looks back: given the earlier actions of the area (a :data:`History`, which
  the Working Memory answers from its action rows), its connections are
  recounted, each end going to the part it lies in, and the actions whose end
  moved to the new part are reported (``KnowledgeUpdate.reassigned``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import networkx as nx
import numpy as np

from knowledge.acceleration_classes.streaming import StreamingAccelerationClasses
from knowledge.areas.online import AreaEvent, OnlineLocationAreas
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.formatting import plain
from knowledge.maps.functionality_map import (
    add_area,
    area_signatures,
    check_action,
    count_connection,
    count_in_edge,
    map_from_state,
    new_functionality_map,
    relabel_area,
    with_map_attributes,
)
from knowledge.maps.handling_prior import HandlingPrior
from knowledge.maps.object_container import ObjectContainer
from knowledge.maps.revisions import area_summary, edge_summary
from knowledge.records.action import ActionRecord
from knowledge.surprise.events import Hypothesis, SurpriseEvent
from knowledge.surprise.hypotheses import HypothesisTracker
from knowledge.surprise.predictive import judge_action

if TYPE_CHECKING:  # the preset only supplies parameters; pipeline imports maps, not back
    from knowledge.pipeline.presets import Preset

logger = logging.getLogger(__name__)

#: An edge of the map: (source area, target area, key ``"object|grasp"``).
EdgeId = tuple[str, str, str]

#: Earlier actions whose start or end area is one of the given ids, as
#: ``(reference, record)`` pairs: the record as stored (area ids of that time or
#: of the last split, positions in metres), the reference an opaque handle the
#: caller uses to find the action again. Used to divide an area's connections
#: when it splits; a store answers it from its action rows.
History = Callable[[set[str]], Iterable[tuple[Any, ActionRecord]]]


@dataclass(frozen=True)
class StructuralChange:
    """One structural change of the Location Areas, with the state it left.

    Attributes
    ----------
    event : AreaEvent
        ``created``, ``fused`` or ``split``.
    changes : dict
        A revision change record (:mod:`knowledge.maps.revisions`) of what the
        change touched, taken right when it happened: the areas' after-state
        (``None`` for a retired area) and the edges it relabelled or recounted.
    after_action : bool
        It happened after the action was counted (a fusion by connection
        properties), so its revision follows the action's.
    """

    event: AreaEvent
    changes: dict[str, Any]
    after_action: bool = False


@dataclass
class KnowledgeUpdate:
    """What one learned action (or one registration) changed.

    Attributes
    ----------
    record : ActionRecord or None
        The action with ``start_area``, ``end_area`` and ``acceleration_class``
        set (``None`` for a registration).
    area_events : list of AreaEvent
        Structural and metric changes of Location Areas, in the order they happened.
    structural : list of StructuralChange
        The structural ones (areas created, fused, split) with their change records.
    areas_changed : set of str
        Active areas whose state changed (created, moved, fused into, split).
    areas_retired : dict of str to str
        Area ids that no longer exist -> the id they were fused into.
    edges_changed : set of EdgeId
        Edges created or updated.
    edges_removed : set of EdgeId
        Edges that no longer exist (folded into others by a fusion).
    objects_changed : set of str
        Objects whose Object Container changed.
    reassigned : list of (reference, field, area)
        Earlier actions whose end now lies in another area after a split:
        the :data:`History` reference, ``"start_area"`` or ``"end_area"``, and
        the new id. A store writes them back, so that every stored action's
        area (through :attr:`SceneKnowledge.aliases`) is the one it is counted in.
    surprises : list of SurpriseEvent
        What the action did that the knowledge did not expect (judged before it
        was learned; :mod:`knowledge.surprise`).
    hypotheses : list of Hypothesis
        Hypotheses whose status changed at this action (opened, confirmed,
        refuted), ``revision`` not yet set (a store numbers them).
    """

    record: ActionRecord | None = None
    area_events: list[AreaEvent] = field(default_factory=list)
    structural: list[StructuralChange] = field(default_factory=list)
    areas_changed: set[str] = field(default_factory=set)
    areas_retired: dict[str, str] = field(default_factory=dict)
    edges_changed: set[EdgeId] = field(default_factory=set)
    edges_removed: set[EdgeId] = field(default_factory=set)
    objects_changed: set[str] = field(default_factory=set)
    reassigned: list[tuple[Any, str, str]] = field(default_factory=list)
    surprises: list[SurpriseEvent] = field(default_factory=list)
    hypotheses: list[Hypothesis] = field(default_factory=list)

    @property
    def confirmed(self) -> list[Hypothesis]:
        """The hypotheses confirmed at this action: each is a revision of its own."""
        return [h for h in self.hypotheses if h.status == "confirmed"]


def online_area_params(preset: Preset) -> dict[str, Any]:
    """Hyper-parameters of :class:`OnlineLocationAreas` from a preset's area parameters."""
    p = preset.location_areas.model_params()
    keys = ("cluster_distance_m", "fuse_distance_m", "min_radius_m", "assign_margin_m",
            "n_sigma", "metric")
    return {k: p[k] for k in keys if k in p}


class SceneKnowledge:
    """Incrementally learned knowledge of one scene.

    Parameters
    ----------
    scene : str
        Scene id.
    preset : Preset
        Supplies the Location Area and acceleration-class parameters.

    Attributes
    ----------
    areas : OnlineLocationAreas
    acceleration : StreamingAccelerationClasses
    containers : dict of str to ObjectContainer
    graph : networkx.MultiDiGraph
        The Functionality Map; nodes are the active areas.
    n_actions : int
        Actions learned.
    aliases : dict of str to str
        Retired area id -> the id it was fused into (follow the chain with
        :meth:`current_area`); stored actions keep the ids of their time.
    """

    def __init__(self, scene: str, preset: Preset):
        self.scene = scene
        self.preset = preset
        self.areas = OnlineLocationAreas(**online_area_params(preset))
        self.acceleration = StreamingAccelerationClasses(preset.acceleration.n_classes)
        self.containers: dict[str, ObjectContainer] = {}
        self.graph = new_functionality_map(scene)
        self.n_actions = 0
        self.aliases: dict[str, str] = {}
        self.hypotheses = HypothesisTracker(preset.surprise)

    def current_area(self, area: str | None) -> str | None:
        """The id an area goes by now (following fusions); ``None`` stays ``None``."""
        seen: set[str] = set()
        while area in self.aliases and area not in seen:
            seen.add(area)
            area = self.aliases[area]
        return area

    # ---------------------------------------------------------- registration
    def register_object(self, name: str, *, class_name: str | None = None, state: str = "default",
                        prior: HandlingPrior | None = None) -> KnowledgeUpdate:
        """Give an object its Object Container, seeded with ``prior`` when known.

        Raises
        ------
        ConfigurationError
            The object is already registered.
        """
        if name in self.containers:
            raise ConfigurationError(f"scene {self.scene!r}: object {name!r} is already registered")
        container = ObjectContainer(name, class_name, state,
                                    n_acceleration_classes=self.preset.acceleration.n_classes)
        if prior is not None:
            container.set_prior(prior)
        self.containers[name] = container
        return KnowledgeUpdate(objects_changed={name})

    # --------------------------------------------------------------- learning
    def learn(self, action: ActionRecord, history: History | None = None) -> KnowledgeUpdate:
        """Learn one action: areas, acceleration class, Object Container and map edge.

        Parameters
        ----------
        action : ActionRecord
            Classified (mode, path, rotation, max_acceleration, pickup_speed,
            positions set); its areas and acceleration class are assigned here.
            An object not yet registered is registered without a prior.
        history : callable, optional
            Earlier actions by area (:data:`History`). When an area splits, the
            connections of the area are recounted from these, each end going to
            the part it lies in; without it they stay with the part that keeps
            the id.

        Returns
        -------
        KnowledgeUpdate

        Raises
        ------
        ConfigurationError, TrajectoryError
            A malformed action, found before anything is changed.
        """
        update = KnowledgeUpdate()
        # Validate everything before touching any state.
        check_action(action)
        ObjectContainer(action.object).add(replace(action, class_name=None, acceleration_class=None))
        for name, point in (("start_position", action.start_position),
                            ("end_position", action.end_position)):
            p = np.asarray(point, dtype=float)
            if p.shape != (3,) or not np.isfinite(p).all():
                raise ConfigurationError(f"{action.describe()}: field {name!r} expected 3 finite "
                                         f"numbers (m), got {plain(point)}")
        if action.object not in self.containers:
            update.objects_changed |= self.register_object(action.object,
                                                           class_name=action.class_name).objects_changed
        judgement = None
        if self.preset.surprise.enabled:  # what was expected, before anything is learned
            container = self.hypotheses.expectation(self.containers[action.object])
            judgement = judge_action(action, container if container.n_actions or container.prior
                                     else None, self.areas, self.current_area, self.preset.surprise)

        added_to: list[str] = []
        for point in (action.start_position, action.end_position):
            events = self.areas.add_point(np.asarray(point, dtype=float))
            added_to.append(events[0].area)
            self._apply_area_events(events, update, history)
        start, end = (self.current_area(a) for a in added_to)
        start = self.areas.assign(np.asarray(action.start_position, float)) or start
        end = self.areas.assign(np.asarray(action.end_position, float)) or end

        self.acceleration.partial_fit(float(action.max_acceleration))
        acc_class = int(self.acceleration.predict(float(action.max_acceleration)))
        record = replace(action, start_area=start, end_area=end, acceleration_class=acc_class)
        container = self.containers[action.object]
        if record.class_name is None:
            record = replace(record, class_name=container.class_name)
        edge = count_connection(self.graph, record)
        if edge is not None:
            update.edges_changed.add(edge)
        self.n_actions += 1
        self._judge(record, judgement, update)
        update.objects_changed.add(action.object)

        # Fuse close areas with equal connection properties (paper II-C-2a).
        touched = [self.areas.area(a) for a in {start, end} if a is not None]
        near = {a.id for a in self.areas.areas_ for t in touched if a.id != t.id
                and np.linalg.norm(a.center - t.center) < self.areas.fuse_distance_m}
        if near:
            near |= {t.id for t in touched}
            signatures = area_signatures(self.graph, near)
            events = self.areas.fuse_by_signature({a: signatures[a] for a in near if a in signatures})
            self._apply_area_events(events, update, history, after_action=True)
            if update.areas_retired:
                record = replace(record, start_area=self.current_area(record.start_area),
                                 end_area=self.current_area(record.end_area))
        update.record = replace(record, surprises=[e.to_json_dict() for e in update.surprises],
                                hypotheses=[h.to_json_dict() for h in update.hypotheses])
        touched_edges = update.edges_changed | update.edges_removed
        update.edges_changed = {e for e in touched_edges if self.graph.has_edge(*e)}
        update.edges_removed = touched_edges - update.edges_changed
        return update

    def _judge(self, record: ActionRecord, judgement, update: KnowledgeUpdate) -> None:
        """Surprises and hypotheses of a learned action; its Object Container counts it (or holds it)."""
        if judgement is None:
            self.containers[record.object].add(record)
            return
        resolution = self.hypotheses.observe(record, judgement, self.containers, self.current_area)
        for r in resolution.to_container:
            self.containers[record.object].add(r)
        update.surprises = resolution.surprises
        update.hypotheses = resolution.changed

    def actions_of(self, name: str) -> int:
        """Actions learned on object ``name``: in its containers of every state and held by a hypothesis."""
        h = self.hypotheses
        return (self.container(name).n_actions + len(h.held.get(name, ()))
                + sum(c.n_actions for c in h.kept.get(name, {}).values()))

    def surprise_state(self) -> dict[str, Any]:
        """The hypotheses' state (JSON-safe): open ones, held actions, containers of other states."""
        return self.hypotheses.to_dict()

    def _areas_state(self, *ids: str | None) -> dict[str, Any]:
        return {i: area_summary(self.areas.area(i)) for i in ids
                if i is not None and self.areas.has_area(i)}

    def _edges_state(self, edges: Iterable[EdgeId]) -> list[dict[str, Any]]:
        out = []
        for e in sorted(set(edges)):
            if self.graph.has_edge(*e):
                out.append(edge_summary(*e, self.graph.edges[e]))
            else:
                out.append({"source": e[0], "target": e[1], "key": e[2], "removed": True})
        return out

    def _apply_area_events(self, events: Iterable[AreaEvent], update: KnowledgeUpdate,
                           history: History | None, *, after_action: bool = False) -> None:
        for ev in events:
            update.area_events.append(ev)
            if ev.kind == "fused":
                kept, retired = ev.area, ev.other
                if self.areas.has_area(kept):  # else fused on into another, later in this step
                    add_area(self.graph, self.areas.area(kept))
                touched: list[EdgeId] = []
                if retired in self.graph:
                    if kept not in self.graph:  # never shown as a node: take over the retired one's
                        self.graph.add_node(kept, **{**self.graph.nodes[retired], "id": kept})
                    removed, changed = relabel_area(self.graph, retired, kept)
                    touched = [*removed, *changed]
                    update.edges_removed |= set(removed)
                    update.edges_changed |= set(changed)
                update.areas_retired[retired] = kept
                self.aliases[retired] = kept
                update.areas_changed.discard(retired)
                update.areas_changed.add(kept)
                update.structural.append(StructuralChange(
                    ev, {"areas": {retired: None, **self._areas_state(kept)},
                         "edges": self._edges_state(touched)}, after_action))
                logger.info("scene %s: Location Area %s fused into %s", self.scene, retired, kept)
                continue
            ids = [ev.area] + ([ev.other] if ev.kind == "split" and ev.other else [])
            for i in ids:
                if not self.areas.has_area(i):  # fused away later in the same step
                    continue
                add_area(self.graph, self.areas.area(i))
                update.areas_changed.add(i)
            if ev.kind == "created" and self.areas.has_area(ev.area):
                update.structural.append(StructuralChange(
                    ev, {"areas": self._areas_state(ev.area)}, after_action))
            elif ev.kind == "split":
                logger.info("scene %s: Location Area %s split off %s", self.scene, ev.area, ev.other)
                touched = []
                if history is not None and self.areas.has_area(ev.area) \
                        and self.areas.has_area(ev.other):
                    touched = self._divide_connections(ev.area, ev.other, history, update)
                update.structural.append(StructuralChange(
                    ev, {"areas": self._areas_state(ev.area, ev.other),
                         "edges": self._edges_state(touched)}, after_action))

    def _divide_connections(self, kept: str, new: str, history: History,
                            update: KnowledgeUpdate) -> list[EdgeId]:
        """Recount the connections of a split area from the earlier actions that touch it.

        Returns the edges removed or recounted.
        """
        names = {kept} | {a for a in self.aliases if self.current_area(a) == kept}
        G = self.graph
        old = [(u, v, k) for u, v, k in G.edges(keys=True) if kept in (u, v) or new in (u, v)]
        for e in old:
            G.remove_edge(*e)
        index = {a.id: i for i, a in enumerate(self.areas.areas_)}
        parts = [index[kept], index[new]]

        def where(area: str | None, position) -> str | None:
            area = self.current_area(area)
            if area != kept:
                return area
            q = self.areas.normalized_distance(np.asarray(position, dtype=float))
            return (kept, new)[int(np.argmin(q[parts]))]

        recounted = set()
        for ref, a in history(names):
            s = where(a.start_area, a.start_position)
            t = where(a.end_area, a.end_position)
            for name, stored, now in (("start_area", a.start_area, s), ("end_area", a.end_area, t)):
                if now == new and self.current_area(stored) != new:
                    update.reassigned.append((ref, name, new))
            if s is None or t is None or s not in G or t not in G:
                continue
            recounted.add(count_in_edge(G, replace(a, start_area=s, end_area=t)))
        update.edges_removed |= set(old)
        update.edges_changed |= recounted
        logger.info("scene %s: recounted %d connection(s) of %s and %s after the split",
                    self.scene, len(recounted), kept, new)
        return sorted(set(old) | recounted)

    # ---------------------------------------------------------------- export
    def functionality_map(self, revision: int | None = None) -> nx.MultiDiGraph:
        """A copy of the map with the contract's graph attributes filled in.

        Graph attributes: ``scene``, ``revision``, ``actions``,
        ``unassigned_actions`` and ``objects`` (per object the container's record).
        """
        G = self.graph.copy()
        G.graph = dict(self.graph.graph)
        G.graph["actions"] = self.n_actions
        return with_map_attributes(G, self.scene, revision, self.containers.values())

    def container(self, name: str) -> ObjectContainer:
        """The Object Container of ``name``.

        Raises
        ------
        UnknownNameError
            No such object in the scene.
        """
        try:
            return self.containers[name]
        except KeyError:
            raise UnknownNameError(
                f"scene {self.scene!r} has no object {name!r}; known: "
                f"{', '.join(sorted(self.containers)) or 'none'}") from None

    def edge_data(self, edge: EdgeId) -> dict[str, Any]:
        """Attributes of one edge of the map (detached copy)."""
        s, t, k = edge
        return dict(self.graph.edges[s, t, k])

    @classmethod
    def from_state(cls, scene: str, preset: Preset, *, areas_state: Mapping[str, Any] | None,
                   acceleration_state: Mapping[str, Any] | None,
                   containers: Iterable[Mapping[str, Any]], edges: Iterable[Mapping[str, Any]],
                   n_actions: int, unassigned_actions: int = 0,
                   aliases: Mapping[str, str] | None = None,
                   surprise_state: Mapping[str, Any] | None = None) -> SceneKnowledge:
        """Rebuild the knowledge from stored parts (the inverse of the store's writes).

        Parameters
        ----------
        areas_state : mapping or None
            :meth:`OnlineLocationAreas.to_dict` record (``None``: no area yet).
        acceleration_state : mapping or None
            :meth:`StreamingAccelerationClasses.to_dict` record.
        containers : iterable of mapping
            :meth:`ObjectContainer.to_dict` records.
        edges : iterable of mapping
            Edge attribute records (with ``source``, ``target``, ``object``, ``grasp``).
        n_actions, unassigned_actions : int
        aliases : mapping of str to str, optional
            Retired area id -> id it was fused into.
        surprise_state : mapping, optional
            :meth:`surprise_state` record (``None``: no hypothesis yet).
        """
        k = cls(scene, preset)
        if areas_state is not None:
            k.areas = OnlineLocationAreas.from_dict(areas_state)
        if acceleration_state is not None:
            k.acceleration = StreamingAccelerationClasses.from_dict(acceleration_state)
        k.graph = map_from_state(scene, k.areas.areas_, edges, n_actions=n_actions,
                                 unassigned_actions=unassigned_actions)
        for d in containers:
            c = ObjectContainer.from_dict(d)
            k.containers[c.object] = c
        k.n_actions = int(n_actions)
        k.aliases = {str(a): str(b) for a, b in dict(aliases or {}).items()}
        k.hypotheses = HypothesisTracker.from_dict(surprise_state, preset.surprise)
        return k
