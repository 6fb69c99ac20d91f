"""The paper's two recording protocols (Section III, Tables I and IV) as generated demonstrations.

Each sequence is one recording: the object rests 0.5-1.5 s, is grasped, handled
as the table row says, released, and rests 0.5-1.5 s. The sequences of one
object are recorded in table order and chain: each starts where the previous
left the object (both tables happen to chain place to place).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from integration.demonstrations.bodies import (
    TRACKING_OBJECTS,
    VISION_OBJECTS,
    ObjectModel,
    tracking_object,
    vision_object,
)
from integration.demonstrations.motion import ActionPlan, nominal_duration, synthesize_action
from integration.demonstrations.rotations import yaw_rotation
from integration.demonstrations.sensors import StereoCamera, TrackingSensor
from integration.demonstrations.signals import smoothstep
from knowledge.errors import ConfigurationError
from knowledge.records.scene import ObjectSpec, Scene, Surface
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory

logger = logging.getLogger(__name__)

_DEG = np.pi / 180.0


class SequenceSpec(NamedTuple):
    """One row of Table I or IV.

    Attributes
    ----------
    sequence : int
        1-based row (Table I: 1..18; Table IV: 1..10, sequence ``n`` uses row ``(n - 1) % 10 + 1``).
    movement : str
        ``"line"``, ``"pushed"``, ``"curve"`` or ``"arbitrary"``.
    rotation : bool
    start_place, end_place : str
    """

    sequence: int
    movement: str
    rotation: bool
    start_place: str
    end_place: str


_PAIRS = (("table-start", "box"), ("box", "table-start"),
          ("table-start", "corner"), ("corner", "table-start"))

#: Table I (tracking data), rows 1..18.
TABLE_I: tuple[SequenceSpec, ...] = (
    SequenceSpec(1, "line", False, *_PAIRS[0]),
    SequenceSpec(2, "line", False, *_PAIRS[1]),
    SequenceSpec(3, "pushed", False, *_PAIRS[2]),
    SequenceSpec(4, "pushed", False, *_PAIRS[3]),
    *(SequenceSpec(5 + i, "curve", False, *p) for i, p in enumerate(_PAIRS)),
    *(SequenceSpec(9 + i, "line", True, *p) for i, p in enumerate(_PAIRS)),
    *(SequenceSpec(13 + i, "curve", True, *p) for i, p in enumerate(_PAIRS)),
    SequenceSpec(17, "arbitrary", False, "table-start", "table-start"),
    SequenceSpec(18, "arbitrary", True, "table-start", "table-start"),
)

#: Table IV (vision data), rows 1..10.
TABLE_IV: tuple[SequenceSpec, ...] = (
    SequenceSpec(1, "pushed", False, "br", "tl"),
    SequenceSpec(2, "pushed", False, "tl", "bl"),
    SequenceSpec(3, "curve", False, "bl", "br"),
    SequenceSpec(4, "arbitrary", False, "br", "br"),
    SequenceSpec(5, "curve", False, "br", "tl"),
    SequenceSpec(6, "curve", False, "tl", "br"),
    SequenceSpec(7, "curve", True, "br", "tr"),
    SequenceSpec(8, "curve", True, "tr", "br"),
    SequenceSpec(9, "curve", True, "br", "bl"),
    SequenceSpec(10, "curve", True, "bl", "br"),
)

TABLE_HEIGHT = 0.75
#: Tracking scene: table 1.6 x 1.0 m, a box on it whose top is 0.13 m above the table.
TRACKING_TABLE = Surface("table", np.array([0.0, 0.0, TABLE_HEIGHT]), np.array([0.0, 0.0, 1.0]),
                         np.array([1.6, 1.0]))
TRACKING_BOX = Surface("box", np.array([-0.45, 0.15, TABLE_HEIGHT + 0.13]), np.array([0.0, 0.0, 1.0]),
                       np.array([0.30, 0.25]))
#: Where objects stand (centre of the base on the support), m.
TRACKING_PLACES = {
    "table-start": np.array([0.08, -0.05, TABLE_HEIGHT]),
    "box": TRACKING_BOX.center.copy(),
    "corner": np.array([0.62, 0.34, TABLE_HEIGHT]),
}
_TRACKING_SURFACE = {"table-start": TRACKING_TABLE, "box": TRACKING_BOX, "corner": TRACKING_TABLE}
#: A place on the floor beside the tracking table's right end (x 0.8 m), 0.3 m clear of it
#: and on no surface of the scene: where the demo puts the cup (centre of the base), m.
TRACKING_FLOOR = np.array([1.10, -0.15, 0.0])
#: Where people aim at around :data:`TRACKING_FLOOR` (not a surface of the scene).
_TRACKING_FLOOR_SURFACE = Surface("floor", TRACKING_FLOOR.copy(), np.array([0.0, 0.0, 1.0]),
                                  np.array([0.3, 0.3]))

#: Vision scene: a 1.0 x 0.7 m table seen from the robot's head camera at y < 0
#: ("bottom" of the image = the near edge, "right" = +x). Places inset 0.12 m.
VISION_TABLE = Surface("table", np.array([0.0, 0.0, TABLE_HEIGHT]), np.array([0.0, 0.0, 1.0]),
                       np.array([1.0, 0.7]))
VISION_PLACES = {
    "br": np.array([0.38, -0.23, TABLE_HEIGHT]),
    "bl": np.array([-0.38, -0.23, TABLE_HEIGHT]),
    "tr": np.array([0.38, 0.23, TABLE_HEIGHT]),
    "tl": np.array([-0.38, 0.23, TABLE_HEIGHT]),
}
#: Camera 1.6 m above the floor, 1.05 m in front of the table centre: ~39 degrees
#: below horizontal, 1.2-1.6 m from the places.
VISION_CAMERA_POSITION = np.array([0.0, -1.05, 1.60])

#: Each protocol's number in the seed streams (``[seed, PROTOCOL_ID[protocol], ...]``).
PROTOCOL_ID = {"tracking": 1, "vision": 2}


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One generated recording of one action.

    Attributes
    ----------
    protocol : str
        ``"tracking"`` or ``"vision"``.
    object : str
        Tracked body name.
    class_name : str
        Atlas class.
    sequence : int
        1-based number in Table I (1..18) or Table IV (1..40).
    trajectory : Trajectory
        The sensor's output for the whole recording (rest, action, rest), sensor clock.
    grasp_start, grasp_end : float
        True times of the grasp and the release, s, sensor clock.
    movement : str
        ``"line"``, ``"pushed"``, ``"curve"`` or ``"arbitrary"``.
    rotation : bool
        Ground truth: tilted relative to gravity during the action.
    mode : str
        ``"lift"`` or ``"push"``.
    path : str
        ``"constrained"`` or ``"arbitrary"``.
    start_place, end_place : str
    grasp : str or None
    start_position, end_position : ndarray, shape (3,)
        True rest positions of the tracked point before the grasp and after the release, m.
    peak_tilt : float
        Ground truth largest tilt of the object from upright during the action, rad.
    """

    protocol: str
    object: str
    class_name: str
    sequence: int
    trajectory: Trajectory
    grasp_start: float
    grasp_end: float
    movement: str
    rotation: bool
    mode: str
    path: str
    start_place: str
    end_place: str
    grasp: str | None
    start_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    end_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    peak_tilt: float = 0.0

    @property
    def grasped(self) -> np.ndarray:
        """Whether each sample lies between grasp and release, bool (T,)."""
        t = self.trajectory.t
        return (t >= self.grasp_start) & (t <= self.grasp_end)

    def to_recording(self, with_grasp_flag: bool = True) -> Recording:
        """This demonstration as a one-body :class:`~knowledge.trajectories.recording.Recording`.

        Parameters
        ----------
        with_grasp_flag : bool
            Set ``TrackedBody.grasped`` from the true grasp and release times.
        """
        body = TrackedBody(self.object, self.trajectory, self.grasped if with_grasp_flag else None)
        return Recording(f"generated:{self.protocol}:{self.object}:seq={self.sequence}",
                         {self.object: body})


@dataclass(frozen=True, eq=False)
class Protocol:
    """A recording protocol and its generated demonstrations.

    Attributes
    ----------
    name : str
        ``"tracking"`` or ``"vision"``.
    rate_hz : float
        Nominal sensor rate (50 or 30).
    places : dict of str to ndarray, shape (3,)
        Place name to where an object stands there: the centre of its base on the
        support surface, m. The tracked point rests above it at the object's own
        height (see ``Demonstration.start_position``).
    scene : Scene
        The support surfaces (table; box top) and the objects' classes and grasps.
    demonstrations : tuple of Demonstration
        In table order per object, objects in order.
    camera_position : ndarray, shape (3,), or None
        The vision protocol's camera optical centre, m.
    """

    name: str
    rate_hz: float
    places: dict[str, np.ndarray]
    scene: Scene
    demonstrations: tuple[Demonstration, ...]
    camera_position: np.ndarray | None = None


def _place_target(rng: np.random.Generator, nominal: np.ndarray, surface: Surface,
                  sigma: float) -> np.ndarray:
    """Where a person actually sets an object down when aiming at ``nominal``."""
    p = nominal.copy()
    margin = 0.035
    lim = np.minimum(np.abs(surface.size / 2 - margin), 0.05)
    p[:2] = nominal[:2] + np.clip(rng.normal(0.0, sigma, 2), -lim, lim)
    # stay on the surface
    lo = surface.center[:2] - surface.size / 2 + margin
    hi = surface.center[:2] + surface.size / 2 - margin
    p[:2] = np.clip(p[:2], lo, hi)
    return p


def _occlusion(rel: np.ndarray, duration: float, adjust: float, settle: float,
               rng: np.random.Generator) -> np.ndarray:
    """How much the hand hides the object, 0..1, at times ``rel`` from the grasp (s)."""
    approach = rng.uniform(0.3, 0.7)
    retract = rng.uniform(0.3, 0.7)
    full = rng.uniform(0.7, 0.95)
    carry = rng.uniform(0.2, 0.5)
    occ = np.zeros_like(rel)
    before = rel < 0
    occ[before] = full * smoothstep((rel[before] + approach) / approach)
    after = rel > duration
    occ[after] = full * (1.0 - smoothstep((rel[after] - duration) / retract))
    held = ~before & ~after
    r = rel[held]
    grip = np.maximum(1.0 - smoothstep((r - adjust) / 0.4), smoothstep((r - (duration - settle - 0.4)) / 0.4))
    occ[held] = carry + (full - carry) * grip
    return occ


def synthesize_demonstration(*, protocol: str, spec: SequenceSpec, sequence: int, model: ObjectModel,
                             start_base: np.ndarray, start_yaw: float, end_base: np.ndarray,
                             rng_h: np.random.Generator, rng_s: np.random.Generator, ideal: bool,
                             tracker: TrackingSensor | None, camera: StereoCamera | None,
                             ) -> tuple[Demonstration, float]:
    """Generate one sequence; returns it and the object's heading after the release."""
    dist = float(np.linalg.norm(end_base[:2] - start_base[:2]))
    duration = nominal_duration(rng_h, spec.movement, spec.rotation, dist, model.style.duration_factor)
    plan = ActionPlan(spec.movement, spec.rotation, start_base, start_yaw, end_base, duration)
    rest_before = rng_h.uniform(0.5, 1.5)
    rest_after = rng_h.uniform(0.5, 1.5)
    total = rest_before + duration + rest_after
    rate = tracker.rate_hz if tracker is not None else camera.rate_hz
    clock = rng_s.uniform(10.0, 5000.0)
    if camera is not None and not ideal:
        t = camera.frame_times(rng_s, total)
    else:
        t = np.arange(int(np.floor(total * rate)) + 1) / rate
    rel = t - rest_before
    held = (rel >= 0.0) & (rel <= duration)
    motion = synthesize_action(rng_h, plan, model, rel[held])
    n = t.shape[0]
    base = np.empty((n, 3))
    quat = np.empty((n, 4))
    before, after = rel < 0.0, rel > duration
    base[before] = start_base
    quat[before] = yaw_rotation(start_yaw).as_quat()
    base[held] = motion.base
    quat[held] = motion.orientation
    base[after] = motion.end_base
    quat[after] = yaw_rotation(motion.end_yaw).as_quat()
    pos, ori = model.tracked_pose(base, quat)
    start_pos = model.tracked_pose(start_base[None], yaw_rotation(start_yaw).as_quat()[None])[0][0]
    end_pos = model.tracked_pose(motion.end_base[None], yaw_rotation(motion.end_yaw).as_quat()[None])[0][0]
    if ideal:
        keep = np.ones(n, dtype=bool)
        ori = Rotation.from_quat(ori).as_quat(canonical=True)
    elif tracker is not None:
        obs = tracker.observe(rng_s, pos, ori, held)
        pos, ori, keep = obs.position, obs.orientation, obs.delivered
    else:
        occ = _occlusion(rel, duration, motion.adjust, motion.settle, rng_s)
        direction = rng_s.normal(size=3)
        bias = direction / np.linalg.norm(direction) * rng_s.uniform(0.003, 0.012)
        obs = camera.observe(rng_s, pos, ori, occ, bias)
        pos, ori, keep = obs.position, obs.orientation, obs.delivered
    traj = Trajectory(clock + t[keep], pos[keep], ori[keep], name=model.name)
    demo = Demonstration(
        protocol=protocol, object=model.name, class_name=model.class_name, sequence=sequence,
        trajectory=traj, grasp_start=clock + rest_before, grasp_end=clock + rest_before + duration,
        movement=spec.movement, rotation=spec.rotation,
        mode="push" if spec.movement == "pushed" else "lift",
        path="arbitrary" if spec.movement == "arbitrary" else "constrained",
        start_place=spec.start_place, end_place=spec.end_place, grasp=model.grasp,
        start_position=start_pos, end_position=end_pos, peak_tilt=motion.peak_tilt,
    )
    return demo, motion.end_yaw


def _run(protocol: str, seed: int, models: list[ObjectModel], rows: list[tuple[int, int, SequenceSpec]],
         places: dict[str, np.ndarray], surfaces: dict[str, Surface], sigma: float, ideal: bool,
         tracker: TrackingSensor | None, camera: StereoCamera | None) -> tuple[Demonstration, ...]:
    pid = PROTOCOL_ID[protocol]
    demos = []
    state: dict[int, tuple[str, np.ndarray, float]] = {}  # object index -> (place, base, yaw)
    for oi, sequence, spec in rows:
        rng_h = np.random.default_rng([seed, pid, oi + 1, sequence, 0])
        rng_s = np.random.default_rng([seed, pid, oi + 1, sequence, 1])
        place, base, yaw = state.get(oi, (None, None, None))
        if place != spec.start_place:  # someone set the object down there beforehand
            base = _place_target(rng_h, places[spec.start_place], surfaces[spec.start_place], sigma)
            yaw = rng_h.uniform(-np.pi, np.pi)
        end_base = _place_target(rng_h, places[spec.end_place], surfaces[spec.end_place], sigma)
        demo, end_yaw = synthesize_demonstration(
            protocol=protocol, spec=spec, sequence=sequence, model=models[oi], start_base=base,
            start_yaw=yaw, end_base=end_base, rng_h=rng_h, rng_s=rng_s, ideal=ideal,
            tracker=tracker, camera=camera)
        state[oi] = (spec.end_place, end_base, end_yaw)
        demos.append(demo)
    logger.debug("generated %d %s demonstrations (seed %d, ideal=%s)", len(demos), protocol, seed, ideal)
    return tuple(demos)


def _tracking_models(seed: int) -> list[ObjectModel]:
    """The tracking protocol's object models, in :data:`TRACKING_OBJECTS` order, as ``seed`` draws them."""
    rng = np.random.default_rng([seed, 1, 0, 0, 0])
    return [tracking_object(name, rng) for name in TRACKING_OBJECTS]


def tracking_sequences(seed: int, obj: str, specs: Sequence[SequenceSpec], *,
                       places: Mapping[str, np.ndarray] | None = None,
                       surfaces: Mapping[str, Surface] | None = None) -> tuple[Demonstration, ...]:
    """More sequences of one object of the tracking protocol: the same object, person and tracker.

    What the demo injects after the protocol (the cup put on the floor):
    sequences with numbers after Table I's (``spec.sequence`` > 18) draw their
    own streams ``[seed, 1, object, sequence, ...]``, so they never repeat one
    of the protocol's. The first starts at its place as a person would have set
    the object down there; the rest chain.

    Parameters
    ----------
    seed : int
        The protocol's seed (the object's model is the protocol's).
    obj : str
        One of :data:`TRACKING_OBJECTS`.
    specs : sequence of SequenceSpec
        Their ``sequence`` numbers must be above Table I's (19 on).
    places, surfaces : mapping, optional
        Place name to base position (m) and to the surface people aim at there;
        default :data:`TRACKING_PLACES` and the protocol's surfaces, with
        ``"floor"`` (:data:`TRACKING_FLOOR`, on no surface of the scene) added.

    Returns
    -------
    tuple of Demonstration

    Raises
    ------
    ConfigurationError
        An unknown object or place, or a sequence number of Table I's.
    """
    if obj not in TRACKING_OBJECTS:
        raise ConfigurationError(f"no tracking object {obj!r}; known: {', '.join(TRACKING_OBJECTS)}")
    places = dict(places) if places is not None else {**TRACKING_PLACES, "floor": TRACKING_FLOOR}
    surfaces = dict(surfaces) if surfaces is not None else {**_TRACKING_SURFACE,
                                                           "floor": _TRACKING_FLOOR_SURFACE}
    for spec in specs:
        if spec.sequence <= len(TABLE_I):
            raise ConfigurationError(f"sequence {spec.sequence} is one of Table I's (1..{len(TABLE_I)})")
        for place in (spec.start_place, spec.end_place):
            if place not in places or place not in surfaces:
                raise ConfigurationError(f"no place {place!r}; known: {', '.join(sorted(places))}")
    oi = TRACKING_OBJECTS.index(obj)
    models = _tracking_models(seed)
    rows = [(oi, spec.sequence, spec) for spec in specs]
    return _run("tracking", seed, models, rows, places, surfaces, 0.015, False, TrackingSensor(), None)


def tracking_protocol(seed: int = 0, *, ideal: bool = False) -> Protocol:
    """The tracking-data experiment: 5 objects x 18 sequences of Table I, 50 Hz marker tracking.

    Parameters
    ----------
    seed : int
        Seeds everything; the same seed gives identical arrays.
    ideal : bool
        Return the true poses of the tracked frame on the nominal 50 Hz grid
        (same human motions, same clock offsets; no noise, repeats or lost frames).

    Returns
    -------
    Protocol
        90 demonstrations: ``milk``, ``spoon``, ``cup-handle``, ``cup-side``, ``vase``,
        each sequences 1..18.
    """
    models = _tracking_models(seed)
    rows = [(oi, spec.sequence, spec) for oi in range(len(models)) for spec in TABLE_I]
    demos = _run("tracking", seed, models, rows, TRACKING_PLACES, _TRACKING_SURFACE, 0.015, ideal,
                 TrackingSensor(), None)
    scene = Scene("tracking-lab", surfaces=(TRACKING_TABLE, TRACKING_BOX),
                  objects={m.name: ObjectSpec(m.class_name, m.grasp) for m in models})
    return Protocol("tracking", 50.0, {k: v.copy() for k, v in TRACKING_PLACES.items()}, scene, demos)


def vision_camera(seed: int = 0) -> StereoCamera:
    """The vision protocol's stereo camera with its (seeded) extrinsic calibration error.

    The error is drawn once per protocol: rotation about each axis N(0, 0.15 deg)
    about the optical centre, translation N(0, 2 mm) per axis.
    """
    rng = np.random.default_rng([seed, 2, 0, 0, 1])
    rot = Rotation.from_rotvec(rng.normal(0.0, 0.15 * _DEG, 3)).as_quat()
    return StereoCamera(VISION_CAMERA_POSITION.copy(), calibration_rotation=rot,
                        calibration_translation=rng.normal(0.0, 0.002, 3))


def vision_protocol(seed: int = 0, *, ideal: bool = False) -> Protocol:
    """The vision-data experiment: 40 sequences of Table IV, 30 Hz stereo camera.

    Sequence ``n`` uses ``object-((n - 1) // 10 + 1)`` and row ``(n - 1) % 10 + 1``.
    The objects stand in for the paper's unnamed ones: ``object-1`` a box,
    ``object-2`` a bottle, ``object-3`` a mug, ``object-4`` a can; all held in a power grasp.

    Parameters
    ----------
    seed : int
    ideal : bool
        True poses on the nominal 30 Hz grid (no jitter, noise, occlusion,
        outliers, calibration error or lost frames).

    Returns
    -------
    Protocol
    """
    rng = np.random.default_rng([seed, 2, 0, 0, 0])
    models = [vision_object(name, rng) for name in VISION_OBJECTS]
    rows = [((n - 1) // 10, n, TABLE_IV[(n - 1) % 10]) for n in range(1, 41)]
    camera = vision_camera(seed)
    surfaces = {k: VISION_TABLE for k in VISION_PLACES}
    demos = _run("vision", seed, models, rows, VISION_PLACES, surfaces, 0.02, ideal, None, camera)
    scene = Scene("vision-lab", surfaces=(VISION_TABLE,),
                  objects={m.name: ObjectSpec(m.class_name, m.grasp) for m in models})
    return Protocol("vision", 30.0, {k: v.copy() for k, v in VISION_PLACES.items()}, scene, demos,
                    camera_position=VISION_CAMERA_POSITION.copy())
