"""What the Working Memory reads and writes to transfer knowledge between scenes (issue 10).

Used by :class:`working_memory.store.WorkingMemory` (``transfer``,
``most_similar_scene``, ``class_prior``):

* :func:`stored_scene` - a scene of the memory as a
  :class:`~knowledge.records.scene.Scene` (its surfaces, gravity, objects and
  robot base as the store keeps them), the source side of a surface match and
  the simulation's world (``knowledge plan``);
* :func:`class_records` - the Object Container records of one class in the
  other scenes, which :mod:`knowledge.transfer.class_knowledge` pools;
* :func:`write_transferred` - a new scene's rows written from its seeded
  knowledge, through the writer a revert uses
  (:func:`working_memory.writer.rewrite_scene`), and its one ``transferred``
  revision.

Everything runs in the caller's session and transaction.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from knowledge.formatting import plural
from knowledge.records.scene import ObjectSpec, RobotBase, Scene, Surface
from working_memory.history import transfer_changes
from working_memory.models import Revision, SceneObject
from working_memory.models import Scene as SceneRow
from working_memory.models import Surface as SurfaceRow
from working_memory.writer import rewrite_scene

if TYPE_CHECKING:
    from knowledge.maps.scene_knowledge import SceneKnowledge
    from knowledge.pipeline.presets import Preset
    from knowledge.transfer.params import TransferParams

logger = logging.getLogger(__name__)


def _size(values: list[float | None] | None) -> np.ndarray:
    """A stored surface size (``null`` for an unbounded extent) as the scene's floats."""
    if not values:
        return np.array([np.inf, np.inf])
    return np.array([np.inf if v is None or not math.isfinite(float(v)) else float(v)
                     for v in values])


def robot_base_record(scene: Scene) -> dict[str, Any] | None:
    """The ``scenes.robot_base`` value of a scene: its robot base as JSON, or ``None``."""
    return None if scene.robot_base is None else scene.robot_base.to_dict()


def stored_scene(s: Session, row: SceneRow) -> Scene:
    """A stored scene as a :class:`Scene`: its surfaces (file order), gravity, active objects and
    robot base (``None`` for a scene stored without one, or before migration 0004)."""
    surfaces = tuple(
        Surface(r.name, np.asarray(r.center, float), np.asarray(r.normal, float), _size(r.size))
        for r in s.execute(select(SurfaceRow).where(SurfaceRow.scene_id == row.id)
                           .order_by(SurfaceRow.id)).scalars())
    objects = {name: ObjectSpec(cls, grasp) for name, cls, grasp in s.execute(
        select(SceneObject.name, SceneObject.class_name, SceneObject.grasp)
        .where(SceneObject.scene_id == row.id, SceneObject.active.is_(True))
        .order_by(SceneObject.id))}
    robot = None if row.robot_base is None else RobotBase.from_dict(row.robot_base)
    return Scene(name=row.name, gravity=np.asarray(row.gravity or [0.0, 0.0, -1.0], float),
                 surfaces=surfaces, objects=objects, robot_base=robot)


def class_records(s: Session, class_name: str) -> list[tuple[int, str, dict[str, Any]]]:
    """The Object Container records of class ``class_name`` in the memory's scenes.

    Parameters
    ----------
    s : Session
    class_name : str

    Returns
    -------
    list of (scene row id, scene name, container record)
        Of the active objects, in scene and object row order (the caller leaves
        out the scene a new object is registered in: class knowledge is what
        was learned *elsewhere*).
    """
    q = (select(SceneObject.scene_id, SceneRow.name, SceneObject.container)
         .join(SceneRow, SceneObject.scene_id == SceneRow.id)
         .where(SceneObject.class_name == class_name, SceneObject.active.is_(True))
         .order_by(SceneObject.scene_id, SceneObject.id))
    return [(int(sid), name, dict(c or {})) for sid, name, c in s.execute(q)]


def write_transferred(s: Session, target: Scene, preset: str, k: SceneKnowledge, *, source: str,
                      source_revision: int, match: Mapping[str, Any], areas: int, edges: int,
                      left_behind: tuple[int, int]) -> int:
    """Write a new scene seeded by a transfer: its row, surfaces, knowledge and revision 1.

    In the caller's transaction. The scene's head rows (Location Areas, map
    edges, Object Containers, learner state) are written by
    :func:`~working_memory.writer.rewrite_scene`, the writer a revert uses;
    then the one ``transferred`` revision
    (:func:`working_memory.history.transfer_changes`).

    Parameters
    ----------
    s : Session
    target : Scene
        The new scene (must not exist: the caller checked, and the scene
        name's unique constraint guards against a concurrent writer).
    preset : str
    k : SceneKnowledge
        Its seeded knowledge.
    source : str
        The source scene.
    source_revision : int
        The source's head revision the knowledge was read at.
    match : mapping
        ``SurfaceMatch.to_json_dict()``.
    areas, edges : int
        Location Areas and map edges that came along.
    left_behind : (int, int)
        Areas and edges that stayed behind.

    Returns
    -------
    int
        The new scene's head revision (1).
    """
    row = SceneRow(name=target.name, gravity=[float(v) for v in target.gravity], preset=preset,
                   robot_base=robot_base_record(target), revision=0, n_actions=0, state={})
    s.add(row)
    s.flush()  # the row id; a concurrent creation of the same name fails here
    for surf in target.surfaces:
        s.add(SurfaceRow(scene_id=row.id, **surf.to_dict()))
    s.flush()
    grasps = {name: spec.grasp for name, spec in target.objects.items()}
    rewrite_scene(s, row, k, revision=1, active_actions=[], action_updates=[], hypotheses={},
                  grasps=grasps)
    score = match.get("score")
    score_text = "" if score is None else f"match score {float(score):.2f}; "
    s.add(Revision(scene_id=row.id, number=1, kind="transferred",
                   changes=transfer_changes(k, source, source_revision, match),
                   reason=f"transferred from scene {source!r} at its revision {source_revision} "
                          f"({score_text}{plural(areas, 'Location Area')} and "
                          f"{plural(edges, 'map edge')} came along, "
                          f"{plural(left_behind[0], 'area')} and "
                          f"{plural(left_behind[1], 'edge')} stayed behind)"))
    s.flush()
    logger.info("scene %s: transferred from %s (revision %d)", target.name, source, source_revision)
    return 1


def transfer_params(preset: Preset | str) -> TransferParams:
    """A preset's transfer parameters (``Preset.transfer``; the defaults for a preset without)."""
    from knowledge.pipeline.presets import get_preset
    from knowledge.transfer.params import TransferParams

    p = get_preset(preset) if isinstance(preset, str) else preset
    return getattr(p, "transfer", None) or TransferParams()
