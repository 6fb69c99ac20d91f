"""Continuous logs in which one object's handling changes at a known action.

What a surprise detector is measured on (``bench/bench_surprise.py``): a
:func:`~integration.demonstrations.continuous.continuous_log` in which, from
its ``at``-th action on (0-based, among that object's actions), one object is
handled differently for the rest of the log, and the ground truth of where the
change is.

The changed object has a habit before the change: it is always lifted and
carried upright (never pushed, never tilted: a full container), so that the
change is a change of one property at a time. The other objects keep the
log's own variety (lines, curves, pushes, arbitrary movements, 30 % tilted).

Changes (:data:`CHANGE_KINDS`), each from the changed action on:

* ``tilted`` - every action tilts the object against gravity, as the log's
  rotation actions do (pouring, inspecting: 25-110 degrees about a horizontal
  axis, :func:`~integration.demonstrations.motion.synthesize_action` with
  ``rotation``); what would have been a push is a lifted line. Expected
  surprise ``rotation_change``.
* ``new_place`` - the object is put on the floor (:data:`FLOOR_POSITION`,
  ``z = 0``, 0.2 m clear of the table's end, on no support surface of the
  scene) and keeps using that place: its trips alternate between the floor and
  its own places (lifted lines and curves). Expected ``unknown_area`` at the
  changed action itself.
* ``pushed`` - every action pushes the object along the table to another of
  its table places. The change starts at the object's first action from
  ``at`` on that starts on the table (one from the shelf cannot be pushed):
  the ground truth's index says which. Expected ``mode_change``.
* ``faster`` - every action is hurried: its grasp-to-release time divided by
  ``sqrt(factor)``, so a smooth transport's accelerations grow by ``factor``
  (the slow-downs of hesitations do not scale: over whole actions the peak
  acceleration of the true pose, smoothed over 0.1 s, grows by a median 2.7
  for ``factor`` 3). Expected ``acceleration_change``.

Without a change, :func:`changed_log` is the plain continuous log (the same
arrays as :func:`~integration.demonstrations.continuous.continuous_log` with
the variant's arguments). With one, everything before the object's first
changed action is the log with the habit; the change draws its own choices
from the stream ``[seed, 3, 9, ...]``.

Streams (:data:`VARIANTS`): a marker rig with the kitchen's properties
(:data:`~integration.demonstrations.rig.KITCHEN_RIG`) and a grasp column; the
stereo camera; the marker rig without a grasp column, segmented from its
hand markers 12-30 cm from the objects'; and without a grasp column and
without hands, segmented from the objects' own motion.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from integration.demonstrations.continuous import (
    _PLACE_SURFACE,
    GroundTruthAction,
    continuous_log,
    continuous_log_scene,
)
from integration.demonstrations.rig import KITCHEN_RIG, RigProperties, write_csv_with_duplicates
from knowledge.errors import ConfigurationError
from knowledge.records.scene import Scene
from knowledge.trajectories.recording import Recording

logger = logging.getLogger(__name__)

__all__ = ["CHANGE_KINDS", "EXPECTED_SURPRISE", "FLOOR_PLACE", "FLOOR_POSITION", "VARIANTS", "Change",
           "ChangeTruth", "ChangedLog", "StreamVariant", "changed_log", "draw_change", "write_changed_log"]

#: The injected changes, in the order the benchmark reports them.
CHANGE_KINDS = ("tilted", "new_place", "pushed", "faster")
#: The surprise kind each change should raise (``knowledge.surprise.events.SURPRISE_KINDS``).
EXPECTED_SURPRISE = {"tilted": "rotation_change", "new_place": "unknown_area",
                     "pushed": "mode_change", "faster": "acceleration_change"}
#: Name of the new place of ``new_place`` in the ground truth.
FLOOR_PLACE = "floor"
#: Where ``new_place`` puts the object's base, m: on the floor beside the
#: table's right end (the table spans x -0.9..0.9, y -0.45..0.45 at 0.75 m).
FLOOR_POSITION = np.array([1.10, -0.15, 0.0])
#: Default range of the changed action's index among the object's actions
#: (``low <= at < high``): after the benchmark's 10 warm-up actions.
AT_RANGE = (12, 16)

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class StreamVariant:
    """How a benchmark stream is recorded.

    Attributes
    ----------
    name : str
    sensor : {"tracking", "vision"}
    rate_hz : float
    with_grasp_flag : bool
        The CSV log has a ``grasped`` column.
    with_hands : bool
        The hands are tracked bodies (and the scene lists them).
    rig : RigProperties or None
    duplicates : bool
        The CSV log repeats some rows (a NatNet-to-CSV bridge; marker rigs only).
    """

    name: str
    sensor: str
    rate_hz: float
    with_grasp_flag: bool
    with_hands: bool
    rig: RigProperties | None
    duplicates: bool = False


#: The benchmark's streams.
VARIANTS: dict[str, StreamVariant] = {
    "tracking": StreamVariant("tracking", "tracking", 50.0, True, True, KITCHEN_RIG, True),
    "vision": StreamVariant("vision", "vision", 30.0, True, False, KITCHEN_RIG),
    "offset-hands": StreamVariant("offset-hands", "tracking", 50.0, False, True, KITCHEN_RIG, True),
    "no-grasp": StreamVariant("no-grasp", "tracking", 50.0, False, False, KITCHEN_RIG, True),
}


@dataclass(frozen=True)
class Change:
    """A change of one object's handling from one of its actions on.

    Attributes
    ----------
    kind : str
        One of :data:`CHANGE_KINDS`.
    object : int
        Index of the object among the log's objects (0-based).
    at : int
        Index of the first changed action among the object's actions (0-based, >= 1).
    factor : float
        ``faster``: how much the transport's accelerations grow (> 1).
    """

    kind: str
    object: int
    at: int
    factor: float = 3.0

    def __post_init__(self):
        if self.kind not in CHANGE_KINDS:
            raise ConfigurationError(f"change kind must be one of {CHANGE_KINDS}, got {self.kind!r}")
        if isinstance(self.at, bool) or int(self.at) != self.at or self.at < 1:
            raise ConfigurationError(f"change at must be an action index >= 1, got {self.at!r}")
        if not (isinstance(self.object, int) and self.object >= 0):
            raise ConfigurationError(f"change object must be an object index >= 0, got {self.object!r}")
        if not self.factor > 1.0:
            raise ConfigurationError(f"change factor must exceed 1, got {self.factor!r}")


@dataclass(frozen=True)
class ChangeTruth:
    """Where an injected change is.

    Attributes
    ----------
    kind : str
    object : str
        The changed object's name.
    class_name : str
        Its Atlas class.
    grasp : str
        Its grasp.
    index : int
        Index of the first changed action among the object's true actions
        (``Change.at``; for ``pushed`` possibly later, see the module docstring).
    t_start, t_end : float
        Its grasp and release, s, the recording's clock.
    expected_surprise : str
        The surprise kind it should raise (:data:`EXPECTED_SURPRISE`).
    n_actions : int
        The object's true actions in the log (the changed ones are
        ``index .. n_actions - 1``).
    factor : float
        ``faster``: the acceleration factor; else 1.
    """

    kind: str
    object: str
    class_name: str
    grasp: str
    index: int
    t_start: float
    t_end: float
    expected_surprise: str
    n_actions: int
    factor: float = 1.0


@dataclass(frozen=True, eq=False)
class ChangedLog:
    """A generated stream, its ground truth and its scene.

    Attributes
    ----------
    seed : int
    variant : StreamVariant
    recording : Recording
    actions : list of GroundTruthAction
        The true actions, in grasp-time order.
    scene : Scene
        Surfaces (table, shelf: not the floor), objects, hands as tracked.
    change : Change or None
    truth : ChangeTruth or None
    """

    seed: int
    variant: StreamVariant
    recording: Recording
    actions: list[GroundTruthAction]
    scene: Scene
    change: Change | None = None
    truth: ChangeTruth | None = None


class _ChangeHook:
    """The :class:`~integration.demonstrations.continuous.ActionHook` of one change."""

    def __init__(self, seed: int, change: Change):
        self.seed = seed
        self.change = change
        #: Index of the object's first changed action (None: none planned yet).
        self.first: int | None = None
        slot = np.random.default_rng([seed, 3, 9, 0])
        self.floor = FLOOR_POSITION + np.array([*slot.normal(0.0, 0.02, 2).clip(-0.04, 0.04), 0.0])

    def choose(self, obj: int, index: int, place: str, own_places: list[str],
               choice: tuple[str, bool, str]) -> tuple[str, bool, str]:
        c = self.change
        if obj != c.object:
            return choice
        movement, _, end = choice
        rng = np.random.default_rng([self.seed, 3, 9, 1, index])
        changed = index >= (c.at if self.first is None else self.first)
        if c.kind == "pushed" and changed and _PLACE_SURFACE.get(place) == "table":
            # every own place set has two table places: pushes stay on the table
            self.first = index if self.first is None else self.first
            table = [p for p in own_places if _PLACE_SURFACE[p] == "table" and p != place]
            return "pushed", False, str(rng.choice(table))
        if changed and c.kind != "pushed":
            self.first = index if self.first is None else self.first
        if movement == "pushed":  # the habit: lifted
            movement = "line"
        if c.kind == "new_place" and changed:
            end = str(rng.choice(own_places)) if place == FLOOR_PLACE else FLOOR_PLACE
            movement = movement if movement in ("line", "curve") else "line"
        return movement, c.kind == "tilted" and changed, end

    def spot(self, obj: int, place: str) -> np.ndarray:
        if place != FLOOR_PLACE:
            raise ConfigurationError(f"no such place {place!r}")
        return self.floor.copy()

    def duration(self, obj: int, index: int, duration: float) -> float:
        c = self.change
        if c.kind == "faster" and obj == c.object and index >= c.at:
            return duration / float(np.sqrt(c.factor))
        return duration


def draw_change(seed: int, kind: str, n_objects: int = 4,
                at_range: tuple[int, int] = AT_RANGE) -> Change:
    """The change a benchmark seed injects: which object and from which of its actions.

    Parameters
    ----------
    seed : int
        Draws from the stream ``[seed, 9, k]`` (``k`` the kind's position in
        :data:`CHANGE_KINDS`), so each kind changes its own object.
    kind : str
        One of :data:`CHANGE_KINDS`.
    n_objects : int
    at_range : (int, int)
        ``low <= at < high``.

    Returns
    -------
    Change
    """
    if kind not in CHANGE_KINDS:
        raise ConfigurationError(f"change kind must be one of {CHANGE_KINDS}, got {kind!r}")
    rng = np.random.default_rng([seed, 9, CHANGE_KINDS.index(kind)])
    return Change(kind, int(rng.integers(n_objects)), int(rng.integers(*at_range)))


def changed_log(seed: int, change: Change | None = None, variant: str | StreamVariant = "tracking", *,
                n_objects: int = 4, duration_s: float = 600.0, ideal: bool = False) -> ChangedLog:
    """Generate a continuous log with one injected change (or none).

    Parameters
    ----------
    seed : int
        Seeds everything (the same arguments give identical arrays).
    change : Change, optional
        ``None``: the plain continuous log of the variant.
    variant : str or StreamVariant
        A key of :data:`VARIANTS`, or a variant.
    n_objects : int
    duration_s : float
        Length of the log, s (600 s gives each of 4 objects some 20-30 actions).
    ideal : bool
        True poses, no sensor (see :func:`~integration.demonstrations.continuous.continuous_log`).

    Returns
    -------
    ChangedLog

    Raises
    ------
    ConfigurationError
        For an unknown variant, a change of an object the log does not have,
        or one at an action the object does not reach within ``duration_s``.
    """
    if isinstance(variant, str):
        if variant not in VARIANTS:
            raise ConfigurationError(f"unknown stream variant {variant!r}; known: {', '.join(VARIANTS)}")
        variant = VARIANTS[variant]
    if change is not None and change.object >= n_objects:
        raise ConfigurationError(f"change of object {change.object}, but the log has {n_objects} objects")
    hook = _ChangeHook(seed, change) if change is not None else None
    recording, actions = continuous_log(seed, n_objects, duration_s, variant.rate_hz, variant.with_grasp_flag,
                                        variant.with_hands, ideal=ideal, rig=variant.rig,
                                        sensor=variant.sensor, hook=hook)
    scene = continuous_log_scene(n_objects, with_hands=variant.with_hands)
    truth = None
    if change is not None:
        name = list(scene.objects)[change.object]
        mine = [a for a in actions if a.object == name]
        index = hook.first
        if index is None or index >= len(mine):
            raise ConfigurationError(
                f"{name} has {len(mine)} actions in {duration_s} s: none from action {change.at} on "
                f"could take the change {change.kind!r} (a push must start on the table)"
                if change.kind == "pushed" and len(mine) > change.at else
                f"{name} has {len(mine)} actions in {duration_s} s: none is action {change.at} or "
                f"later, where the change was to start")
        first = mine[index]
        spec = scene.objects[name]
        truth = ChangeTruth(change.kind, name, spec.class_name, spec.grasp, index, first.t_start,
                            first.t_end, EXPECTED_SURPRISE[change.kind], len(mine),
                            change.factor if change.kind == "faster" else 1.0)
        logger.debug("seed %d %s: %s of %s from action %d at t=%.2f s", seed, variant.name, change.kind,
                     name, index, first.t_start)
    return ChangedLog(seed, variant, recording, actions, scene, change, truth)


def write_changed_log(log: ChangedLog, out_dir: str | Path) -> list[Path]:
    """Write a stream as the commands read it: a CSV log, its scene file and the ground truth.

    Parameters
    ----------
    log : ChangedLog
    out_dir : str or Path
        Made when missing.

    Returns
    -------
    list of Path
        ``<stem>.csv`` (rows repeated where the variant's bridge repeats
        them, seeded by the log's seed), ``<stem>.scene.yaml`` and
        ``<stem>.truth.json`` (the :class:`ChangeTruth` fields, ``null``
        without a change, and the true actions), with ``<stem>``
        ``<variant>-seed<N>[-<kind>]``.
    """
    import yaml

    from integration.readers.csv_log import write_csv_log
    from integration.scene_file import scene_to_dict

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{log.variant.name}-seed{log.seed}" + (f"-{log.change.kind}" if log.change else "")
    csv_path, scene_path, truth_path = (out / f"{stem}{ext}" for ext in (".csv", ".scene.yaml", ".truth.json"))
    if log.variant.duplicates and log.variant.rig is not None:
        write_csv_with_duplicates(csv_path, log.recording, seed=log.seed,
                                  fraction=log.variant.rig.duplicate_fraction)
    else:
        write_csv_log(csv_path, log.recording)
    scene_path.write_text(yaml.safe_dump(scene_to_dict(log.scene), sort_keys=False), encoding="utf-8")
    truth = {"seed": log.seed, "variant": log.variant.name,
             "change": asdict(log.truth) if log.truth is not None else None,
             "actions": [asdict(a) for a in log.actions]}
    truth_path.write_text(json.dumps(truth, indent=1) + "\n", encoding="utf-8")
    return [csv_path, scene_path, truth_path]
