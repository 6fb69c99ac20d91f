"""The planner's query API: how to move an object of a scene, from what the memory learned.

:meth:`working_memory.store.WorkingMemory.query` answers a planner's question
"how do I move object O (from area A, or from where it stands; to area B)?"
with a :class:`PlannerAnswer`, the contract of ``docs/json.md`` ("The
planner's answer"). Every figure comes from the scene's knowledge as stored:

* **mode** -- the surprise predictor's push probability
  (:func:`knowledge.surprise.predictive.push_probability`: connection within
  object within scene; an answer from the class alone leaves the scene level
  out). With ``to_area`` it is the connection's (``to_area`` alone: averaged
  over the starts the object came to it from, by their counts); with only a
  start area it is averaged over where the object goes from there (the
  targets below, a new place counting with the object's own rate); without a
  start the object's. As in the predictor, only actions that start and end at
  one height say how often an object is pushed: a target on another support
  (higher or lower than the start by more than
  :data:`~knowledge.maps.object_container.LEVEL_TOLERANCE`) is a lift, whatever
  the object's habit on its level connections. ``mode`` is the more probable
  one (``lift`` on a tie), ``mode_probability`` its probability.
* **max_acceleration** -- the limit a planner should respect, m/s²: the
  Object Container's ``acceleration_limit`` (the Atlas or class prior blended
  with the ``acceleration_quantile`` quantile of the observed peaks). With
  ``to_area``, when observed actions of the object's current state took that
  edge, the same rule over those actions' peaks alone.
* **allow_rotation** -- the Object Container's (object-centric, not narrowed
  by an edge); ``rotation_probability`` is the surprise predictor's
  probability that the next action tilts the object (the Atlas states'
  mixture, weighted by how well each explains the evidence).
* **targets** -- the posterior predictive of the end area from the start
  area (the surprise predictor's target distribution,
  :mod:`knowledge.surprise.predictive`), every known area with its
  probability and centre, most probable first; they sum to ``1 - p_new``
  (the rest is "a place in no known area").
* **pickup_speed_limit**, **grasp** -- the largest observed pick-up speed and
  the most used grasp over the object's map edges (from ``from_area``, to
  ``to_area`` where given); ``approach_vector`` is the Atlas's for the grasp.
* **evidence** -- actions of the object observed in this scene that the
  answer rests on (pseudo-observations carried over by a transfer are not
  counted; ``transferred_actions`` says how many of those there are).

**Objects without evidence.** An object of the scene with no observed and no
transferred action is answered from its class: the class knowledge the memory
pooled in the other scenes (:mod:`knowledge.transfer.class_knowledge`, as a
new object of the class would be registered now), else the Atlas prior, with
``evidence: 0`` and ``provenance`` ``"class"`` or ``"atlas"``. An object the
scene does not know, an unknown scene or area, and an object that has neither
evidence nor an Atlas class are errors (one line), never a guess.

**Warm answers and revisions.** The first query of a scene reads its
knowledge in one read-only transaction, in one statement (the scene's row,
areas, Object Containers, map edges; the edge accelerations only at the first
``to_area`` query; compiled once per process and database dialect, so a newly
opened memory does not compile it again) and keeps it in the process; every answer is then computed once per question and served from
memory. Each answer names the ``revision`` it reflects. A query checks the
scene's head revision in the store (one indexed ``SELECT``) when the last
check of that scene is older than ``max_age_s`` (default
:data:`DEFAULT_MAX_AGE_S` = 0.1 s), and at once when the same
:class:`~working_memory.store.WorkingMemory` has written the scene since; a
newer revision -- another writer's, or a revert -- makes it reload the scene.
So an answer reflects the store as of at most ``max_age_s`` ago; a planner
that must see every revision can pass ``max_age_s=0`` (a revision check per
call, some 50-100 µs on SQLite). Class knowledge of objects without evidence
is pooled again whenever the scene is reloaded, from the class's container
records that the memory holds between calls while no scene has a new revision
(:meth:`~working_memory.store.WorkingMemory.class_prior`).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import orjson
from sqlalchemy import (
    CompoundSelect,
    Connection,
    Text,
    bindparam,
    cast,
    func,
    literal_column,
    null,
    select,
    union_all,
)
from sqlalchemy.orm import Session

from knowledge.areas.geometry import (
    LocationArea,
    area_index,
    membership_shapes,
    normalized_distances,
)
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.maps.object_container import LEVEL_TOLERANCE, ObjectContainer, level_count
from knowledge.statistics import quantile_linear
from knowledge.surprise.predictive import (
    _mixture_rate,
    _target_distribution,
    connection_concentration,
    push_probability,
    rotation_rate,
    state_weights,
)
from working_memory.models import Action, AreaRow, EdgeRow, SceneObject
from working_memory.models import Scene as SceneRow

if TYPE_CHECKING:
    from knowledge.maps.handling_prior import HandlingPrior
    from knowledge.surprise.predictive import SurpriseParams
    from working_memory.store import WorkingMemory

logger = logging.getLogger(__name__)

#: Seconds an answer may lag behind the store: the scene's head revision is
#: checked again when its last check is older (module docstring).
DEFAULT_MAX_AGE_S = 0.1
#: Where an answer's handling knowledge comes from.
ANSWER_PROVENANCES = ("observed", "transferred", "class", "atlas")


#: Fields of an area record that a query does not read: the split window (issue 8's
#: ``recent_points``, ``reservoir`` in older records), about 40 % of a scene's bytes.
_UNREAD_AREA_FIELDS = ("recent_points", "reservoir")


def _query_state(state: Any) -> Any:
    """The parts of a scene's state record that a query reads: ``{"params", "aliases", "held"}``.

    ``params`` are the online Location Areas' hyper-parameters (``None``: the
    scene has learned no area yet), ``held`` the surprise state's actions held
    by open hypotheses, per object. Where the database cannot select them (a
    dialect other than SQLite) the whole record is read and cut here.
    """
    state = dict(state or {})
    return {"params": (state.get("areas") or {}).get("params"), "aliases": state.get("aliases"),
            "held": (state.get("surprise") or {}).get("held")}


def _loads(data: str | bytes) -> Any:
    """A record's JSON text decoded: ``orjson`` (a C parser, 3-4x the standard library's).

    Doubles come out the same as with :func:`json.loads` (both round
    correctly), integers too within 64 bits (``orjson`` gives a float beyond
    that; the records hold counts, indices and revision numbers, never such an
    integer). Text ``orjson`` refuses -- ``NaN`` or ``Infinity``, which the
    standard library's encoder writes and SQLite keeps -- is decoded by
    :func:`json.loads`, as before.
    """
    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:
        return json.loads(data)


def _statement(dialect: str) -> CompoundSelect:
    """The one statement a scene is read with: its row, then its areas, objects and edges.

    Columns: kind (``s`` scene, ``a`` area, ``o`` object, ``e`` edge), row id,
    name, class (the scene's preset), grasp, record (the scene's state),
    revision (the scene's). The kinds are SQL literals, not parameters: the
    only parameter is ``name``. On SQLite the database leaves out what a query
    does not read (:func:`_query_state`, :data:`_UNREAD_AREA_FIELDS`): fewer
    bytes decoded (2.8 ms instead of 3.4 ms for a scene of the benchmark). On
    PostgreSQL its JSON functions cost more server time than the bytes save
    (0.9 ms of execution instead of 0.14 ms: ``json`` is text, parsed again by
    every operator), so the records are read whole and cut in Python; they
    come as text (a ``json`` value cast to ``text`` costs the server nothing)
    and are decoded by :func:`_loads`, not by the driver's :func:`json.loads`.
    """
    sc, ar, ob, ed = (m.__table__.c for m in (SceneRow, AreaRow, SceneObject, EdgeRow))
    scene_id = select(sc.id).where(sc.name == bindparam("name")).scalar_subquery()

    def text(constant: str) -> Any:  # an SQL string literal: the statement's only bound
        return literal_column(f"'{constant}'")  # parameter stays ``name``

    state: Any
    area: Any
    if dialect == "sqlite":  # a JSON column is text there already; the database cuts two
        state = func.json_object(
            text("params"), func.json_extract(sc.state, text("$.areas.params")),
            text("aliases"), func.json_extract(sc.state, text("$.aliases")),
            text("held"), func.json_extract(sc.state, text("$.surprise.held")))
        area = func.json_remove(ar.data, *(text(f"$.{k}") for k in _UNREAD_AREA_FIELDS))
        container, edge = ob.container, ed.data
    else:
        state, area, container, edge = (cast(c, Text) for c in (sc.state, ar.data, ob.container,
                                                               ed.data))
    return union_all(
        select(literal_column("'s'").label("kind"), sc.id, sc.name, sc.preset.label("cls"),
               null().label("grasp"), state.label("data"), sc.revision.label("revision"))
        .where(sc.name == bindparam("name")),
        select(literal_column("'a'"), ar.id, ar.label, null(), null(), area, null())
        .where(ar.scene_id == scene_id, ar.active.is_(True)),
        select(literal_column("'o'"), ob.id, ob.name, ob.class_name, ob.grasp, container,
               null()).where(ob.scene_id == scene_id, ob.active.is_(True)),
        select(literal_column("'e'"), ed.id, null(), null(), null(), edge, null())
        .where(ed.scene_id == scene_id))


#: The statement compiled once per dialect (type, paramstyle, server version): a newly opened
#: memory does not compile it again (SQLAlchemy's compiled cache belongs to one engine).
_COMPILED: dict[tuple, tuple[str, tuple[str, ...] | None]] = {}


def _autocommit(conn: Connection) -> Connection:
    """``conn``, on PostgreSQL without ``BEGIN`` and ``ROLLBACK`` round trips.

    A scene is read in one statement, which sees one snapshot of its own; the
    head check before it needs none shared with it (the read names its revision).
    SQLite's reads keep their deferred ``BEGIN``: it costs no round trip.
    """
    if conn.dialect.name == "postgresql":
        conn.execution_options(isolation_level="AUTOCOMMIT")
    return conn


def _read_scene(s: Session, name: str) -> list[tuple]:
    """The rows of :func:`_statement` for scene ``name``, records decoded (one round trip).

    Run as the driver's SQL on the session's connection: no compilation, and
    SQLAlchemy's error handling (a lost connection is retried) as for any statement.
    """
    conn = s.connection()
    dialect = conn.dialect
    key = (type(dialect), dialect.paramstyle, dialect.server_version_info)
    compiled = _COMPILED.get(key)
    if compiled is None:
        c = _statement(dialect.name).compile(dialect=dialect)
        compiled = _COMPILED[key] = (str(c), tuple(c.positiontup) if c.positional else None)
    sql, order = compiled
    params: Any = {"name": name} if order is None else tuple(name for _ in order)
    rows = [(*r[:5], _loads(r[5]) if isinstance(r[5], (str, bytes)) else r[5], r[6])
            for r in conn.exec_driver_sql(sql, params)]
    if dialect.name != "sqlite":  # the database did not cut the records
        rows = [(*r[:5], _query_state(r[5]), r[6]) if r[0] == "s" else
                (*r[:5], {k: v for k, v in r[5].items() if k not in _UNREAD_AREA_FIELDS}, r[6])
                if r[0] == "a" else r for r in rows]
    return rows


@dataclass(frozen=True)
class Target:
    """One possible end area of the move.

    Attributes
    ----------
    area : str
        Location Area id.
    probability : float
        Posterior predictive probability that the object ends there.
    center : tuple of 3 floats
        The area's centre, metres, world frame.
    """

    area: str
    probability: float
    center: tuple[float, float, float]

    def to_json_dict(self) -> dict[str, Any]:
        """``{"area", "probability", "center"}``."""
        return {"area": self.area, "probability": self.probability, "center": list(self.center)}


@dataclass(frozen=True)
class PlannerAnswer:
    """How to move one object of a scene (``docs/json.md``, "The planner's answer").

    Attributes
    ----------
    scene, object : str
    from_area : str or None
        The start area asked for (or the one ``from_position`` lies in).
    mode : {"lift", "push"}
    mode_probability : float
        Probability of ``mode``.
    max_acceleration : float
        Limit a planner should respect, m/s² (module docstring).
    allow_rotation : bool
    rotation_probability : float
        Probability that the next action tilts the object.
    pickup_speed_limit : float or None
        Largest observed pick-up speed, m/s (``None``: none observed).
    grasp : str or None
    approach_vector : tuple of 3 floats or None
        Unit approach direction of the grasp, object frame (Atlas).
    targets : tuple of Target
        Most probable first; probabilities sum to at most 1.
    evidence : int
        Actions of the object observed in the scene that the answer rests on.
    revision : int
        The scene's revision the answer reflects.
    to_area : str or None
        The end area the handling was narrowed to.
    edge_evidence : int or None
        With ``to_area``: the object's actions (in its current state) on that edge.
    class_name : str or None
    state : str
        The object's state the answer is for.
    provenance : {"observed", "transferred", "class", "atlas"}
        Where the handling knowledge comes from.
    transferred_actions : int
        Pseudo-observations carried over from another scene (not in ``evidence``).
    """

    scene: str
    object: str
    from_area: str | None
    mode: str
    mode_probability: float
    max_acceleration: float
    allow_rotation: bool
    rotation_probability: float
    pickup_speed_limit: float | None
    grasp: str | None
    approach_vector: tuple[float, float, float] | None
    targets: tuple[Target, ...]
    evidence: int
    revision: int
    to_area: str | None = None
    edge_evidence: int | None = None
    class_name: str | None = None
    state: str = "default"
    provenance: str = "observed"
    transferred_actions: int = 0

    def to_json_dict(self) -> dict[str, Any]:
        """The contract's fields in its order, then the added ones (JSON-safe)."""
        return {
            "scene": self.scene, "object": self.object, "from_area": self.from_area,
            "mode": self.mode, "mode_probability": self.mode_probability,
            "max_acceleration": self.max_acceleration, "allow_rotation": self.allow_rotation,
            "rotation_probability": self.rotation_probability,
            "pickup_speed_limit": self.pickup_speed_limit, "grasp": self.grasp,
            "approach_vector": None if self.approach_vector is None else list(self.approach_vector),
            "targets": [t.to_json_dict() for t in self.targets],
            "evidence": self.evidence, "revision": self.revision,
            "to_area": self.to_area, "edge_evidence": self.edge_evidence,
            "class": self.class_name, "state": self.state, "provenance": self.provenance,
            "transferred_actions": self.transferred_actions,
        }


@dataclass
class _SceneView:
    """One scene's knowledge as of ``revision``, held for answering."""

    name: str
    scene_id: int
    revision: int
    params: SurpriseParams
    shapes: tuple[np.ndarray, np.ndarray, np.ndarray]  # membership ellipsoids of the areas
    ids: list[str]
    centers: dict[str, tuple[float, float, float]]
    aliases: dict[str, str]
    containers: dict[str, ObjectContainer]
    specs: dict[str, tuple[str | None, str | None]]  # object -> (class, grasp) as registered
    edges: list[dict[str, Any]]
    held: dict[str, int]
    checked: float
    answers: dict[tuple, PlannerAnswer] = field(default_factory=dict)
    concentration: list[tuple[float, float]] | None = None  # of the connections' push rates
    peaks: dict[str, list[tuple[str | None, str | None, float]]] | None = None  # object -> actions

    def current_area(self, area: str | None) -> str | None:
        """The id ``area`` goes by now (following the fusions); ``None`` stays ``None``."""
        for _ in range(len(self.aliases) + 1):  # a chain is at most that long
            if area not in self.aliases:
                break
            area = self.aliases[area]
        return area


class QueryService:
    """Answers planners' queries from scenes held in the process (module docstring).

    Parameters
    ----------
    memory : WorkingMemory
        The store read from.
    max_age_s : float
        An answer reflects the store as of at most this many seconds ago
        (0: the head revision is checked at every call).

    Raises
    ------
    ConfigurationError
        A negative or non-finite ``max_age_s``.
    """

    def __init__(self, memory: WorkingMemory, *, max_age_s: float = DEFAULT_MAX_AGE_S):
        if isinstance(max_age_s, bool) or not isinstance(max_age_s, (int, float)) \
                or not math.isfinite(max_age_s) or max_age_s < 0:
            raise ConfigurationError(f"max_age_s must be a number >= 0 s, got {max_age_s!r}")
        self.memory = memory
        self.max_age_s = float(max_age_s)
        self._scenes: dict[str, _SceneView] = {}

    # ------------------------------------------------------------- the call
    def query(self, scene: str, object: str, *, from_area: str | None = None,
              from_position: Sequence[float] | np.ndarray | None = None,
              to_area: str | None = None) -> PlannerAnswer:
        """How to move ``object`` of ``scene`` (see :meth:`WorkingMemory.query`)."""
        view = self._view(scene)
        if from_position is not None:
            if from_area is not None:
                raise ConfigurationError("give from_area or from_position, not both")
            from_area = self._area_at(view, from_position)
        key = (object, from_area, to_area)
        answer = view.answers.get(key)
        if answer is None:
            answer = view.answers[key] = self._answer(view, object, from_area, to_area)
        return answer

    def _view(self, scene: str) -> _SceneView:
        """The scene's held knowledge, checked against the store when older than ``max_age_s``."""
        view = self._scenes.get(scene)
        now = time.monotonic()
        if view is not None and now - view.checked <= self.max_age_s:
            written = self.memory._cache.get(scene)  # this process's writer
            if written is None or written.revision == view.revision:
                return view
        return self._refresh(scene, view, now)

    def _refresh(self, scene: str, view: _SceneView | None, now: float) -> _SceneView:
        memory = self.memory

        def read() -> _SceneView:
            with memory._reader.connect() as conn, Session(bind=_autocommit(conn)) as s:
                if view is not None:
                    sc = SceneRow.__table__.c
                    head = s.execute(select(sc.id, sc.revision).where(sc.name == scene)).first()
                    if head is not None and (int(head[0]), int(head[1])) == \
                            (view.scene_id, view.revision):
                        view.checked = now
                        return view
                    logger.debug("scene %s moved on from revision %d: reloading", scene,
                                 view.revision)
                return self._load(s, scene, now)

        fresh = memory._retrying(read)
        self._scenes[scene] = fresh
        return fresh

    def _load(self, s: Session, scene: str, now: float) -> _SceneView:
        """The scene's knowledge in one statement: its row, areas, objects and edges."""
        from knowledge.areas.online import OnlineLocationAreas
        from knowledge.pipeline.presets import get_preset

        by_kind: dict[str, list] = {"s": [], "a": [], "o": [], "e": []}
        for part in sorted(_read_scene(s, scene), key=lambda p: (p[0], p[1])):  # ids in order
            by_kind[part[0]].append(part)
        if not by_kind["s"]:
            self.memory._scene_row(s, scene)  # raises, naming the known scenes
        _, scene_id, _, preset, _, state, revision = by_kind["s"][0]
        state = dict(state or {})
        areas = sorted((LocationArea.from_dict(p[5]) for p in by_kind["a"]),
                       key=lambda a: area_index(a.id))
        membership = OnlineLocationAreas()._membership_params()
        params = dict(state.get("params") or {})
        membership.update((k, params[k]) for k in membership if k in params)
        containers = {}
        for p in by_kind["o"]:
            c = ObjectContainer.from_dict(p[5])
            containers[c.object] = c
        held = {str(o): len(rs) for o, rs in dict(state.get("held") or {}).items()}
        return _SceneView(
            name=scene, scene_id=int(scene_id), revision=int(revision),
            params=get_preset(preset).surprise, ids=[a.id for a in areas],
            shapes=membership_shapes(areas, **membership),
            centers={a.id: tuple(float(v) for v in a.center) for a in areas},
            aliases={str(a): str(b) for a, b in dict(state.get("aliases") or {}).items()},
            containers=containers, specs={p[2]: (p[3], p[4]) for p in by_kind["o"]},
            edges=[dict(p[5]) for p in by_kind["e"]], held=held, checked=now)

    # ----------------------------------------------------------- resolution
    @staticmethod
    def _area_at(view: _SceneView, position: Sequence[float] | np.ndarray) -> str:
        """The Location Area ``position`` lies in (the learner's membership test)."""
        p = np.asarray(position, dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ConfigurationError(f"from_position expected 3 finite numbers (m, world frame), "
                                     f"got {np.asarray(position).tolist()!r}")
        if not view.centers:
            raise ConfigurationError(f"scene {view.name!r} has no Location Area yet: "
                                     f"from_position cannot be resolved")
        q = normalized_distances(p[None, :], view.shapes)[0]  # the learner's membership test
        k = int(np.argmin(q))
        area = view.ids[k] if q[k] <= 1.0 else None
        if area is None:
            d = {a: float(np.linalg.norm(p - np.asarray(c))) for a, c in view.centers.items()}
            near = min(d, key=d.get)
            raise ConfigurationError(
                f"position {', '.join(f'{v:.3f}' for v in p)} m lies in no Location Area of scene "
                f"{view.name!r} (nearest: {near}, {d[near]:.3f} m from its centre)")
        return area

    @staticmethod
    def _known_area(view: _SceneView, area: str, what: str) -> str:
        current = view.current_area(area)
        if current not in view.centers:
            raise UnknownNameError(f"scene {view.name!r} has no Location Area {area!r} ({what}); "
                                   f"known: {', '.join(view.centers) or 'none'}")
        return current

    # ------------------------------------------------------------ answering
    def _answer(self, view: _SceneView, name: str, from_area: str | None,
                to_area: str | None) -> PlannerAnswer:
        if name not in view.containers:
            raise UnknownNameError(f"scene {view.name!r} has no object {name!r}; known: "
                                   f"{', '.join(sorted(view.containers)) or 'none'}")
        if from_area is not None:
            from_area = self._known_area(view, from_area, "from")
        if to_area is not None:
            to_area = self._known_area(view, to_area, "to")
        container = view.containers[name]
        observed = int(container.n_actions - container.transferred_actions)
        provenance = "observed" if observed else (
            "transferred" if container.transferred_actions else "")
        if not container.n_actions:  # nothing of its own: its class
            container, provenance = self._from_class(view, name, container)
        if container.acceleration_limit is None:
            raise ConfigurationError(f"object {name!r} of scene {view.name!r} has no evidence and "
                                     f"no Atlas class: nothing to answer from")
        params = view.params
        # the scene level of the mode is the other objects' evidence: an answer from the class alone
        scene = list(view.containers.values()) if provenance in ("observed", "transferred") else []
        weights = state_weights(container, params)
        connections = container.connection_counts(view.current_area)
        known = list(view.centers)
        dist, _ = _target_distribution(container, from_area, known, view.current_area, params)
        targets = tuple(Target(a, float(p), view.centers[a])
                        for a, p in sorted(dist.items(), key=lambda kv: (-kv[1], kv[0])))

        # push_probability's connection level, its scene-wide concentration computed once a scene
        p_object = push_probability(container, None, weights, params, scene)
        if scene and view.concentration is None:
            view.concentration = connection_concentration(scene, params)
        concentration = view.concentration if scene else connection_concentration(scene, params)

        def p_push(start: str | None, end: str | None) -> float:
            if start is None or end is None:
                return p_object
            if abs(view.centers[end][2] - view.centers[start][2]) > LEVEL_TOLERANCE:
                # onto another support: lifted whatever the object's habit, as the predictor says
                return push_probability(container, None, weights, params, scene, level=False)
            conn = connections.get((start, end))
            if conn is None or level_count(conn) <= 0:
                return p_object
            return sum(cw * (conn["push"] + c * p_object) / (level_count(conn) + c)
                       for cw, c in concentration)

        if to_area is not None and from_area is None:
            # from anywhere: over the starts the object came to the target from, by their counts
            into = {s: int(c["count"]) for (s, t), c in connections.items()
                    if t == to_area and int(c["count"]) > 0}
            total = sum(into.values())
            push = sum(n * p_push(s, to_area) for s, n in into.items()) / total if total \
                else p_object
        elif to_area is not None:
            push = p_push(from_area, to_area)
        elif from_area is not None:
            rest = 1.0 - sum(t.probability for t in targets)
            push = sum(t.probability * p_push(from_area, t.area) for t in targets) \
                + rest * p_push(None, None)
        else:
            push = p_object
        mode, p_mode = ("push", push) if push > 0.5 else ("lift", 1.0 - push)

        states = container.prior.states() if container.prior is not None else {}
        w = container.prior.weight if container.prior is not None else 0.0
        p_rot = _mixture_rate(int(container.rotation_count), int(container.n_actions), weights,
                              states, lambda st: rotation_rate(st, params), w)

        edges = [d for d in view.edges if d["object"] == name
                 and (from_area is None or view.current_area(d["source"]) == from_area)
                 and (to_area is None or view.current_area(d["target"]) == to_area)]
        speeds = [float(d["pickup_speed"]["max"]) for d in edges
                  if (d.get("pickup_speed") or {}).get("max") is not None]
        grasp = container.grasp
        if to_area is not None and edges:
            counts: dict[str, int] = {}
            for d in edges:
                if d.get("grasp") is not None:
                    counts[d["grasp"]] = counts.get(d["grasp"], 0) + int(d["count"])
            if counts:
                grasp = min(counts, key=lambda g: (-counts[g], g))

        limit = float(container.acceleration_limit)
        edge_evidence = None
        if to_area is not None:
            edge_evidence = int((connections.get((from_area, to_area)) or {}).get("count", 0)) \
                if from_area is not None else sum(
                    int(c["count"]) for (_, t), c in connections.items() if t == to_area)
            peaks = self._edge_peaks(view, name, container, from_area, to_area)
            if peaks:
                limit = _limit(container, peaks)
        return PlannerAnswer(
            scene=view.name, object=name, from_area=from_area, mode=mode,
            mode_probability=float(p_mode), max_acceleration=limit,
            allow_rotation=bool(container.allow_rotation), rotation_probability=float(p_rot),
            pickup_speed_limit=max(speeds) if speeds else None, grasp=grasp,
            approach_vector=self._approach(container, grasp), targets=targets,
            evidence=observed, revision=view.revision, to_area=to_area,
            edge_evidence=edge_evidence, class_name=container.class_name, state=container.state,
            provenance=provenance, transferred_actions=int(container.transferred_actions))

    def _from_class(self, view: _SceneView, name: str,
                    registered: ObjectContainer) -> tuple[ObjectContainer, str]:
        """A container holding what a new object of ``name``'s class would be registered with now."""
        class_name, grasp = view.specs.get(name, (registered.class_name, None))
        class_name = class_name or registered.class_name
        prior: HandlingPrior | None
        prior, evidence = self.memory.class_prior(class_name, grasp, scene=view.name)
        if prior is None:
            prior = registered.prior
        c = ObjectContainer(name, class_name, rotation_threshold=registered.rotation_threshold,
                            acceleration_quantile=registered.acceleration_quantile)
        if prior is not None:
            c.set_prior(prior)
        return c, "class" if evidence is not None else "atlas"

    def _approach(self, container: ObjectContainer, grasp: str | None) \
            -> tuple[float, float, float] | None:
        """The Atlas's approach direction of ``grasp`` for the object's class, else the prior's."""
        atlas = self.memory.atlas
        name = container.class_name
        if grasp is not None and name is not None and name in atlas:
            try:
                g = atlas[name].grasp(grasp)
            except UnknownNameError:
                g = None
            if g is not None and g.approach is not None:
                return tuple(float(v) for v in g.approach)  # type: ignore[return-value]
        prior = container.prior
        if prior is not None and prior.approach_vector is not None and (
                grasp is None or grasp == prior.grasp):
            return prior.approach_vector
        return None

    def _edge_peaks(self, view: _SceneView, name: str, container: ObjectContainer,
                    from_area: str | None, to_area: str) -> list[float]:
        """Peak accelerations of the object's current-state observed actions on the edge, m/s²."""
        if view.peaks is None:
            view.peaks = self.memory._retrying(lambda: self._read_peaks(view))
        observed = int(container.n_actions - container.transferred_actions)
        if observed <= 0:
            return []
        mine = view.peaks.get(name, [])
        # the object's newest actions, less those a hypothesis holds, are its current state's
        held = view.held.get(name, 0)
        current = mine[max(len(mine) - held - observed, 0): len(mine) - held]
        return [acc for s, t, acc in current
                if t == to_area and (from_area is None or s == from_area)]

    def _read_peaks(self, view: _SceneView) -> dict[str, list[tuple[str | None, str | None, float]]]:
        """Every active action of the scene as ``object -> [(start, end, peak)]`` in learning order.

        Areas are the ids they go by now (through the fusions).
        """
        with Session(self.memory._reader) as s:
            rows = s.execute(
                select(SceneObject.name, Action.start_area, Action.end_area, Action.max_acceleration)
                .join(SceneObject, SceneObject.id == Action.object_id)
                .where(Action.scene_id == view.scene_id, Action.active.is_(True))
                .order_by(Action.revision, Action.id)).all()
        out: dict[str, list[tuple[str | None, str | None, float]]] = {}
        for name, start, end, acc in rows:
            if acc is not None:
                out.setdefault(name, []).append(
                    (view.current_area(start), view.current_area(end), float(acc)))
        return out


def _limit(container: ObjectContainer, peaks: Sequence[float]) -> float:
    """The container's ``acceleration_limit`` rule over ``peaks`` (m/s²) instead of all its actions."""
    robust = quantile_linear(peaks, container.acceleration_quantile)
    prior = container.prior
    if prior is None:
        return robust
    n = len(peaks)
    return float((prior.weight * prior.max_acceleration + n * robust) / (prior.weight + n))
