"""A continuous multi-object observation log: one person, two hands, many objects.

The person stands at the front (``y < 0``) of a table with a shelf board on it.
Each hand in turn waits, reaches for a resting object (0.6-1.2 s), grasps it,
handles it (an action between the object's places, or about one episode in
eight merely holds and jiggles it in place, which is *not* an action), releases
it and withdraws. The two hands work concurrently, so actions of different
objects overlap in time; an object rests at least 1-4 s between episodes. Each
object uses three of the five places, always standing in its own slot there
(within 7 cm of the place centre; objects do not collide). Everything is
observed by a 50 Hz marker tracker (see :class:`TrackingSensor`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from integration.demonstrations.bodies import ObjectModel, continuous_object
from integration.demonstrations.motion import (
    ActionMotion,
    ActionPlan,
    nominal_duration,
    synthesize_action,
)
from integration.demonstrations.rotations import slerp, yaw_rotation
from integration.demonstrations.sensors import TrackingSensor
from integration.demonstrations.signals import smooth_noise, smoothstep, tremor
from knowledge.errors import ConfigurationError
from knowledge.records.scene import ObjectSpec, Scene, Surface
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory

logger = logging.getLogger(__name__)

_TABLE = Surface("table", np.array([0.0, 0.0, 0.75]), np.array([0.0, 0.0, 1.0]), np.array([1.8, 0.9]))
_SHELF = Surface("shelf", np.array([0.6, 0.25, 0.90]), np.array([0.0, 0.0, 1.0]), np.array([0.4, 0.3]))

#: Places of the continuous log: where an object's base stands, m.
CONTINUOUS_PLACES: dict[str, np.ndarray] = {
    "table-left": np.array([-0.6, 0.10, 0.75]),
    "table-center": np.array([0.0, 0.15, 0.75]),
    "table-front": np.array([0.05, -0.25, 0.75]),
    "table-right": np.array([0.55, -0.25, 0.75]),
    "shelf": _SHELF.center.copy(),
}
_PLACE_SURFACE = {"table-left": "table", "table-center": "table", "table-front": "table",
                  "table-right": "table", "shelf": "shelf"}
HANDS = ("HandRight", "HandLeft")
_HAND_IDLE = {"HandRight": np.array([0.30, -0.62, 0.88]), "HandLeft": np.array([-0.30, -0.62, 0.88])}
_HOLD_FRACTION = 0.12
_MOVE_WEIGHTS = {"line": 0.3, "curve": 0.35, "pushed": 0.2, "arbitrary": 0.15}
_ROTATION_FRACTION = 0.3


@dataclass(frozen=True)
class GroundTruthAction:
    """One true action of the continuous log (held-in-place episodes are not actions).

    Attributes
    ----------
    object : str
    t_start, t_end : float
        True grasp and release times, s, the recording's clock.
    start_place, end_place : str
        Keys of :data:`CONTINUOUS_PLACES`.
    mode : str
        ``"lift"`` or ``"push"``.
    path : str
        ``"constrained"`` or ``"arbitrary"``.
    rotation : bool
    movement : str
        ``"line"``, ``"pushed"``, ``"curve"`` or ``"arbitrary"``.
    hand : str
        ``"HandRight"`` or ``"HandLeft"``.
    class_name : str
    """

    object: str
    t_start: float
    t_end: float
    start_place: str
    end_place: str
    mode: str
    path: str
    rotation: bool
    movement: str = ""
    hand: str = ""
    class_name: str = ""


@dataclass
class _Episode:
    obj: int
    hand: str
    grasp: float  # s from the start of the log
    duration: float
    reach: float
    retract: float
    idx: np.ndarray  # sample indices within [grasp, grasp + duration]
    motion: ActionMotion
    start_base: np.ndarray
    start_yaw: float
    action: GroundTruthAction | None


def _slots(rng: np.random.Generator, n_objects: int) -> np.ndarray:
    """Per object and place, the object's own spot offset (n_objects, n_places, 3), m."""
    r = 0.07 * np.sqrt(rng.uniform(0.0, 1.0, (n_objects, len(CONTINUOUS_PLACES))))
    a = rng.uniform(0.0, 2 * np.pi, (n_objects, len(CONTINUOUS_PLACES)))
    off = np.zeros((n_objects, len(CONTINUOUS_PLACES), 3))
    off[..., 0], off[..., 1] = r * np.cos(a), r * np.sin(a)
    return off


def continuous_log_scene(n_objects: int = 4, with_hands: bool = False) -> Scene:
    """The scene description of :func:`continuous_log` (surfaces, object classes, hands).

    Parameters
    ----------
    n_objects : int
    with_hands : bool
        List the tracked hands (as the log has them when generated with hands).
    """
    objects = {}
    for j in range(n_objects):
        m = continuous_object(j, np.random.default_rng(0))
        objects[m.name] = ObjectSpec(m.class_name, m.grasp)
    return Scene("continuous-log", surfaces=(_TABLE, _SHELF), objects=objects,
                 hands=HANDS if with_hands else ())


def _choose_action(rng: np.random.Generator, place: str, own_places: list[str]) -> tuple[str, bool, str]:
    """(movement, rotation, end place) for an object resting at ``place``."""
    kinds = list(_MOVE_WEIGHTS)
    w = np.array([_MOVE_WEIGHTS[k] for k in kinds])
    movement = str(rng.choice(kinds, p=w / w.sum()))
    others = [p for p in own_places if p != place]
    if movement == "pushed":
        same = [p for p in others if _PLACE_SURFACE[p] == _PLACE_SURFACE[place]]
        if same:
            return movement, False, str(rng.choice(same))
        movement = "line"
    if movement == "arbitrary" and rng.random() < 0.5:
        end = place
    else:
        end = str(rng.choice(others))
    return movement, bool(rng.random() < _ROTATION_FRACTION), end


def _schedule(seed: int, models: list[ObjectModel], own_places: list[list[str]], slots: np.ndarray,
              duration_s: float, rate_hz: float, clock: float) -> tuple[list[_Episode], list]:
    """Plan and synthesise every episode; returns them and each object's initial (place, base, yaw)."""
    rng = np.random.default_rng([seed, 3, 1])
    names = list(CONTINUOUS_PLACES)
    n_obj = len(models)
    state = []
    for j in range(n_obj):
        place = own_places[j][int(rng.integers(len(own_places[j])))]
        base = CONTINUOUS_PLACES[place] + slots[j, names.index(place)]
        state.append((place, base, float(rng.uniform(-np.pi, np.pi))))
    initial = list(state)
    free_at = {h: float(rng.uniform(0.5, 3.0)) for h in HANDS}
    busy_until = np.full(n_obj, 1.0)
    uses = np.zeros(n_obj)
    episodes: list[_Episode] = []
    n_samples = int(round(duration_s * rate_hz))
    while np.isfinite(min(free_at.values())):
        hand = min(free_at, key=free_at.get)
        t = free_at[hand] + rng.uniform(0.3, 3.0)
        reach = rng.uniform(0.6, 1.2)
        cand = np.flatnonzero(busy_until <= t + reach)
        if cand.size == 0:
            free_at[hand] = float(busy_until.min()) - reach + 0.05
            continue
        # a hand prefers objects on its own side of the body and objects handled less often
        side = 1.0 if hand == "HandRight" else -1.0
        x = np.array([state[k][1][0] for k in cand])
        w = np.exp(-np.maximum(0.0, -side * x) / 0.25) / (1.0 + uses[cand])
        j = int(rng.choice(cand, p=w / w.sum()))
        model = models[j]
        place, base, yaw = state[j]
        ep_rng = np.random.default_rng([seed, 3, 2, len(episodes)])
        if ep_rng.random() < _HOLD_FRACTION:
            movement, rotation, end_place = "hold", False, place
            end_base = base.copy()
            end_base[:2] += np.clip(ep_rng.normal(0.0, 0.001, 2), -0.003, 0.003)
        else:
            movement, rotation, end_place = _choose_action(ep_rng, place, own_places[j])
            spot = CONTINUOUS_PLACES[end_place] + slots[j, names.index(end_place)]
            end_base = spot.copy()
            end_base[:2] += np.clip(ep_rng.normal(0.0, 0.01, 2), -0.025, 0.025)
        dist = float(np.linalg.norm(end_base[:2] - base[:2]))
        duration = nominal_duration(ep_rng, movement, rotation, dist, model.style.duration_factor)
        grasp = t + reach
        retract = float(rng.uniform(0.5, 1.0))
        if grasp + duration + retract + 0.5 > duration_s:
            free_at[hand] = np.inf
            continue
        i0 = int(np.ceil(grasp * rate_hz - 1e-9))
        i1 = min(int(np.floor((grasp + duration) * rate_hz + 1e-9)) + 1, n_samples)
        idx = np.arange(i0, i1)
        plan = ActionPlan(movement, rotation, base, yaw, end_base, duration)
        motion = synthesize_action(ep_rng, plan, model, idx / rate_hz - grasp)
        action = None
        if movement != "hold":
            action = GroundTruthAction(
                model.name, clock + grasp, clock + grasp + duration, place, end_place,
                "push" if movement == "pushed" else "lift",
                "arbitrary" if movement == "arbitrary" else "constrained",
                rotation, movement, hand, model.class_name)
        episodes.append(_Episode(j, hand, grasp, duration, reach, retract, idx, motion, base, yaw, action))
        state[j] = (end_place, motion.end_base, motion.end_yaw)
        busy_until[j] = grasp + duration + rng.uniform(1.0, 4.0)
        uses[j] += 1
        free_at[hand] = grasp + duration + retract
    return episodes, initial


def _object_arrays(model: ObjectModel, initial, episodes: list[_Episode], n: int):
    """True tracked pose and grasp flag of one object over the whole log."""
    base = np.empty((n, 3))
    quat = np.empty((n, 4))
    grasped = np.zeros(n, dtype=bool)
    _, b, yaw = initial
    cursor = 0
    for ep in episodes:
        i0 = int(ep.idx[0]) if ep.idx.size else cursor
        base[cursor:i0] = b
        quat[cursor:i0] = yaw_rotation(yaw).as_quat()
        base[ep.idx] = ep.motion.base
        quat[ep.idx] = ep.motion.orientation
        grasped[ep.idx] = True
        b, yaw = ep.motion.end_base, ep.motion.end_yaw
        cursor = int(ep.idx[-1]) + 1 if ep.idx.size else cursor
    base[cursor:] = b
    quat[cursor:] = yaw_rotation(yaw).as_quat()
    pos, ori = model.tracked_pose(base, quat)
    return pos, ori, grasped


def _hand_arrays(rng: np.random.Generator, hand: str, episodes: list[_Episode],
                 models: list[ObjectModel], t: np.ndarray, rate_hz: float):
    """True pose of one tracked hand over the whole log."""
    n = t.shape[0]
    span = max(float(t[-1]), 1.0)
    pos = _HAND_IDLE[hand] + 0.02 * smooth_noise(rng, t / span, 3, (span / 30.0, span / 8.0), 6)
    pos = pos + tremor(rng, t, 0.5e-3, 3)
    q_idle = yaw_rotation(np.pi / 2 + (0.3 if hand == "HandLeft" else -0.3)).as_quat()
    quat = np.broadcast_to(q_idle, (n, 4)).copy()
    for ep in episodes:
        if not ep.idx.size:
            continue
        model = models[ep.obj]
        hp, hq = model.hand_pose(ep.motion.base, ep.motion.orientation)
        # reach: from wherever the idle hand is to the grasp pose
        r0 = max(int(np.ceil((ep.grasp - ep.reach) * rate_hz)), 0)
        r = np.arange(r0, int(ep.idx[0]))
        if r.size:
            f = smoothstep((t[r] - (ep.grasp - ep.reach)) / ep.reach)
            pos[r] = (1 - f)[:, None] * pos[r] + f[:, None] * hp[0]
            quat[r] = slerp(quat[r0], hq[0], f)
        pos[ep.idx], quat[ep.idx] = hp, hq
        # retract: back to idle
        e0 = int(ep.idx[-1]) + 1
        e1 = min(int(np.ceil((ep.grasp + ep.duration + ep.retract) * rate_hz)), n)
        r = np.arange(e0, e1)
        if r.size:
            f = smoothstep((t[r] - (ep.grasp + ep.duration)) / ep.retract)
            pos[r] = (1 - f)[:, None] * hp[-1] + f[:, None] * pos[r]
            quat[r] = slerp(hq[-1], q_idle, f)
    return pos, quat


def continuous_log(seed: int = 0, n_objects: int = 4, duration_s: float = 120.0,
                   rate_hz: float = 50.0, with_grasp_flag: bool = True, with_hands: bool = False,
                   *, ideal: bool = False) -> tuple[Recording, list[GroundTruthAction]]:
    """Generate a continuous observation log of several objects handled by one person.

    Parameters
    ----------
    seed : int
        Seeds everything; the same arguments give identical arrays.
    n_objects : int
        Objects on the table (named ``cup-1``, ``milk-2``, ``spoon-3``, ``vase-4``, ``cup-5``, ...).
    duration_s : float
        Length of the log, s.
    rate_hz : float
        Tracker rate, Hz.
    with_grasp_flag : bool
        Set each object's ``TrackedBody.grasped`` (true from grasp to release,
        also during held-in-place episodes).
    with_hands : bool
        Add tracked bodies ``HandLeft`` and ``HandRight``.
    ideal : bool
        True poses, no tracker noise, repeats or lost frames.

    Returns
    -------
    recording : Recording
        Source ``"generated:continuous-log:seed=N"``; objects first, then hands.
    actions : list of GroundTruthAction
        The true actions in grasp-time order (held-in-place episodes excluded).

    Raises
    ------
    ConfigurationError
        For ``n_objects < 1``, ``duration_s < 10`` or ``rate_hz`` outside 5..1000.
    """
    if int(n_objects) != n_objects or n_objects < 1:
        raise ConfigurationError(f"continuous_log: n_objects must be an integer >= 1, got {n_objects!r}")
    if not duration_s >= 10.0:
        raise ConfigurationError(f"continuous_log: duration_s must be at least 10 s, got {duration_s!r}")
    if not 5.0 <= rate_hz <= 1000.0:
        raise ConfigurationError(f"continuous_log: rate_hz must be within 5..1000 Hz, got {rate_hz!r}")
    n_objects = int(n_objects)
    layout = np.random.default_rng([seed, 3, 0])
    models = [continuous_object(j, layout) for j in range(n_objects)]
    names = list(CONTINUOUS_PLACES)
    own_places = [[names[k] for k in sorted(layout.choice(len(names), 3, replace=False))]
                  for _ in range(n_objects)]
    slots = _slots(layout, n_objects)
    clock = float(layout.uniform(10.0, 5000.0))
    episodes, initial = _schedule(seed, models, own_places, slots, duration_s, rate_hz, clock)

    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    sensor = TrackingSensor(rate_hz=rate_hz)
    bodies: dict[str, TrackedBody] = {}

    def add(name: str, pos, quat, held, flag, k: int):
        if ideal:
            keep = np.ones(n, dtype=bool)
            quat = Rotation.from_quat(quat).as_quat(canonical=True)
        else:
            obs = sensor.observe(np.random.default_rng([seed, 3, 4, k]), pos, quat, held)
            pos, quat, keep = obs.position, obs.orientation, obs.delivered
        traj = Trajectory(clock + t[keep], pos[keep], quat[keep], name=name)
        bodies[name] = TrackedBody(name, traj, flag[keep] if flag is not None else None)

    for j, model in enumerate(models):
        mine = [ep for ep in episodes if ep.obj == j]
        pos, quat, grasped = _object_arrays(model, initial[j], mine, n)
        add(model.name, pos, quat, grasped, grasped if with_grasp_flag else None, j)
    if with_hands:
        for k, hand in enumerate(HANDS):
            mine = [ep for ep in episodes if ep.hand == hand]
            pos, quat = _hand_arrays(np.random.default_rng([seed, 3, 5, k]), hand, mine, models, t, rate_hz)
            add(hand, pos, quat, np.zeros(n, dtype=bool), None, n_objects + k)

    actions = sorted((ep.action for ep in episodes if ep.action is not None), key=lambda a: a.t_start)
    logger.debug("continuous log seed %d: %d objects, %d episodes, %d actions", seed, n_objects,
                 len(episodes), len(actions))
    return Recording(f"generated:continuous-log:seed={seed}", bodies), actions
