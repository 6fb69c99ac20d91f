"""The Working Memory: a scene's explored knowledge, persistent and learned action by action.

:class:`WorkingMemory` connects the learning core (:class:`knowledge.scene_knowledge.SceneKnowledge`)
to the database (:mod:`working_memory.models`):

* **One transaction per learning step.** :meth:`WorkingMemory.learn` writes a
  batch of actions (one action by default) in a single transaction: the action
  rows, the changed Location Areas, map edges and Object Containers, the
  revisions and the recordings' progress. An error, a crash or a kill before
  the commit leaves the store exactly as it was before the batch.
* **Concurrent writers.** The transaction starts by locking the scene's row
  (``SELECT ... FOR UPDATE`` on PostgreSQL; SQLite's ``BEGIN IMMEDIATE`` takes
  the database's write lock), so writers into one scene are serialised and no
  update is lost. A process keeps the scene's knowledge in memory between
  transactions and reloads it only when another writer has moved the scene's
  head revision meanwhile.
* **Incremental.** Only the rows an action touches are read and written, so
  the cost of an action does not grow with the number of earlier actions.
* **Revisions** are append-only; the map as of any revision is rebuilt from
  their change records (:mod:`knowledge.revisions`).
* **Idempotent replay.** A recording is identified by its content digest;
  each action of a recording has an index, and a recording's ``actions_done``
  says how far it got, so replaying it again adds nothing and an interrupted
  replay resumes.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from typing import Any

import networkx as nx
from sqlalchemy import Engine, delete, func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from atlas import Atlas, default_atlas
from knowledge.action import ActionRecord
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.functionality_map import jsonable
from knowledge.handling_prior import HandlingPrior
from knowledge.presets import get_preset
from knowledge.revisions import area_summary, edge_summary, map_as_of, object_summary
from knowledge.scene import Scene
from knowledge.scene_knowledge import KnowledgeUpdate, SceneKnowledge
from knowledge.trajectory import Trajectory
from working_memory.engine import StoreError, lock_scene, open_database
from working_memory.models import (
    Action,
    AreaRow,
    EdgeRow,
    Recording,
    Revision,
    SceneObject,
    Surface,
    encode_trajectory,
)
from working_memory.models import Scene as SceneRow

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RecordingStatus:
    """How far a recording has been learned.

    Attributes
    ----------
    id : int
        Row id.
    digest : str
        SHA-256 (hex) of the recording's content.
    source : str
    n_actions : int or None
        Actions the recording holds, once known.
    actions_done : int
        Actions already learned (its actions ``0 .. actions_done - 1``).
    complete : bool
    """

    id: int
    digest: str
    source: str
    n_actions: int | None
    actions_done: int
    complete: bool


@dataclass(frozen=True)
class ObservedAction:
    """One classified action to learn, with where it came from.

    Attributes
    ----------
    recording_id : int
        From :meth:`WorkingMemory.add_recording`.
    index : int
        Position of the action within its recording (0-based, in time order).
    record : ActionRecord
        Classified; areas and acceleration class are assigned by the memory.
    trajectory : Trajectory
        The object's trajectory during the action, kept for re-learning.
    """

    recording_id: int
    index: int
    record: ActionRecord
    trajectory: Trajectory


@dataclass(frozen=True)
class LearnedAction:
    """The result of learning one :class:`ObservedAction`.

    Attributes
    ----------
    record : ActionRecord
        With areas, acceleration class and ``revision`` set.
    skipped : bool
        The action was already in memory (nothing was written for it).
    """

    record: ActionRecord
    skipped: bool = False


@dataclass
class _Cached:
    knowledge: SceneKnowledge
    revision: int


def _now() -> datetime:
    return datetime.now(timezone.utc)


def _area_state_parts(k: SceneKnowledge) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Split the online area state into the scene-level part and one part per area."""
    state = k.areas.to_dict()
    per_area = {a["id"]: a for a in state.pop("areas")}
    return state, per_area


class WorkingMemory:
    """The persistent knowledge of scenes.

    Parameters
    ----------
    url : str, optional
        SQLAlchemy URL; default ``$KNOWLEDGE_DB`` or ``sqlite:///knowledge.db``.
    atlas : Atlas, optional
        A-priori classes for registering objects (default: the packaged Atlas
        plus ``$KNOWLEDGE_ATLAS_PATH``).
    upgrade : bool
        Upgrade an older database schema on opening (else fail saying how).

    Examples
    --------
    >>> memory = WorkingMemory("sqlite:///kitchen.db")      # doctest: +SKIP
    >>> memory.create_scene(scene)                          # doctest: +SKIP
    >>> G = memory.functionality_map("kitchen-1")           # doctest: +SKIP
    """

    def __init__(self, url: str | None = None, *, atlas: Atlas | None = None, upgrade: bool = True,
                 engine: Engine | None = None):
        self.engine = engine if engine is not None else open_database(url, upgrade=upgrade)
        self.atlas = atlas if atlas is not None else default_atlas()
        self._cache: dict[str, _Cached] = {}

    def close(self) -> None:
        """Release the database connections."""
        self.engine.dispose()

    def __enter__(self) -> WorkingMemory:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------------- scenes
    def _scene_row(self, s: Session, name: str, *, lock: bool = False) -> SceneRow:
        row = s.execute(select(SceneRow).where(SceneRow.name == name)).scalar_one_or_none()
        if row is None:
            known = s.execute(select(SceneRow.name).order_by(SceneRow.name)).scalars().all()
            raise UnknownNameError(f"no scene {name!r} in the Working Memory; known: "
                                   f"{', '.join(known) or 'none'}")
        if lock:
            lock_scene(s, row.id)
            s.refresh(row)
        return row

    def scene_names(self) -> list[str]:
        """Names of the scenes in memory, sorted."""
        with Session(self.engine) as s:
            return list(s.execute(select(SceneRow.name).order_by(SceneRow.name)).scalars())

    def create_scene(self, scene: Scene, preset: str = "default") -> dict[str, Any]:
        """Create a scene (its surfaces too), or check that the existing one matches.

        Parameters
        ----------
        scene : Scene
        preset : str
            The preset its knowledge is learned with; a scene keeps one preset.

        Returns
        -------
        dict
            :meth:`scene_info` of the scene.

        Raises
        ------
        ConfigurationError
            The scene exists with another preset.
        """
        get_preset(preset)
        for attempt in range(2):
            try:
                with Session(self.engine) as s, s.begin():
                    row = s.execute(select(SceneRow).where(SceneRow.name == scene.name)) \
                        .scalar_one_or_none()
                    if row is None:
                        row = SceneRow(name=scene.name, gravity=[float(v) for v in scene.gravity],
                                       preset=preset, revision=0, n_actions=0, state={})
                        s.add(row)
                        s.flush()
                        for surf in scene.surfaces:
                            s.add(Surface(scene_id=row.id, name=surf.name,
                                          center=[float(v) for v in surf.center],
                                          normal=[float(v) for v in surf.normal],
                                          size=[float(v) for v in surf.size]))
                        logger.info("created scene %s (preset %s)", scene.name, preset)
                    elif row.preset != preset:
                        raise ConfigurationError(
                            f"scene {scene.name!r} is learned with preset {row.preset!r}; "
                            f"use --preset {row.preset} (or another scene name) instead of {preset!r}")
                break
            except IntegrityError:  # another process created it meanwhile
                if attempt:
                    raise
        return self.scene_info(scene.name)

    def scene_info(self, name: str) -> dict[str, Any]:
        """``name``, ``preset``, ``revision``, ``actions``, ``objects``, ``areas``, ``recordings``."""
        with Session(self.engine) as s:
            row = self._scene_row(s, name)
            n_obj = s.scalar(select(func.count()).select_from(SceneObject)
                             .where(SceneObject.scene_id == row.id))
            n_areas = s.scalar(select(func.count()).select_from(AreaRow)
                               .where(AreaRow.scene_id == row.id, AreaRow.active.is_(True)))
            n_rec = s.scalar(select(func.count()).select_from(Recording)
                             .where(Recording.scene_id == row.id))
            return {"scene": row.name, "preset": row.preset, "revision": int(row.revision),
                    "actions": int(row.n_actions), "objects": int(n_obj), "areas": int(n_areas),
                    "recordings": int(n_rec)}

    # ------------------------------------------------------------- recordings
    @staticmethod
    def _status(r: Recording) -> RecordingStatus:
        return RecordingStatus(int(r.id), r.digest, r.source, r.n_actions, int(r.actions_done),
                               bool(r.complete))

    def recording(self, scene: str, digest: str) -> RecordingStatus | None:
        """The status of the recording with this content digest in ``scene``, if any.

        ``None`` also when the scene does not exist yet.
        """
        with Session(self.engine) as s:
            row = s.execute(select(SceneRow).where(SceneRow.name == scene)).scalar_one_or_none()
            if row is None:
                return None
            r = s.execute(select(Recording).where(Recording.scene_id == row.id,
                                                  Recording.digest == digest)).scalar_one_or_none()
            return None if r is None else self._status(r)

    def add_recording(self, scene: str, digest: str, *, source: str, format: str,
                      n_actions: int, t_start: float | None = None,
                      t_end: float | None = None) -> RecordingStatus:
        """Register a recording (or return the one with the same digest).

        A recording without actions is complete at once.
        """
        for attempt in range(2):
            try:
                with Session(self.engine) as s, s.begin():
                    row = self._scene_row(s, scene)
                    r = s.execute(select(Recording).where(Recording.scene_id == row.id,
                                                          Recording.digest == digest)).scalar_one_or_none()
                    if r is None:
                        r = Recording(scene_id=row.id, digest=digest, source=str(source),
                                      format=format, n_actions=int(n_actions), actions_done=0,
                                      complete=n_actions == 0, t_start=t_start, t_end=t_end,
                                      completed_at=_now() if n_actions == 0 else None)
                        s.add(r)
                        s.flush()
                    elif r.n_actions is not None and r.n_actions != n_actions:
                        raise ConfigurationError(
                            f"recording {source}: {n_actions} actions found now, but "
                            f"{r.n_actions} when it was first replayed into scene {scene!r} "
                            f"(was the preset or the scene file changed?)")
                    return self._status(r)
            except IntegrityError:
                if attempt:
                    raise
        raise AssertionError("unreachable")

    # -------------------------------------------------------------- knowledge
    def _load(self, s: Session, row: SceneRow) -> SceneKnowledge:
        preset = get_preset(row.preset)
        state = dict(row.state or {})
        area_rows = s.execute(select(AreaRow).where(AreaRow.scene_id == row.id,
                                                    AreaRow.active.is_(True))
                              .order_by(AreaRow.id)).scalars().all()
        areas_state = None
        if "areas" in state:
            areas_state = dict(state["areas"])
            areas_state["areas"] = [dict(a.data) for a in
                                    sorted(area_rows, key=lambda a: int(a.label[len("LA"):]))]
        containers = [o.container for o in s.execute(
            select(SceneObject).where(SceneObject.scene_id == row.id).order_by(SceneObject.id)).scalars()]
        edges = [e.data for e in s.execute(
            select(EdgeRow).where(EdgeRow.scene_id == row.id).order_by(EdgeRow.id)).scalars()]
        return SceneKnowledge.from_state(
            row.name, preset, areas_state=areas_state, acceleration_state=state.get("acceleration"),
            containers=containers, edges=edges, n_actions=int(row.n_actions),
            unassigned_actions=int(state.get("unassigned_actions", 0)))

    def _knowledge_for(self, s: Session, row: SceneRow) -> SceneKnowledge:
        cached = self._cache.get(row.name)
        if cached is not None and cached.revision == row.revision:
            return cached.knowledge
        if cached is not None:
            logger.debug("scene %s moved from revision %d to %d meanwhile: reloading",
                         row.name, cached.revision, row.revision)
        return self._load(s, row)

    def knowledge(self, scene: str) -> SceneKnowledge:
        """The scene's knowledge as stored now (a fresh, detached copy)."""
        with Session(self.engine) as s:
            return self._load(s, self._scene_row(s, scene))

    def _prior(self, class_name: str | None, grasp: str | None) -> HandlingPrior | None:
        """The Atlas priors of a class in its default state (``None`` when it has none)."""
        if class_name is None or class_name not in self.atlas:
            if class_name is not None:
                logger.warning("class %r is not in the Atlas: no priors", class_name)
            return None
        cls = self.atlas[class_name]
        if not cls.state_names:
            return None
        try:
            return cls.prior(None, grasp)
        except UnknownNameError:  # a grasp the Atlas does not know for the class
            return cls.prior(None)

    # --------------------------------------------------------------- learning
    def learn(self, scene: str, actions: Sequence[ObservedAction]) -> list[LearnedAction]:
        """Learn actions, all in one transaction (all are written, or none).

        Parameters
        ----------
        scene : str
        actions : sequence of ObservedAction
            In time order. An action whose recording already holds it is
            skipped (``skipped=True``): replaying adds nothing.

        Returns
        -------
        list of LearnedAction, one per input action

        Raises
        ------
        UnknownNameError
            No such scene, or an unknown recording id.
        ConfigurationError, TrajectoryError
            A malformed action; nothing of the batch is written.
        StoreError
            An action index beyond the recording's progress (a gap).
        """
        try:
            with Session(self.engine, expire_on_commit=False) as s, s.begin():
                row = self._scene_row(s, scene, lock=True)
                k = self._knowledge_for(s, row)
                self._cache.pop(scene, None)  # k is mutated from here on
                recordings: dict[int, Recording] = {}
                out = [self._learn_one(s, row, k, item, recordings) for item in actions]
                area_meta, _ = _area_state_parts(k)
                row.state = {"areas": area_meta, "acceleration": k.acceleration.to_dict(),
                             "unassigned_actions": int(k.graph.graph.get("unassigned_actions", 0))}
                row.n_actions = k.n_actions
                head = int(row.revision)
            self._cache[scene] = _Cached(k, head)
            return out
        except BaseException:
            self._cache.pop(scene, None)
            raise

    def _next_revision(self, s: Session, row: SceneRow, kind: str, reason: str,
                       changes: dict[str, Any], action_id: int | None = None) -> int:
        row.revision = int(row.revision) + 1
        s.add(Revision(scene_id=row.id, number=row.revision, kind=kind, reason=reason,
                       action_id=action_id, changes=changes))
        return int(row.revision)

    def _learn_one(self, s: Session, row: SceneRow, k: SceneKnowledge, item: ObservedAction,
                   recordings: dict[int, Recording]) -> LearnedAction:
        rec = recordings.get(item.recording_id)
        if rec is None:
            rec = s.get(Recording, item.recording_id)
            if rec is None or rec.scene_id != row.id:
                raise UnknownNameError(f"no recording with id {item.recording_id} in scene {row.name!r}")
            recordings[item.recording_id] = rec
        if item.index < rec.actions_done:
            return LearnedAction(item.record, skipped=True)
        if item.index != rec.actions_done:
            raise StoreError(f"recording {rec.source}: action {item.index} given, but only "
                             f"{rec.actions_done} of its actions are in memory (actions must come "
                             f"in order)")
        action = item.record
        obj = s.execute(select(SceneObject).where(SceneObject.scene_id == row.id,
                                                  SceneObject.name == action.object)).scalar_one_or_none()
        if obj is None:
            prior = self._prior(action.class_name, action.grasp)
            upd = k.register_object(action.object, class_name=action.class_name,
                                    state=prior.state if prior else "default", prior=prior)
            c = k.container(action.object)
            number = self._next_revision(
                s, row, "object_registered",
                f"{action.object!r} first seen" + (f"; priors of Atlas class {prior.class_name!r}, "
                                                   f"state {prior.state!r}" if prior else ""),
                {"objects": {action.object: object_summary(c)}})
            obj = SceneObject(scene_id=row.id, name=action.object, class_name=c.class_name,
                              state=c.state, grasp=action.grasp, container=c.to_dict(),
                              n_actions=0, registered_revision=number)
            s.add(obj)
            s.flush()
            del upd
        upd = k.learn(action)
        record = upd.record
        # Structural area changes are revisions of their own, before the action's.
        for ev in upd.area_events:
            if ev.kind == "moved":
                continue
            kind = {"created": "area_created", "fused": "area_fused", "split": "area_split"}[ev.kind]
            areas: dict[str, Any] = {}
            if ev.kind == "fused":
                areas[ev.other] = None
                areas[ev.area] = area_summary(k.areas.area(self._alive(k, ev.area, upd)))
            else:
                for a in (ev.area, ev.other):
                    if a is not None and k.areas.has_area(a):
                        areas[a] = area_summary(k.areas.area(a))
            reason = {"created": f"an end of the action on {action.object!r} at t={action.t_start:.3f} s "
                                 f"is in no known Location Area",
                      "fused": f"{ev.other} and {ev.area} came together",
                      "split": f"the points of {ev.area} form two places"}[ev.kind]
            self._next_revision(s, row, kind, reason, {"areas": areas})
        traj = item.trajectory
        t_bytes, pose_bytes = encode_trajectory(traj.t, traj.position, traj.orientation)
        act = Action(scene_id=row.id, recording_id=rec.id, object_id=obj.id, index=item.index,
                     t_start=float(record.t_start), t_end=float(record.t_end),
                     start_area=record.start_area, end_area=record.end_area, mode=record.mode,
                     path=record.path, rotation=bool(record.rotation),
                     max_acceleration=float(record.max_acceleration),
                     acceleration_class=record.acceleration_class,
                     pickup_speed=float(record.pickup_speed), grasp=record.grasp,
                     start_position=[float(v) for v in record.start_position],
                     end_position=[float(v) for v in record.end_position],
                     n_samples=len(traj.t), trajectory_t=t_bytes, trajectory_pose=pose_bytes,
                     revision=int(row.revision) + 1)
        s.add(act)
        s.flush()
        changes = self._write_state(s, row, k, upd)
        number = self._next_revision(
            s, row, "action",
            f"action on {action.object!r} from {record.start_area} to {record.end_area} "
            f"({rec.source}, action {item.index})", changes, action_id=act.id)
        obj.container = k.container(action.object).to_dict()
        obj.n_actions = int(obj.n_actions) + 1
        obj.class_name = k.container(action.object).class_name
        rec.actions_done = int(rec.actions_done) + 1
        if rec.n_actions is not None and rec.actions_done >= rec.n_actions:
            rec.complete = True
            rec.completed_at = _now()
        return LearnedAction(replace(record, revision=number))

    @staticmethod
    def _alive(k: SceneKnowledge, area: str, upd: KnowledgeUpdate) -> str:
        seen = set()
        while area in upd.areas_retired and area not in seen:
            seen.add(area)
            area = upd.areas_retired[area]
        return area

    def _write_state(self, s: Session, row: SceneRow, k: SceneKnowledge,
                     upd: KnowledgeUpdate) -> dict[str, Any]:
        """Write the areas, edges and containers an update changed; return its change record."""
        _, per_area = _area_state_parts(k)
        areas: dict[str, Any] = {}
        for label in sorted(upd.areas_changed):
            if label in upd.areas_retired or label not in per_area:
                continue
            a = k.areas.area(label)
            ar = s.execute(select(AreaRow).where(AreaRow.scene_id == row.id,
                                                 AreaRow.label == label)).scalar_one_or_none()
            if ar is None:
                ar = AreaRow(scene_id=row.id, label=label, created_revision=int(row.revision) + 1)
                s.add(ar)
            ar.center = [float(v) for v in a.center]
            ar.covariance = [[float(v) for v in r] for r in a.covariance]
            ar.radius = float(a.radius)
            ar.count = int(a.count)
            ar.data = per_area[label]
            ar.active = True
            areas[label] = area_summary(a)
        for retired, kept in sorted(upd.areas_retired.items()):
            ar = s.execute(select(AreaRow).where(AreaRow.scene_id == row.id,
                                                 AreaRow.label == retired)).scalar_one_or_none()
            if ar is not None:
                ar.active = False
                ar.retired_revision = int(row.revision) + 1
                ar.merged_into = self._alive(k, kept, upd)
            areas[retired] = None
        edges: list[dict[str, Any]] = []
        for src, tgt, key in sorted(upd.edges_removed):
            s.execute(delete(EdgeRow).where(EdgeRow.scene_id == row.id, EdgeRow.source == src,
                                            EdgeRow.target == tgt, EdgeRow.key == key))
            edges.append({"source": src, "target": tgt, "key": key, "removed": True})
        s.flush()
        for src, tgt, key in sorted(upd.edges_changed):
            d = k.edge_data((src, tgt, key))
            er = s.execute(select(EdgeRow).where(EdgeRow.scene_id == row.id, EdgeRow.source == src,
                                                 EdgeRow.target == tgt, EdgeRow.key == key)) \
                .scalar_one_or_none()
            if er is None:
                er = EdgeRow(scene_id=row.id, source=src, target=tgt, key=key,
                             object=d["object"], grasp=d.get("grasp"))
                s.add(er)
            er.count = int(d["count"])
            er.mode_lift, er.mode_push = int(d["mode"]["lift"]), int(d["mode"]["push"])
            er.path_constrained = int(d["path"]["constrained"])
            er.path_arbitrary = int(d["path"]["arbitrary"])
            er.rotation_true = int(d["rotation"]["true"])
            er.rotation_false = int(d["rotation"]["false"])
            er.data = jsonable(d)
            edges.append(edge_summary(src, tgt, key, d))
        objects = {name: object_summary(k.container(name)) for name in sorted(upd.objects_changed)}
        return {"areas": areas, "edges": edges, "objects": objects, "actions": k.n_actions,
                "unassigned_actions": int(k.graph.graph.get("unassigned_actions", 0))}

    # ---------------------------------------------------------------- reading
    def functionality_map(self, scene: str, revision: int | None = None) -> nx.MultiDiGraph:
        """The scene's Functionality Map, now or as of a past revision.

        Parameters
        ----------
        scene : str
        revision : int, optional
            ``None``: the current knowledge (full Object Container records under
            ``objects``). A number: the map right after that revision, rebuilt
            from the revisions' change records (per-object summaries).

        Raises
        ------
        UnknownNameError
            No such scene.
        ConfigurationError
            A revision outside ``0 .. head``.
        """
        with Session(self.engine) as s:
            row = self._scene_row(s, scene)
            head = int(row.revision)
            if revision is None:
                G = self._load(s, row).functionality_map(revision=head)
                G.graph["preset"] = row.preset
                return G
            if not 0 <= int(revision) <= head:
                raise ConfigurationError(f"scene {scene!r}: revision {revision} is outside 0..{head}")
            revs = s.execute(select(Revision.number, Revision.changes)
                             .where(Revision.scene_id == row.id, Revision.number <= int(revision))
                             .order_by(Revision.number))
            G = map_as_of(scene, ((int(n), c) for n, c in revs))
            G.graph["revision"] = int(revision)
            G.graph["preset"] = row.preset
            return G

    def revisions(self, scene: str, *, since: int = 0) -> list[dict[str, Any]]:
        """The scene's revisions after ``since``: ``number``, ``kind``, ``reason``, ``action_id``, ``changes``."""
        with Session(self.engine) as s:
            row = self._scene_row(s, scene)
            rows = s.execute(select(Revision).where(Revision.scene_id == row.id,
                                                    Revision.number > since)
                             .order_by(Revision.number)).scalars()
            return [{"number": r.number, "kind": r.kind, "reason": r.reason,
                     "action_id": r.action_id, "changes": r.changes} for r in rows]

    def iter_actions(self, scene: str) -> Iterator[dict[str, Any]]:
        """The scene's stored actions in the order they were learned (contract fields)."""
        with Session(self.engine) as s:
            row = self._scene_row(s, scene)
            q = (select(Action, SceneObject.name, SceneObject.class_name)
                 .join(SceneObject, Action.object_id == SceneObject.id)
                 .where(Action.scene_id == row.id).order_by(Action.revision))
            for a, name, cls in s.execute(q):
                yield {"object": name, "class": cls, "t_start": a.t_start, "t_end": a.t_end,
                       "start_area": a.start_area, "end_area": a.end_area, "mode": a.mode,
                       "path": a.path, "rotation": a.rotation,
                       "max_acceleration": a.max_acceleration,
                       "acceleration_class": a.acceleration_class, "pickup_speed": a.pickup_speed,
                       "grasp": a.grasp, "revision": a.revision, "n_samples": a.n_samples}

