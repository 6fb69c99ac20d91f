"""Writing one learning transaction of a scene: the rows a batch of knowledge updates touched.

:class:`BatchWriter` sits between :class:`knowledge.maps.scene_knowledge.SceneKnowledge`
(which learns in memory) and the database. For each learned action or
registered object it numbers the revisions and keeps their change records;
:meth:`BatchWriter.flush` then writes, in the caller's transaction and with a
handful of bulk statements, the action rows, the revisions, the *final* state
of every Location Area, map edge and Object Container the batch touched, the
recordings' progress and the scene's head. Rows are addressed by primary keys
cached in :class:`SceneRows`, so nothing is read back that the process already
knows; what is written depends on what the batch touched, never on how much the
scene has learned before.
"""

from __future__ import annotations

from collections.abc import Iterator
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
    Recording,
    Revision,
    SceneObject,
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


@dataclass
class SceneRows:
    """Primary keys of a scene's current rows, by natural key (valid for one head revision)."""

    areas: dict[str, int] = field(default_factory=dict)
    edges: dict[EdgeId, int] = field(default_factory=dict)
    objects: dict[str, int] = field(default_factory=dict)

    @classmethod
    def load(cls, s: Session, scene_id: int) -> SceneRows:
        """Read the keys of the scene's active areas, edges and objects."""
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
        return rows


def _now() -> datetime:
    return datetime.now(timezone.utc)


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
        self._recordings: dict[int, Recording] = {}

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
            c = self.k.container(name)
            i = s.execute(insert(SceneObject).returning(SceneObject.id), {
                "scene_id": self.scene.id, "name": name, "class_name": c.class_name,
                "state": c.state, "grasp": c.grasp, "container": c.to_dict(), "n_actions": 0,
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
        q = (select(Action.id, Action.object_id, Action.t_start, Action.t_end, Action.start_area,
                    Action.end_area, Action.mode, Action.path, Action.rotation,
                    Action.max_acceleration, Action.pickup_speed, Action.grasp,
                    Action.start_position, Action.end_position)
             .where(Action.scene_id == self.scene.id,
                    or_(Action.start_area.in_(sorted(areas)), Action.end_area.in_(sorted(areas))))
             .order_by(Action.id))
        rows = [(("row", int(r.id)), r._asdict()) for r in s.execute(q)]
        rows += [(("batch", i), d) for i, d in enumerate(self._actions)
                 if d["start_area"] in areas or d["end_area"] in areas]
        for ref, d in rows:
            yield ref, ActionRecord(
                object=names.get(d["object_id"], str(d["object_id"])), class_name=None,
                t_start=d["t_start"], t_end=d["t_end"], mode=d["mode"], path=d["path"],
                rotation=bool(d["rotation"]), max_acceleration=d["max_acceleration"],
                pickup_speed=d["pickup_speed"], start_position=tuple(d["start_position"]),
                end_position=tuple(d["end_position"]), start_area=d["start_area"],
                end_area=d["end_area"], grasp=d["grasp"])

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

    def _add_structural(self, change: StructuralChange, record: ActionRecord) -> None:
        ev = change.event
        if ev.kind == "fused":
            known = self._known_area(ev.other)
            reason = f"{ev.other} and {ev.area} came together"
        else:
            reason = (f"an end of the action on {record.object!r} at t={record.t_start:.3f} s "
                      f"is in no known Location Area" if ev.kind == "created"
                      else f"the points of {ev.area} form two places")
        kind = {"created": "area_created", "fused": "area_fused", "split": "area_split"}[ev.kind]
        number = self._revise(kind, reason, change.changes)
        for a, state in change.changes.get("areas", {}).items():
            if state is not None:
                self._area_created.setdefault(a, number)
        if ev.kind == "fused" and known:
            self._retired[ev.other] = (ev.area, number)

    # ---------------------------------------------------------------- updates
    def add_registration(self, s: Session, name: str, reason: str) -> int:
        """Account for a newly registered object; returns its revision."""
        number = self._revise("object_registered", reason,
                              {"objects": {name: object_summary(self.k.container(name))}})
        self.object_id(s, name)
        return number

    def add_action(self, s: Session, recording: Recording, index: int, update: KnowledgeUpdate,
                   trajectory: Trajectory) -> ActionRecord:
        """Account for one learned action; returns its record with ``revision`` set."""
        k = self.k
        record = update.record
        assert record is not None
        if update.reassigned:
            self._reassign(s, update.reassigned)
        for change in update.structural:  # structural changes: revisions of their own
            if not change.after_action:
                self._add_structural(change, record)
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
                      f"({recording.source}, action {index})", changes, action_pos=len(self._actions) - 1)
        for change in update.structural:
            if change.after_action:
                self._add_structural(change, record)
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
        return replace(record, revision=number)

    # ------------------------------------------------------------------ write
    def flush(self, s: Session) -> int:
        """Write everything collected; returns the scene's new head revision.

        In order: the actions, their revisions, the touched Location Areas,
        map edges and Object Containers, the scene's head row and the
        recordings' progress. :attr:`rows` is updated with the keys of new rows.
        """
        action_ids = self._insert_actions(s)
        self._insert_revisions(s, action_ids)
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

    def _area_values(self, label: str, per_area: dict[str, dict[str, Any]]) -> dict[str, Any]:
        """Columns of a touched area: its final state, or its retirement (fused away)."""
        k = self.k
        retired = self._retired.get(label)
        if retired is not None:
            return {"active": False, "retired_revision": retired[1],
                    "merged_into": k.current_area(label)}
        a = k.areas.area(label)
        return {"center": [float(v) for v in a.center],
                "covariance": [[float(v) for v in r] for r in a.covariance],
                "radius": float(a.radius), "count": int(a.count), "data": per_area[label],
                "active": True, "retired_revision": None, "merged_into": None}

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

    @staticmethod
    def _edge_values(d: dict[str, Any]) -> dict[str, Any]:
        """Columns of a map edge from its attributes ``d`` in the knowledge."""
        return {"count": int(d["count"]), "mode_lift": int(d["mode"]["lift"]),
                "mode_push": int(d["mode"]["push"]),
                "path_constrained": int(d["path"]["constrained"]),
                "path_arbitrary": int(d["path"]["arbitrary"]),
                "rotation_true": int(d["rotation"]["true"]),
                "rotation_false": int(d["rotation"]["false"]), "data": jsonable(d)}

    def _write_edges(self, s: Session) -> None:
        """Delete the removed map edges, update the changed ones, insert the new ones."""
        rows = self.rows
        gone = [rows.edges.pop(e) for e in sorted(self._edges_removed) if e in rows.edges]
        if gone:
            s.execute(delete(EdgeRow).where(EdgeRow.id.in_(gone)))
        updates, inserts = [], []
        for e in sorted(self._edges):
            d = self.k.edge_data(e)
            values = self._edge_values(d)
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
        k = self.k
        s.execute(update(SceneObject), [
            {"id": self.rows.objects[name], "container": k.container(name).to_dict(),
             "n_actions": int(k.container(name).n_actions),
             "class_name": k.container(name).class_name, "state": k.container(name).state}
            for name in sorted(self._objects)])

    def _write_scene_head(self, s: Session, areas_state: dict[str, Any]) -> None:
        """The scene's head revision, action count and learner state (areas without their records)."""
        k = self.k
        s.execute(update(SceneRow).where(SceneRow.id == self.scene.id).values(
            revision=self.revision, n_actions=k.n_actions,
            state={"areas": areas_state, "acceleration": k.acceleration.to_dict(),
                   "aliases": k.aliases,
                   "unassigned_actions": int(k.graph.graph.get("unassigned_actions", 0))}))
