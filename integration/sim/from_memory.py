"""One "move object O" task run from a Working Memory: its scene, where O was last seen, the answer.

Used by ``knowledge plan`` and ``bench/bench_planner.py``. The world is built
from the scene as the memory stores it, with O where the memory last saw it
(the end position of its last learned action) and a seeded perturbation
(:func:`integration.sim.world.draw_trial`); the answer is
``WorkingMemory.query(scene, O, from_position=..., to_area=...)``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from integration.sim.planner import (
    Answer,
    PlanAnswer,
    RunResult,
    baseline_task,
    execute,
    memory_task,
)
from integration.sim.world import build_world, draw_trial, placements_for
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.records.scene import Scene

if TYPE_CHECKING:
    from working_memory.store import WorkingMemory


def stored_scene(memory: WorkingMemory, name: str) -> Scene:
    """The scene ``name`` as the memory stores it (surfaces, gravity, objects, robot base).

    Raises
    ------
    UnknownNameError
        No such scene (the message names the known ones).
    """
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    from working_memory.models import Scene as SceneRow
    from working_memory.transfer import stored_scene as _stored

    with Session(memory.engine) as s:
        row = s.execute(select(SceneRow).where(SceneRow.name == name)).scalar_one_or_none()
        if row is None:
            known = s.execute(select(SceneRow.name).order_by(SceneRow.name)).scalars().all()
            raise UnknownNameError(f"no scene {name!r} in the Working Memory; known: "
                                   f"{', '.join(known) or 'none'}")
        return _stored(s, row)


def last_positions(memory: WorkingMemory, scene: str) -> dict[str, np.ndarray]:
    """Where the memory last saw each object: the end position of its last learned action.

    Returns
    -------
    dict of str to ndarray, shape (3,)
        World frame, m; objects never seen are absent.
    """
    out: dict[str, np.ndarray] = {}
    for a in memory.iter_actions(scene):
        if a.get("end_position") is not None:
            out[a["object"]] = np.asarray(a["end_position"], float)
    return out


def area_radii(memory: WorkingMemory, scene: str) -> dict[str, float]:
    """Radius of each Location Area of the scene's Functionality Map, m."""
    G = memory.functionality_map(scene)
    return {str(n): float(d.get("radius", 0.05)) for n, d in G.nodes(data=True)}


@dataclass(frozen=True)
class PlanSetup:
    """What a run from the memory needs, read once (a benchmark reuses it over trials).

    Attributes
    ----------
    scene : Scene
    start : ndarray, shape (3,)
        Where the object was last seen, m.
    answer : PlanAnswer
        The memory's answer (its contract fields).
    radii : dict of str to float
    """

    scene: Scene
    start: np.ndarray
    answer: Answer
    radii: Mapping[str, float]


def setup(memory: WorkingMemory, scene: str, obj: str, *, to_area: str | None = None) -> PlanSetup:
    """Read the scene, the object's last position and the memory's answer.

    Raises
    ------
    UnknownNameError
        Unknown scene, object or area.
    ConfigurationError
        The memory never saw the object (no position to start from).
    """
    sc = stored_scene(memory, scene)
    if obj not in sc.objects:
        known = ", ".join(sorted(sc.objects)) or "none"
        raise UnknownNameError(f"no object {obj!r} in scene {scene!r}; known: {known}")
    seen = last_positions(memory, scene)
    if obj not in seen:
        raise ConfigurationError(f"object {obj!r} of scene {scene!r} was never seen: no position "
                                 "to start the simulation from")
    radii = area_radii(memory, scene)
    if to_area is not None and to_area not in radii:
        raise UnknownNameError(f"no area {to_area!r} in scene {scene!r}; known: "
                               f"{', '.join(sorted(radii)) or 'none'}")
    try:
        answer = memory.query(scene, obj, from_position=seen[obj], to_area=to_area)
    except ConfigurationError:  # it was last seen in no Location Area
        answer = memory.query(scene, obj, to_area=to_area)
    # the planner reads the contract's JSON fields only (docs/json.md), not the answer class
    return PlanSetup(sc, seen[obj], PlanAnswer.from_mapping(answer.to_json_dict()), radii)


#: A target counts as on a support when its centre lies this close to the surface's plane, m.
ON_SUPPORT_M = 0.05


def reach_points(scene: Scene, start: np.ndarray, target: np.ndarray,
                 targets: Sequence[Sequence[float]]) -> np.ndarray:
    """The points the robot's default base must reach: the start, the task's target, the work surfaces' areas.

    A robot stands at one place for a scene's work, not per task: the answer's
    targets that lie on a support surface of the scene (within its extent and
    :data:`ON_SUPPORT_M` of its plane) are where it works, and place it as
    every task sees it (a push needs the robot behind the object, which the
    start and target alone do not give). Targets on no support (the floor an
    object was once put on) are out of its work and left out.

    Parameters
    ----------
    scene : Scene
    start, target : array_like, shape (3,)
        The object's start and the task's target centre, world frame, m.
    targets : sequence of array_like, shape (3,)
        The answer's target centres.

    Returns
    -------
    ndarray, shape (n, 3)
    """
    points = [np.asarray(start, float), np.asarray(target, float)]
    for c in targets:
        c = np.asarray(c, float)
        if any(abs(float(surface.signed_distance(c[None])[0])) <= ON_SUPPORT_M
               and bool(surface.contains_projection(c[None])[0]) for surface in scene.surfaces):
            points.append(c)
    return np.array(points, float)


def run_trial(plan: PlanSetup, *, seed: int, baseline: bool = False, to_area: str | None = None,
              answer: Answer | None = None, gui: bool = False, atlas=None,
              step_hook: Callable[[Any], None] | None = None) -> RunResult:
    """Build the world of one seeded trial and run the memory planner or the baseline in it.

    The robot's base stands where the stored scene puts it (``Scene.robot_base``, the
    scene file's ``robot:``); without one it is placed
    (:func:`integration.sim.world.default_base_pose`) from :func:`reach_points`: the
    object's start, the task's target and the answer's targets on a support surface
    (a target on no support, the floor, does not move it). Both planners stand at the
    same place.

    Parameters
    ----------
    plan : PlanSetup
    seed : int
        Draws the start offset, yaw, mass and friction.
    baseline : bool
    to_area : str, optional
    answer : Answer, optional
        Instead of ``plan.answer`` (a benchmark's hand-built variant).
    gui : bool
    atlas : Atlas, optional
    step_hook : callable, optional
    """
    from atlas import default_atlas

    atlas = atlas or default_atlas()
    ans = answer if answer is not None else plan.answer
    spec = plan.scene.objects[ans.object]
    pert = draw_trial(seed, atlas, spec.class_name)
    placements = placements_for(plan.scene, {ans.object: plan.start + pert.offset},
                                masses={ans.object: pert.mass},
                                frictions={ans.object: pert.friction},
                                yaws={ans.object: pert.yaw})
    task = (baseline_task if baseline else memory_task)(ans, to_area=to_area, radii=plan.radii)
    reach = reach_points(plan.scene, plan.start, task.target_center,
                         [t["center"] for t in ans.targets])
    robot = plan.scene.robot_base
    base_pose = None if robot is None else (robot.position, robot.yaw_rad)
    world = build_world(plan.scene, placements, atlas, reach_points=reach, base_pose=base_pose,
                        gui=gui, surface_friction=pert.friction)
    try:
        return execute(world, task, step_hook=step_hook)
    finally:
        world.close()


def with_handling(answer: Answer, **changes: Any) -> PlanAnswer:
    """A hand-built copy of an answer with some handling fields changed (``mode="push"``...)."""
    import dataclasses

    if isinstance(answer, PlanAnswer):
        return dataclasses.replace(answer, **changes)
    return PlanAnswer.from_mapping({**answer.to_json_dict(), **changes})
