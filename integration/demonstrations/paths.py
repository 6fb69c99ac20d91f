"""Path-shape cases: arbitrary movements that return or end elsewhere, and hard constrained transports.

What the ``default`` path test (arbitrary movement vs constrained trajectory,
:mod:`knowledge.features.path_shape`) is measured on (issue 8.2). Each case is
one recording of one action, as a protocol's sequence: the object rests
0.5-1.5 s, is grasped, handled, released and rests again. The actions are made
by the same human model as the protocols and the continuous log
(:func:`~integration.demonstrations.motion.synthesize_action`), with wider
handling styles, and observed by the protocols' sensors:

* ``arbitrary-return``: an arbitrary movement (3-D wander of 10-30 cm sideways,
  up to 25 cm up, 1-3 direction changes) that puts the object back where it was;
* ``arbitrary-elsewhere``: the same wandering, ending at another place
  0.25-0.9 m away;
* ``line`` / ``curve``: a goal-directed transport 0.2-0.9 m (0.15-0.75 m on the
  vision table) with a lift of 2-25 cm above the higher support, a curve bowing
  0-25 cm to either side (plus a second harmonic of up to 30 %), 30 % of them with
  a hesitation (the hand nearly stops for 0.2-1 s), physiological tremor, and in
  35 % of them a deliberate tilt (pouring, inspecting) that swings the tracked
  point about the hand;
* ``pushed``: the object slid on its support 0.15-0.6 m (always constrained).

``sensor="tracking"`` observes them with the tracking protocol's marker tracker
(50 Hz, sub-mm noise) on its table and box, ``sensor="vision"`` with the vision
protocol's stereo camera (30 Hz, cm-scale depth noise, occlusion by the hand)
on its table.

Seeds: :data:`TUNING_SEEDS` are the ones the ``default`` path test's thresholds
were chosen on; :data:`HELD_OUT_SEEDS` were not looked at while choosing them.
Both differ from the protocols' usual seeds 0-2 (and every case draws from its
own stream, ``[seed, 80 + protocol, 0, case]``, so no case repeats a protocol's
sequence).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from integration.demonstrations.bodies import (
    TRACKING_OBJECTS,
    VISION_OBJECTS,
    ObjectModel,
    tracking_object,
    vision_object,
)
from integration.demonstrations.protocols import (
    PROTOCOL_ID,
    TRACKING_BOX,
    TRACKING_TABLE,
    VISION_TABLE,
    Demonstration,
    SequenceSpec,
    synthesize_demonstration,
    vision_camera,
)
from integration.demonstrations.sensors import TrackingSensor
from knowledge.errors import ConfigurationError
from knowledge.records.scene import ObjectSpec, Scene, Surface

logger = logging.getLogger(__name__)

#: Case kinds and their shares of the cases.
CASE_WEIGHTS: dict[str, float] = {
    "arbitrary-return": 0.2,
    "arbitrary-elsewhere": 0.25,
    "line": 0.2,
    "curve": 0.25,
    "pushed": 0.1,
}
#: Lift above the higher support of lifted cases, m.
LIFT_HEIGHT = (0.02, 0.25)
#: Sideways bow of curves, m.
BOW = (0.0, 0.25)
#: Share of lifted (non-pushed) cases with a deliberate tilt.
ROTATION_FRACTION = 0.35
#: Seeds the ``default`` path test's thresholds were chosen on.
TUNING_SEEDS = (100, 101, 102)
#: Seeds no threshold was chosen on (reported only).
HELD_OUT_SEEDS = (200, 201, 202, 203, 204)
SENSORS = ("tracking", "vision")
_CASE_STREAM = 80
_DEG = np.pi / 180.0


@dataclass(frozen=True, eq=False)
class PathCases:
    """Generated path-shape cases of one seed and sensor.

    Attributes
    ----------
    sensor : str
        ``"tracking"`` or ``"vision"``.
    seed : int
    scene : Scene
        Support surfaces and the objects' classes and grasps.
    demonstrations : tuple of Demonstration
        One per case; ``path`` is the truth, ``movement`` the kind of movement,
        ``start_place == end_place`` for the cases that return.
    kinds : tuple of str
        The case kind of each demonstration (keys of :data:`CASE_WEIGHTS`).
    """

    sensor: str
    seed: int
    scene: Scene
    demonstrations: tuple[Demonstration, ...]
    kinds: tuple[str, ...]


def _case_style(model: ObjectModel) -> ObjectModel:
    """``model`` with the cases' lift and bow ranges."""
    return replace(model, style=replace(model.style, lift_height=LIFT_HEIGHT, bow=BOW))


def _on(surface: Surface, xy: np.ndarray, margin: float) -> bool:
    """Whether ``xy`` (2,), m, lies on ``surface`` at least ``margin`` m inside its edges."""
    return bool(np.all(np.abs(xy - surface.center[:2]) <= surface.size / 2 - margin))


def _surface_point(rng: np.random.Generator, surface: Surface, margin: float) -> np.ndarray:
    """A uniform point on ``surface``, ``margin`` m inside its edges; the base position, m."""
    half = surface.size / 2 - margin
    p = surface.center.copy()
    p[:2] += rng.uniform(-half, half)
    return p


def _places(rng: np.random.Generator, kind: str, surfaces: tuple[Surface, ...],
            distance: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Start and end base positions of one case, m.

    The first surface is the table; a raised surface (the tracking box) is the
    start or the end of 20 % of the lifted cases that move elsewhere.
    """
    table, margin = surfaces[0], 0.06
    raised = surfaces[1:] if kind not in ("pushed", "arbitrary-return") else ()
    start_s = end_s = table
    if raised and rng.random() < 0.2:
        if rng.random() < 0.5:
            start_s = raised[0]
        else:
            end_s = raised[0]
    for _ in range(200):
        start = _surface_point(rng, start_s, margin)
        if start_s is table and any(_on(s, start[:2], -0.05) for s in raised):
            continue  # not under the box
        if kind == "arbitrary-return":
            end = start.copy()
            end[:2] += np.clip(rng.normal(0.0, 0.015, 2), -0.04, 0.04)
            return start, end
        if end_s is not table:
            end = _surface_point(rng, end_s, margin)
        else:
            ang = rng.uniform(0.0, 2 * np.pi)
            end = start.copy()
            end[:2] += rng.uniform(*distance) * np.array([np.cos(ang), np.sin(ang)])
            end[2] = table.center[2]
            if not _on(table, end[:2], margin) or any(_on(s, end[:2], -0.05) for s in raised):
                continue
        if float(np.linalg.norm(end[:2] - start[:2])) >= 0.8 * distance[0]:
            return start, end
    raise ConfigurationError("no pair of places fits on the cases' surfaces")  # pragma: no cover


def path_cases(seed: int, n_actions: int = 200, sensor: str = "tracking", *,
               ideal: bool = False) -> PathCases:
    """Generate ``n_actions`` single-action recordings for the path test.

    Parameters
    ----------
    seed : int
        Seeds everything; the same seed gives identical arrays.
    n_actions : int
        Number of cases; their kinds are drawn with :data:`CASE_WEIGHTS`.
    sensor : {"tracking", "vision"}
        The tracking protocol's tracker (50 Hz) on its table and box, or the
        vision protocol's stereo camera (30 Hz) on its table.
    ideal : bool
        True poses on the nominal grid (no sensor effects).

    Returns
    -------
    PathCases
    """
    if sensor not in SENSORS:
        raise ConfigurationError(f"sensor must be one of {SENSORS}, got {sensor!r}")
    pid = PROTOCOL_ID[sensor]
    rng = np.random.default_rng([seed, _CASE_STREAM + pid, 0, 0, 0])
    if sensor == "tracking":
        models = [_case_style(tracking_object(name, rng)) for name in TRACKING_OBJECTS]
        surfaces: tuple[Surface, ...] = (TRACKING_TABLE, TRACKING_BOX)
        tracker, camera, lifted, pushed = TrackingSensor(), None, (0.2, 0.9), (0.15, 0.6)
    else:
        models = [_case_style(vision_object(name, rng)) for name in VISION_OBJECTS]
        surfaces = (VISION_TABLE,)
        tracker, camera, lifted, pushed = None, vision_camera(seed), (0.15, 0.75), (0.15, 0.5)
    kinds_all = list(CASE_WEIGHTS)
    weights = np.array([CASE_WEIGHTS[k] for k in kinds_all])
    demos, kinds = [], []
    for k in range(n_actions):
        rng_h = np.random.default_rng([seed, _CASE_STREAM + pid, 0, k + 1, 0])
        rng_s = np.random.default_rng([seed, _CASE_STREAM + pid, 0, k + 1, 1])
        kind = str(rng_h.choice(kinds_all, p=weights / weights.sum()))
        movement = "arbitrary" if kind.startswith("arbitrary") else kind
        rotation = movement != "pushed" and bool(rng_h.random() < ROTATION_FRACTION)
        model = models[k % len(models)]
        start, end = _places(rng_h, kind, surfaces, pushed if kind == "pushed" else lifted)
        label = f"case-{k + 1}"
        spec = SequenceSpec(k + 1, movement, rotation, f"{label}:start",
                            f"{label}:start" if kind == "arbitrary-return" else f"{label}:end")
        demo, _ = synthesize_demonstration(protocol=sensor, spec=spec, sequence=k + 1, model=model,
                                           start_base=start, start_yaw=rng_h.uniform(-np.pi, np.pi),
                                           end_base=end, rng_h=rng_h, rng_s=rng_s, ideal=ideal,
                                           tracker=tracker, camera=camera)
        demos.append(demo)
        kinds.append(kind)
    scene = Scene(f"path-cases-{sensor}", surfaces=surfaces,
                  objects={m.name: ObjectSpec(m.class_name, m.grasp) for m in models})
    logger.debug("generated %d %s path cases (seed %d, ideal=%s)", n_actions, sensor, seed, ideal)
    return PathCases(sensor, seed, scene, tuple(demos), tuple(kinds))


@dataclass(frozen=True)
class PathScores:
    """The path test's decisions on path cases scored against their truth.

    Attributes
    ----------
    n : int
        Cases.
    by_kind : dict of str to (int, int)
        Per case kind: cases, and those called arbitrary.
    """

    n: int
    by_kind: dict[str, tuple[int, int]]

    def _count(self, arbitrary: bool) -> tuple[int, int]:
        kinds = [v for k, v in self.by_kind.items() if k.startswith("arbitrary") == arbitrary]
        return sum(v[0] for v in kinds), sum(v[1] for v in kinds)

    @property
    def found(self) -> float:
        """Share of the arbitrary cases called arbitrary (NaN without any)."""
        n, hit = self._count(True)
        return hit / n if n else float("nan")

    @property
    def false_arbitrary(self) -> float:
        """Share of the constrained cases called arbitrary (NaN without any)."""
        n, hit = self._count(False)
        return hit / n if n else float("nan")

    @property
    def accuracy(self) -> float:
        """Share of all cases decided as their truth."""
        n_arb, hit = self._count(True)
        n_con, false = self._count(False)
        return (hit + n_con - false) / self.n if self.n else float("nan")

    def rate(self, kind: str) -> float:
        """Share of the cases of ``kind`` called arbitrary."""
        n, hit = self.by_kind.get(kind, (0, 0))
        return hit / n if n else float("nan")


def score_paths(kinds: list[str] | tuple[str, ...], decided: list[str]) -> PathScores:
    """Score path decisions (``"arbitrary"`` / ``"constrained"``) of cases of the given kinds."""
    if len(kinds) != len(decided):
        raise ConfigurationError(f"{len(kinds)} cases but {len(decided)} decisions")
    by_kind: dict[str, tuple[int, int]] = {}
    for kind, path in zip(kinds, decided, strict=True):
        n, hit = by_kind.get(kind, (0, 0))
        by_kind[kind] = (n + 1, hit + (path == "arbitrary"))
    return PathScores(len(kinds), dict(sorted(by_kind.items())))
