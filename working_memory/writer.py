"""Writing one learning transaction of a scene: the rows a batch of knowledge updates touched.

:class:`BatchWriter` sits between :class:`knowledge.maps.scene_knowledge.SceneKnowledge`
(which learns in memory) and the database. For each learned action or
registered object it numbers the revisions and keeps their change records;
:meth:`BatchWriter.flush` then writes, in the caller's transaction and with a
handful of bulk statements, the action rows, the revisions, the surprises the
actions raised, the hypotheses whose status changed, the *final* state of every
Location Area, map edge and Object Container the batch touched, the recordings'
progress and the scene's head. Rows are addressed by primary keys
cached in :class:`SceneRows`, so nothing is read back that the process already
knows; what is written depends on what the batch touched, never on how much the
scene has learned before.

The revisions of one learning step (``docs/revisions.md``) are, in order: the
structural changes found while the action's ends were placed, the action, one
``hypothesis_confirmed`` revision per hypothesis the action confirmed, and the
structural changes found after the action was counted. Each carries the
action's row id (``Revision.action_id``).

:func:`rewrite_scene` is the other writer: it makes a scene's head rows those
of a knowledge rebuilt in process (a revert, :mod:`working_memory.history`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from typing import TYPE_CHECKING, Any

from sqlalchemy import delete, insert, or_, select, update
from sqlalchemy.orm import Session

from knowledge.maps.export import jsonable
from knowledge.maps.revisions import area_summary, edge_summary, object_summary
from knowledge.records.action import ActionRecord
from knowledge.trajectories.trajectory import Trajectory
from working_memory.models import (
    Action,
    AreaRow,
    EdgeRow,
    HypothesisRow,
    Recording,
    Revision,
    SceneObject,
    SurpriseRow,
    encode_trajectory,
)
from working_memory.models import Scene as SceneRow

if TYPE_CHECKING:  # the learner's types only: writing rows needs no scikit-learn import
    from knowledge.maps.scene_knowledge import (
        EdgeId,
        KnowledgeUpdate,
        SceneKnowledge,
        StructuralChange,
    )
    from knowledge.surprise.events import Hypothesis


@dataclass
class SceneRows:
    """Primary keys of a scene's current rows, by natural key (valid for one head revision).

    ``objects`` holds every object row, also those a revert took out of the
    knowledge (registering such an object again reuses its row);
    ``hypotheses`` maps a hypothesis id to its row id and opened revision.
    """

    areas: dict[str, int] = field(default_factory=dict)
    edges: dict[EdgeId, int] = field(default_factory=dict)
    objects: dict[str, int] = field(default_factory=dict)
    hypotheses: dict[str, tuple[int, int | None]] = field(default_factory=dict)

    @classmethod
    def load(cls, s: Session, scene_id: int) -> SceneRows:
        """Read the keys of the scene's active areas, edges, objects and hypotheses."""
        rows = cls()
        for label, i in s.execute(select(AreaRow.label, AreaRow.id)
                                  .where(AreaRow.scene_id == scene_id, AreaRow.active.is_(True))):
            rows.areas[label] = int(i)
        for src, tgt, key, i in s.execute(select(EdgeRow.source, EdgeRow.target, EdgeRow.key,
                                                 EdgeRow.id).where(EdgeRow.scene_id == scene_id)):
            rows.edges[(src, tgt, key)] = int(i)
        for name, i in s.execute(select(SceneObject.name, SceneObject.id)
                                 .where(SceneObject.scene_id == scene_id)):
            rows.objects[name] = int(i)
        for hid, i, opened in s.execute(select(HypothesisRow.hid, HypothesisRow.id,
                                               HypothesisRow.opened_revision)
                                        .where(HypothesisRow.scene_id == scene_id)):
            rows.hypotheses[hid] = (int(i), None if opened is None else int(opened))
        return rows


def _now() -> datetime:
    return datetime.now(timezone.utc)


#: The columns of an action row that make its :class:`ActionRecord` (:func:`stored_record`).
RECORD_COLUMNS = (Action.t_start, Action.t_end, Action.start_area, Action.end_area, Action.mode,
                  Action.path, Action.rotation, Action.max_acceleration, Action.pickup_speed,
                  Action.grasp, Action.start_position, Action.end_position)


def stored_record(d: Mapping[str, Any], name: str, class_name: str | None = None) -> ActionRecord:
    """The record of a stored action from its :data:`RECORD_COLUMNS` ``d`` (areas as stored)."""
    return ActionRecord(
        object=name, class_name=class_name, t_start=d["t_start"], t_end=d["t_end"],
        mode=d["mode"], path=d["path"], rotation=bool(d["rotation"]),
        max_acceleration=d["max_acceleration"], pickup_speed=d["pickup_speed"],
        start_position=tuple(d["start_position"]), end_position=tuple(d["end_position"]),
        start_area=d["start_area"], end_area=d["end_area"], grasp=d["grasp"])


def scene_state(k: SceneKnowledge, areas_state: dict[str, Any]) -> dict[str, Any]:
    """``Scene.state``: the learner's scene-level state (the areas' records are rows of their own).

    Parameters
    ----------
    k : SceneKnowledge
    areas_state : dict
        ``k.areas.to_dict()`` without its ``areas`` list.
    """
    return {"areas": areas_state, "acceleration": k.acceleration.to_dict(),
            "aliases": k.aliases,
            "unassigned_actions": int(k.graph.graph.get("unassigned_actions", 0)),
            "surprise": jsonable(k.surprise_state())}


def hypothesis_values(h: Hypothesis) -> dict[str, Any]:
    """Columns of a :class:`HypothesisRow` (``revision`` and ``opened_revision`` as numbered)."""
    return {"object": h.object, "kind": h.kind, "property": h.property, "from_value": h.from_,
            "to_value": h.to, "status": h.status, "opened_revision": h.opened_revision,
            "revision": h.revision, "data": jsonable(h.to_dict())}


def confirmed_reason(h: Hypothesis, opened: int | None) -> str:
    """``hypothesis H3 confirmed: 'cup-1' filled -> empty (rotation), opened at revision 40``."""
    where = "" if opened is None else f", opened at revision {opened}"
    return (f"hypothesis {h.id} confirmed: {h.object!r} {h.from_} -> {h.to} ({h.property})"
            f"{where}")


def edge_values(d: dict[str, Any]) -> dict[str, Any]:
    """Columns of a map edge row from its attributes ``d`` in the knowledge."""
    return {"count": int(d["count"]), "mode_lift": int(d["mode"]["lift"]),
            "mode_push": int(d["mode"]["push"]),
            "path_constrained": int(d["path"]["constrained"]),
            "path_arbitrary": int(d["path"]["arbitrary"]),
            "rotation_true": int(d["rotation"]["true"]),
            "rotation_false": int(d["rotation"]["false"]), "data": jsonable(d)}


def area_values(k: SceneKnowledge, label: str, data: dict[str, Any]) -> dict[str, Any]:
    """Columns of an active Location Area row; ``data`` is its record of ``k.areas.to_dict()``."""
    a = k.areas.area(label)
    return {"center": [float(v) for v in a.center],
            "covariance": [[float(v) for v in r] for r in a.covariance],
            "radius": float(a.radius), "count": int(a.count), "data": data,
            "active": True, "retired_revision": None, "merged_into": None}


def object_values(k: SceneKnowledge, name: str) -> dict[str, Any]:
    """Columns of an object row from its Object Container in ``k`` (active: in the knowledge).

    ``n_actions`` counts the object's actions in every state, held by a
    hypothesis too (:meth:`SceneKnowledge.actions_of`). Not ``grasp``: that
    column keeps the grasp the object was first registered with.
    """
    c = k.container(name)
    return {"container": c.to_dict(), "n_actions": int(k.actions_of(name)),
            "class_name": c.class_name, "state": c.state, "active": True}


class BatchWriter:
    """Collects the updates of one transaction and writes them with :meth:`flush`.

    Parameters
    ----------
    scene : Scene row
        Locked by the caller; its ``revision`` is the head before the batch.
    knowledge : SceneKnowledge
        The scene's knowledge, updated by the caller before each ``add_*`` call.
    rows : SceneRows
        Primary keys matching the scene's head; updated by :meth:`flush`.
    """

    def __init__(self, scene: SceneRow, knowledge: SceneKnowledge, rows: SceneRows):
        self.scene = scene
        self.k = knowledge
        self.rows = rows
        self.revision = int(scene.revision)
        self._actions: list[dict[str, Any]] = []
        self._revisions: list[dict[str, Any]] = []  # "action_pos": index into _actions or None
        self._areas: set[str] = set()
        self._area_created: dict[str, int] = {}
        self._area_last: dict[str, dict[str, Any]] = {}
        self._retired: dict[str, tuple[str, int]] = {}
        self._edges: set[EdgeId] = set()
        self._edges_removed: set[EdgeId] = set()
        self._objects: set[str] = set()
        self._registered: dict[str, int] = {}  # object registered again -> its revision
        self._recordings: dict[int, Recording] = {}
        self._surprises: list[dict[str, Any]] = []  # "action_pos": index into _actions
        self._hypotheses: dict[str, Hypothesis] = {}  # id -> its last status in this batch

    # ------------------------------------------------------------ bookkeeping
    def _revise(self, kind: str, reason: str, changes: dict[str, Any],
                action_pos: int | None = None) -> int:
        self.revision += 1
        self._revisions.append({"number": self.revision, "kind": kind, "reason": reason,
                                "changes": changes, "action_pos": action_pos})
        for label, summary in changes.get("areas", {}).items():
            if summary is not None:
                self._area_last[label] = summary
        return self.revision

    def recording(self, s: Session, recording_id: int) -> Recording | None:
        """The recording row (read once per batch), or ``None`` for another scene's or none."""
        rec = self._recordings.get(recording_id)
        if rec is None:
            rec = s.get(Recording, recording_id)
            if rec is None or rec.scene_id != self.scene.id:
                return None
            self._recordings[recording_id] = rec
        return rec

    def object_id(self, s: Session, name: str) -> int:
        """Row id of a registered object (inserted at once when new in this batch)."""
        i = self.rows.objects.get(name)
        if i is None:
            i = s.execute(insert(SceneObject).returning(SceneObject.id), {
                "scene_id": self.scene.id, "name": name, **object_values(self.k, name),
                "grasp": self.k.container(name).grasp,
                "registered_revision": self.revision}).scalar_one()
            self.rows.objects[name] = int(i)
        return int(i)

    def history(self, s: Session, areas: set[str]) -> Iterator[tuple[Any, ActionRecord]]:
        """Earlier actions of the scene that start or end in one of ``areas``.

        The :data:`knowledge.maps.scene_knowledge.History` of this transaction: the
        stored actions, then those of this batch not written yet. References are
        ``("row", id)`` and ``("batch", position)``.
        """
        names = {v: k for k, v in self.rows.objects.items()}
        q = (select(Action.id, Action.object_id, *RECORD_COLUMNS)
             .where(Action.scene_id == self.scene.id, Action.active.is_(True),
                    or_(Action.start_area.in_(sorted(areas)), Action.end_area.in_(sorted(areas))))
             .order_by(Action.id))
        rows = [(("row", int(r.id)), r._asdict()) for r in s.execute(q)]
        rows += [(("batch", i), d) for i, d in enumerate(self._actions)
                 if d["start_area"] in areas or d["end_area"] in areas]
        for ref, d in rows:
            yield ref, stored_record(d, names.get(d["object_id"], str(d["object_id"])))

    def _reassign(self, s: Session, reassigned: list[tuple[Any, str, str]]) -> None:
        """Write back the areas of earlier actions that a split moved to the new part."""
        by_row: dict[int, dict[str, Any]] = {}
        for (kind, i), name, area in reassigned:
            if kind == "batch":
                self._actions[i][name] = area
            else:
                by_row.setdefault(i, {"id": i})[name] = area
        for values in by_row.values():  # few columns per row: one UPDATE each
            s.execute(update(Action).where(Action.id == values["id"]).values(
                **{k: v for k, v in values.items() if k != "id"}))

    def _known_area(self, label: str) -> bool:
        """Whether the area has a row or a revision (an area that lived within one step has neither)."""
        return label in self.rows.areas or label in self._area_last

    def _add_structural(self, change: StructuralChange, record: ActionRecord,
                        action_pos: int) -> None:
        ev = change.event
        if ev.kind == "fused":
            known = self._known_area(ev.other)
            reason = f"{ev.other} and {ev.area} came together"
        else:
            reason = (f"an end of the action on {record.object!r} at t={record.t_start:.3f} s "
                      f"is in no known Location Area" if ev.kind == "created"
                      else f"the points of {ev.area} form two places")
        kind = {"created": "area_created", "fused": "area_fused", "split": "area_split"}[ev.kind]
        number = self._revise(kind, reason, change.changes, action_pos=action_pos)
        for a, state in change.changes.get("areas", {}).items():
            if state is not None:
                self._area_created.setdefault(a, number)
        if ev.kind == "fused" and known:
            self._retired[ev.other] = (ev.area, number)

    # ---------------------------------------------------------------- updates
    def add_registration(self, s: Session, name: str, reason: str, class_name: str | None = None,
                         grasp: str | None = None, *,
                         prior: Mapping[str, Any] | None | bool = False,
                         provenance: str | None = None) -> int:
        """Account for a newly registered object; returns its revision.

        ``class_name`` and ``grasp`` are what the object was registered with
        (its priors' lookup), ``prior`` the :meth:`HandlingPrior.to_dict`
        record it was seeded with (``None``: none; ``False``: not recorded)
        and ``provenance`` its container's, kept in the revision's
        ``registered`` record so that a revert registers it again alike
        (class knowledge depends on the other scenes).
        """
        registered: dict[str, Any] = {"class": class_name, "grasp": grasp}
        if prior is not False:
            registered["prior"] = prior
        if provenance is not None:
            registered["provenance"] = provenance
        number = self._revise("object_registered", reason,
                              {"objects": {name: object_summary(self.k.container(name))},
                               "registered": registered})
        if name in self.rows.objects:  # the row of an object a revert had taken out
            self._objects.add(name)
            self._registered[name] = number
        self.object_id(s, name)
        return number

    def _opened_revision(self, h: Hypothesis) -> int | None:
        """The revision a hypothesis was opened at, as far as it, this batch or the store knows."""
        if h.opened_revision is not None:
            return h.opened_revision
        earlier = self._hypotheses.get(h.id)
        if earlier is not None:
            return earlier.opened_revision
        return self.rows.hypotheses.get(h.id, (0, None))[1]

    def _add_hypothesis(self, h: Hypothesis, revision: int) -> Hypothesis:
        """Number a hypothesis whose status changed (at ``revision``) and keep it for writing."""
        h = replace(h, opened_revision=self._opened_revision(h)).with_revision(revision)
        self._hypotheses[h.id] = h
        return h

    def add_action(self, s: Session, recording: Recording, index: int, update: KnowledgeUpdate,
                   trajectory: Trajectory) -> ActionRecord:
        """Account for one learned action; returns its record with ``revision`` set."""
        k = self.k
        record = update.record
        assert record is not None
        if update.reassigned:
            self._reassign(s, update.reassigned)
        pos = len(self._actions)  # this action's place in the batch
        for change in update.structural:  # structural changes: revisions of their own
            if not change.after_action:
                self._add_structural(change, record, pos)
        areas_after = {a: area_summary(k.areas.area(a)) for a in sorted(update.areas_changed)
                       if a not in update.areas_retired and k.areas.has_area(a)}
        areas_after.update({a: None for a in update.areas_retired if self._known_area(a)})
        edges = [{"source": s_, "target": t_, "key": key, "removed": True}
                 for s_, t_, key in sorted(update.edges_removed)]
        edges += [edge_summary(s_, t_, key, k.edge_data((s_, t_, key)))
                  for s_, t_, key in sorted(update.edges_changed)]
        changes = {"areas": areas_after, "edges": edges,
                   "objects": {n: object_summary(k.container(n)) for n in sorted(update.objects_changed)},
                   "actions": k.n_actions,
                   "unassigned_actions": int(k.graph.graph.get("unassigned_actions", 0))}
        object_id = self.object_id(s, record.object)
        t_bytes, pose_bytes = encode_trajectory(trajectory.t, trajectory.position, trajectory.orientation)
        self._actions.append({
            "scene_id": self.scene.id, "recording_id": recording.id, "object_id": object_id,
            "index": int(index), "t_start": float(record.t_start), "t_end": float(record.t_end),
            "start_area": record.start_area, "end_area": record.end_area, "mode": record.mode,
            "path": record.path, "rotation": bool(record.rotation),
            "max_acceleration": float(record.max_acceleration),
            "acceleration_class": record.acceleration_class,
            "pickup_speed": float(record.pickup_speed), "grasp": record.grasp,
            "start_position": [float(v) for v in record.start_position],
            "end_position": [float(v) for v in record.end_position],
            "n_samples": len(trajectory.t), "trajectory_t": t_bytes, "trajectory_pose": pose_bytes,
            "revision": self.revision + 1})
        number = self._revise(
            "action", f"action on {record.object!r} from {record.start_area} to {record.end_area} "
                      f"({recording.source}, action {index})", changes, action_pos=pos)
        hypotheses = []
        for h in update.hypotheses:  # a confirmation right after the action
            at = number
            if h.status == "confirmed":
                at = self._revise("hypothesis_confirmed", confirmed_reason(h, self._opened_revision(h)),
                                  {"objects": {h.object: object_summary(k.container(h.object))},
                                   "hypothesis": h.id}, action_pos=pos)
            hypotheses.append(self._add_hypothesis(h, at))
        for e in update.surprises:
            self._surprises.append({
                "scene_id": self.scene.id, "action_pos": pos, "revision": number, "kind": e.kind,
                "score": float(e.score), "object": e.object, "hypothesis": e.hypothesis,
                "details": jsonable({"expected": e.expected, "observed": e.observed})})
        for change in update.structural:
            if change.after_action:
                self._add_structural(change, record, pos)
        self._areas |= set(areas_after)
        self._edges |= update.edges_changed
        self._edges -= update.edges_removed
        self._edges_removed |= update.edges_removed
        self._edges_removed -= update.edges_changed
        self._objects |= update.objects_changed
        recording.actions_done = int(recording.actions_done) + 1
        if recording.n_actions is not None and recording.actions_done >= recording.n_actions:
            recording.complete = True
            recording.completed_at = _now()
        return replace(record, revision=number,
                       surprises=[e.to_json_dict() for e in update.surprises],
                       hypotheses=[h.to_json_dict() for h in hypotheses])

    # ------------------------------------------------------------------ write
    def flush(self, s: Session) -> int:
        """Write everything collected; returns the scene's new head revision.

        In order: the actions, their revisions and surprises, the hypotheses,
        the touched Location Areas, map edges and Object Containers, the
        scene's head row and the recordings' progress. :attr:`rows` is updated
        with the keys of new rows.
        """
        action_ids = self._insert_actions(s)
        self._insert_revisions(s, action_ids)
        self._insert_surprises(s, action_ids)
        self._write_hypotheses(s)
        areas_state = self.k.areas.to_dict()
        per_area = {a["id"]: a for a in areas_state.pop("areas")}
        self._write_areas(s, per_area)
        self._write_edges(s)
        self._write_objects(s)
        self._write_scene_head(s, areas_state)
        s.flush()  # the recordings' progress (ORM objects)
        return self.revision

    def _insert_actions(self, s: Session) -> list[int]:
        """Insert the batch's action rows; their ids, in the batch's order."""
        if not self._actions:
            return []
        return list(s.execute(insert(Action).returning(Action.id, sort_by_parameter_order=True),
                              self._actions).scalars())

    def _insert_revisions(self, s: Session, action_ids: list[int]) -> None:
        """Insert the batch's revisions, linked to their action rows."""
        if not self._revisions:
            return
        s.execute(insert(Revision), [
            {"scene_id": self.scene.id, "number": r["number"], "kind": r["kind"],
             "reason": r["reason"], "changes": r["changes"],
             "action_id": None if r["action_pos"] is None else action_ids[r["action_pos"]]}
            for r in self._revisions])

    def _insert_surprises(self, s: Session, action_ids: list[int]) -> None:
        """Insert the surprises the batch's actions raised, linked to their action rows."""
        if self._surprises:
            s.execute(insert(SurpriseRow), [
                {**{k: v for k, v in e.items() if k != "action_pos"},
                 "action_id": action_ids[e["action_pos"]]} for e in self._surprises])

    def _write_hypotheses(self, s: Session) -> None:
        """Upsert the hypotheses whose status changed (their last status in the batch)."""
        updates = []
        for hid, h in sorted(self._hypotheses.items()):
            known = self.rows.hypotheses.get(hid)
            if known is not None:
                updates.append({"id": known[0], **hypothesis_values(h)})
                continue
            i = s.execute(insert(HypothesisRow).returning(HypothesisRow.id),
                          {"scene_id": self.scene.id, "hid": hid, **hypothesis_values(h)}).scalar_one()
            self.rows.hypotheses[hid] = (int(i), h.opened_revision)
        if updates:
            s.execute(update(HypothesisRow), updates)

    def _area_values(self, label: str, per_area: dict[str, dict[str, Any]]) -> dict[str, Any]:
        """Columns of a touched area: its final state, or its retirement (fused away)."""
        k = self.k
        retired = self._retired.get(label)
        if retired is not None:
            return {"active": False, "retired_revision": retired[1],
                    "merged_into": k.current_area(label)}
        return area_values(k, label, per_area[label])

    def _write_areas(self, s: Session, per_area: dict[str, dict[str, Any]]) -> None:
        """The final state of each touched Location Area; retired ones deactivated.

        ``per_area`` holds the areas' records from ``areas.to_dict()`` by label.
        """
        rows = self.rows
        updates, inserts = [], []
        for label in sorted(self._areas | set(self._retired)):
            retired = self._retired.get(label)
            if retired is None and label not in per_area:
                continue  # created and gone within one step: neither row nor revision
            values = self._area_values(label, per_area)
            if label in rows.areas:
                updates.append({"id": rows.areas[label], **values})
                continue
            if retired is not None:  # created and fused away within this batch
                last = self._area_last[label]
                values.update(center=last["center"], covariance=last["covariance"],
                              radius=last["radius"], count=last["count"], data={})
            inserts.append({"scene_id": self.scene.id, "label": label,
                            "created_revision": self._area_created.get(label, self.revision),
                            **values})
        if updates:
            s.execute(update(AreaRow), updates)
        for values in inserts:
            i = s.execute(insert(AreaRow).returning(AreaRow.id), values).scalar_one()
            if values["active"]:
                rows.areas[values["label"]] = int(i)
        for label in self._retired:
            rows.areas.pop(label, None)

    def _write_edges(self, s: Session) -> None:
        """Delete the removed map edges, update the changed ones, insert the new ones."""
        rows = self.rows
        gone = [rows.edges.pop(e) for e in sorted(self._edges_removed) if e in rows.edges]
        if gone:
            s.execute(delete(EdgeRow).where(EdgeRow.id.in_(gone)))
        updates, inserts = [], []
        for e in sorted(self._edges):
            d = self.k.edge_data(e)
            values = edge_values(d)
            if e in rows.edges:
                updates.append({"id": rows.edges[e], **values})
            else:
                inserts.append((e, {"scene_id": self.scene.id, "source": e[0], "target": e[1],
                                    "key": e[2], "object": d["object"], "grasp": d.get("grasp"),
                                    **values}))
        if updates:
            s.execute(update(EdgeRow), updates)
        for e, values in inserts:
            rows.edges[e] = int(s.execute(insert(EdgeRow).returning(EdgeRow.id), values).scalar_one())

    def _write_objects(self, s: Session) -> None:
        """The Object Containers the batch changed."""
        if not self._objects:
            return
        s.execute(update(SceneObject), [
            {"id": self.rows.objects[name], **object_values(self.k, name)}
            for name in sorted(self._objects)])
        if self._registered:
            s.execute(update(SceneObject), [
                {"id": self.rows.objects[name], "registered_revision": number}
                for name, number in sorted(self._registered.items())])

    def _write_scene_head(self, s: Session, areas_state: dict[str, Any]) -> None:
        """The scene's head revision, action count and learner state (areas without their records)."""
        s.execute(update(SceneRow).where(SceneRow.id == self.scene.id).values(
            revision=self.revision, n_actions=self.k.n_actions,
            state=scene_state(self.k, areas_state)))


def _chunks(values: list[int], size: int = 500) -> Iterator[list[int]]:
    for i in range(0, len(values), size):
        yield values[i:i + size]


def rewrite_scene(s: Session, scene: SceneRow, k: SceneKnowledge, *, revision: int,
                  active_actions: list[int], action_updates: list[dict[str, Any]],
                  hypotheses: dict[str, Hypothesis],
                  grasps: Mapping[str, str | None] | None = None) -> SceneRows:
    """Make a scene's head rows those of a knowledge rebuilt in process (a revert, a transfer).

    In the caller's transaction, on the locked scene: the actions' ``active``
    flags (and the areas and acceleration classes a re-learning gave the
    active ones), the Location Areas (areas the knowledge does not know are
    deleted, so their ids can be given again; retired ones stay retired), all
    map edges, the Object Containers (objects the knowledge does not know are
    made inactive), the hypotheses (those it does not know are deleted) and
    the scene's head (``revision``, action count, learner state). An object
    of ``k`` without a row gets one (a transfer seeds a new scene), registered
    at ``revision``. The caller adds the revision itself.

    Parameters
    ----------
    s : Session
    scene : Scene row
    k : SceneKnowledge
    revision : int
        The scene's new head revision.
    active_actions : list of int
        Row ids of the actions ``k`` was learned from.
    action_updates : list of dict
        ``{"id", <column>: value}`` for active actions whose stored areas or
        acceleration class differ from the re-learned ones.
    hypotheses : dict of str to Hypothesis
        Every hypothesis ``k`` knows, numbered.
    grasps : mapping of str to str or None, optional
        The grasp a new object row is registered with (default: its
        container's grasp).

    Returns
    -------
    SceneRows
        The keys of the rewritten rows.
    """
    sid = scene.id
    s.execute(update(Action).where(Action.scene_id == sid).values(active=False))
    for chunk in _chunks(sorted(active_actions)):
        s.execute(update(Action).where(Action.id.in_(chunk)).values(active=True))
    for values in action_updates:
        s.execute(update(Action).where(Action.id == values["id"]).values(
            **{c: v for c, v in values.items() if c != "id"}))

    areas_state = k.areas.to_dict()
    per_area = {a["id"]: a for a in areas_state.pop("areas")}
    stored = {label: (int(i), retired) for label, i, retired in s.execute(
        select(AreaRow.label, AreaRow.id, AreaRow.retired_revision).where(AreaRow.scene_id == sid))}
    gone = [i for label, (i, _) in stored.items() if label not in per_area and label not in k.aliases]
    if gone:
        s.execute(delete(AreaRow).where(AreaRow.id.in_(gone)))
    area_updates = [{"id": i, "active": False, "merged_into": k.current_area(label),
                     "retired_revision": retired if retired is not None else revision}
                    for label, (i, retired) in stored.items()
                    if label in k.aliases and label not in per_area]
    area_updates += [{"id": stored[label][0], **area_values(k, label, data)}
                     for label, data in per_area.items() if label in stored]
    if area_updates:
        s.execute(update(AreaRow), area_updates)
    for label, data in per_area.items():
        if label not in stored:
            s.execute(insert(AreaRow), {"scene_id": sid, "label": label, "created_revision": revision,
                                        **area_values(k, label, data)})

    s.execute(delete(EdgeRow).where(EdgeRow.scene_id == sid))
    for e in k.graph.edges(keys=True):  # in the knowledge's order, as it loads them back
        d = k.edge_data(e)
        s.execute(insert(EdgeRow), {"scene_id": sid, "source": e[0], "target": e[1], "key": e[2],
                                    "object": d["object"], "grasp": d.get("grasp"),
                                    **edge_values(d)})

    objects = dict(s.execute(select(SceneObject.name, SceneObject.id)
                             .where(SceneObject.scene_id == sid)).all())
    s.execute(update(SceneObject).where(SceneObject.scene_id == sid).values(active=False))
    if any(name in objects for name in k.containers):
        s.execute(update(SceneObject), [{"id": objects[name], **object_values(k, name)}
                                        for name in k.containers if name in objects])
    new = [name for name in k.containers if name not in objects]
    if new:
        grasps = dict(grasps or {})
        s.execute(insert(SceneObject), [
            {"scene_id": sid, "name": name, **object_values(k, name),
             "grasp": grasps.get(name, k.container(name).grasp), "registered_revision": revision}
            for name in new])

    s.execute(delete(HypothesisRow).where(HypothesisRow.scene_id == sid,
                                          HypothesisRow.hid.not_in(sorted(hypotheses))))
    known = dict(s.execute(select(HypothesisRow.hid, HypothesisRow.id)
                           .where(HypothesisRow.scene_id == sid)).all())
    if known:
        s.execute(update(HypothesisRow), [{"id": i, **hypothesis_values(hypotheses[hid])}
                                          for hid, i in known.items()])
    for hid, h in sorted(hypotheses.items()):
        if hid not in known:
            s.execute(insert(HypothesisRow), {"scene_id": sid, "hid": hid, **hypothesis_values(h)})

    s.execute(update(SceneRow).where(SceneRow.id == sid).values(
        revision=revision, n_actions=k.n_actions, state=scene_state(k, areas_state)))
    return SceneRows.load(s, sid)
