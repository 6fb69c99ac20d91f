"""A continuous multi-object observation log: one person, two hands, many objects.

The person stands at the front (``y < 0``) of a table with a shelf board on it.
Each hand in turn waits, reaches for a resting object (0.6-1.2 s), grasps it,
handles it (an action between the object's places, or about one episode in
eight merely holds and jiggles it in place, which is *not* an action), releases
it and withdraws. The two hands work concurrently, so actions of different
objects overlap in time; an object rests at least 1-4 s between episodes. Each
object uses three of the five places, always standing in its own slot there
(within 7 cm of the place centre; objects do not collide). Everything is
observed by a 50 Hz marker tracker (see :class:`TrackingSensor`), or with
``sensor="vision"`` by a stereo camera on a robot across the table (see
:class:`StereoCamera`; 30 Hz is its rate).

A :class:`~integration.demonstrations.rig.RigProperties` (``rig=``) makes the
log a real rig's and a real kitchen's: hand markers 12-30 cm from the object's
marker, hand-overs, relays, a second hand steadying, tools resting while held,
hands passing by and bracing resting objects, hand dropouts
(:func:`continuous_log_events` lists what happened where).
"""


from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from integration.demonstrations.bodies import ObjectModel, _attached_pose, continuous_object
from integration.demonstrations.motion import (
    ActionMotion,
    ActionPlan,
    nominal_duration,
    synthesize_action,
)
from integration.demonstrations.protocols import _occlusion
from integration.demonstrations.rig import RigProperties, grip_flex, hand_dropouts, marker_offset
from integration.demonstrations.rotations import random_rotation, slerp, yaw_rotation
from integration.demonstrations.sensors import StereoCamera, TrackingSensor
from integration.demonstrations.signals import plateau, smooth_noise, smoothstep, tremor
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
#: The robot's stereo camera of ``sensor="vision"``: across the table from the
#: person, 1.5 m high, 1.1-1.6 m from the places (as the vision protocol's).
CONTINUOUS_CAMERA_POSITION = np.array([0.0, 1.0, 1.5])
_SENSORS = ("tracking", "vision")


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
        ``"HandRight"`` or ``"HandLeft"`` (the hand that grasped it).
    class_name : str
    events : tuple of str
        What a rig (:class:`~integration.demonstrations.rig.RigProperties`)
        made of it: ``"hand-over"`` (taken by the other hand in mid-air),
        ``"relay"`` (put down and picked up by the other hand, or that pick-up),
        ``"steadied"`` (the other hand held it too for a while), ``"tool-rest"``
        (paused while held); empty without.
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
    events: tuple[str, ...] = ()


@dataclass(frozen=True)
class HandEvent:
    """One thing a hand did in a rig's log (:func:`continuous_log_events`).

    Attributes
    ----------
    kind : str
        ``"hold"`` (an episode's grip, action or held in place), ``"hand-over"``
        / ``"steadied"`` (the second hand's grip of a hand-over / of steadying),
        ``"pass-by"`` (a free hand close to a resting object, not taking it) or
        ``"brace"`` (a free hand holding a resting object still: no action).
    hand : str
    object : str
    t_start, t_end : float
        While the hand is at the object (in reach of it for ``"pass-by"``), s,
        the recording's clock.
    """

    kind: str
    hand: str
    object: str
    t_start: float
    t_end: float


class ActionHook(Protocol):
    """Changes what :func:`continuous_log` plans for some actions (``hook=``).

    Called for actions only (never for held-in-place episodes), with the
    object's index ``obj`` (0-based, as the log's objects) and ``index``, the
    number of the object's actions planned before this one. Without a hook
    (the default) the log is the one the seed gives;
    :mod:`~integration.demonstrations.changes` injects changes of handling
    through one.
    """

    def choose(self, obj: int, index: int, place: str, own_places: list[str],
               choice: tuple[str, bool, str]) -> tuple[str, bool, str]:
        """The action's ``(movement, rotation, end place)`` instead of the drawn ``choice``.

        ``place`` is where the object rests, ``own_places`` the three places of
        :data:`CONTINUOUS_PLACES` it uses. A ``"pushed"`` movement must end on
        the surface it starts on and cannot rotate the object.
        """
        ...

    def spot(self, obj: int, place: str) -> np.ndarray:
        """Where the object's base stands at a place not in :data:`CONTINUOUS_PLACES`, shape (3,), m."""
        ...

    def duration(self, obj: int, index: int, duration: float) -> float:
        """The action's grasp-to-release duration instead of the drawn ``duration``, s (> 1)."""
        ...


@dataclass
class _Grip:
    """A hand at an object: reaches it, stays at a fixed offset in its frame, withdraws.

    ``offset`` / ``frame`` None: the object model's hand target. Times in s from
    the log's start; ``t_on .. t_off`` attached.
    """

    kind: str
    hand: str
    obj: int
    t_on: float
    t_off: float
    reach: float
    retract: float
    offset: np.ndarray | None = None
    frame: np.ndarray | None = None
    flex: tuple[float, float] = (0.0, 0.0)
    jiggle: float = 0.0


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
    grips: list[_Grip] = field(default_factory=list)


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
        same = [p for p in others if _PLACE_SURFACE[p] == _PLACE_SURFACE.get(place)]
        if same:
            return movement, False, str(rng.choice(same))
        movement = "line"
    if movement == "arbitrary" and rng.random() < 0.5:
        end = place
    else:
        end = str(rng.choice(others))
    return movement, bool(rng.random() < _ROTATION_FRACTION), end


def _other(hand: str) -> str:
    return HANDS[1] if hand == HANDS[0] else HANDS[0]


def _warp(t: np.ndarray, start: float, length: float, rate: float) -> np.ndarray:
    """Motion time of times ``t`` (s from the grasp) with a slow-down inserted.

    From ``start`` for ``length`` seconds the motion runs at ``rate`` times its
    speed (0: it stops), then goes on where it was; shape as ``t``, s.
    """
    return np.where(t < start, t, np.where(t < start + length, start + rate * (t - start),
                                           t - (1.0 - rate) * length))


@dataclass
class _RigVariation:
    """What a rig changes in one lifted action: a slow-down and a second hand."""

    kind: str | None = None
    pause: tuple[float, float, float] | None = None  # (start s from the grasp, length s, rate)
    helper_on: float = 0.0  # second hand's grip, s from the grasp
    helper_off: float = 0.0
    helper_reach: float = 0.0
    helper_retract: float = 0.0
    main_off: float | None = None  # the grasping hand lets go here (hand-over), s from the grasp

    @property
    def extra_s(self) -> float:
        """How much longer than the motion the action lasts, s."""
        return 0.0 if self.pause is None else (1.0 - self.pause[2]) * self.pause[1]


def _rig_variation(rng: np.random.Generator, rig: RigProperties, movement: str, duration: float,
                   grasp: float, helper_free: float) -> _RigVariation:
    """Draw a rig's change to an action of ``duration`` s (motion) grasped at ``grasp`` s.

    ``helper_free``: when the other hand is free, s. Draws a fixed number of
    values whatever is chosen.
    """
    u = rng.random()
    ts = rng.uniform(0.35, 0.6) * duration
    hand_over = rng.uniform(*rig.handover_s)
    slow = rng.uniform(0.05, 0.2)
    rest = rng.uniform(*rig.tool_rest_s)
    a_on, a_off = rng.uniform(0.15, 0.45), rng.uniform(0.55, 0.85)
    s_on, s_len = rng.uniform(0.15, 0.45), rng.uniform(0.2, 0.5)
    reach, retract = rng.uniform(0.5, 1.0), rng.uniform(0.5, 1.0)
    if movement in ("hold", "pushed"):
        return _RigVariation()
    v = _RigVariation(helper_reach=reach, helper_retract=retract)
    if u < rig.handover_fraction:
        v.kind, v.pause = "hand-over", (ts, hand_over, slow)
        v.helper_on, v.main_off = ts + a_on * hand_over, ts + a_off * hand_over
        v.helper_off = duration + v.extra_s
    elif u < rig.handover_fraction + rig.steady_fraction:
        v.kind = "steadied"
        v.helper_on = s_on * duration
        v.helper_off = v.helper_on + s_len * duration
    elif u < rig.handover_fraction + rig.steady_fraction + rig.tool_rest_fraction:
        return _RigVariation("tool-rest", (ts, rest, 0.0))
    else:
        return _RigVariation()
    if grasp + v.helper_on - reach < helper_free:  # the other hand is busy
        return _RigVariation()
    return v


def _grip_offset(rng: np.random.Generator, rig: RigProperties | None, model: ObjectModel,
                 distance_m: tuple[float, float] | None = None,
                 turn: float = 0.0) -> tuple[np.ndarray | None, np.ndarray | None]:
    """A grip's hand marker offset and rotation in the object's frame (None: the model's)."""
    distance_m = distance_m if distance_m is not None else (rig.hand_marker_distance_m if rig else None)
    if distance_m is None:
        return None, None
    turn = turn + rng.uniform(-0.5, 0.5)
    return marker_offset(rng, model.tracked_point, model.hand_offset, distance_m, turn), random_rotation(rng)


def _schedule(seed: int, models: list[ObjectModel], own_places: list[list[str]], slots: np.ndarray,
              duration_s: float, rate_hz: float, clock: float,
              rig: RigProperties | None = None,
              hook: ActionHook | None = None) -> tuple[list[_Episode], list, list[_Grip]]:
    """Plan and synthesise every episode.

    Returns the episodes, each object's initial (place, base, yaw) and the
    grips of free hands at resting objects (passing by, bracing: no episode).
    """
    rng = np.random.default_rng([seed, 3, 1])
    rig_rng = np.random.default_rng([seed, 3, 7, 0])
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
    n_actions = [0] * n_obj  # per object, actions planned so far (what a hook counts)
    episodes: list[_Episode] = []
    n_samples = int(round(duration_s * rate_hz))
    idle = rig.idle_s if rig is not None else (0.3, 3.0)

    def episode(hand: str, j: int, grasp: float, reach: float, retract: float,
                ep_rng: np.random.Generator, forced: tuple[str, bool, str] | None = None) -> _Episode | None:
        """Plan, check and synthesise one episode of ``hand`` with object ``j``; None if it does not fit."""
        model = models[j]
        place, base, yaw = state[j]
        if forced is None and ep_rng.random() < _HOLD_FRACTION:
            movement, rotation, end_place = "hold", False, place
            end_base = base.copy()
            end_base[:2] += np.clip(ep_rng.normal(0.0, 0.001, 2), -0.003, 0.003)
        else:
            choice = forced or _choose_action(ep_rng, place, own_places[j])
            if hook is not None:
                choice = hook.choose(j, n_actions[j], place, own_places[j], choice)
            movement, rotation, end_place = choice
            if end_place in CONTINUOUS_PLACES:
                spot = CONTINUOUS_PLACES[end_place] + slots[j, names.index(end_place)]
            else:
                spot = hook.spot(j, end_place)
            end_base = spot.copy()
            end_base[:2] += np.clip(ep_rng.normal(0.0, 0.01, 2), -0.025, 0.025)
        dist = float(np.linalg.norm(end_base[:2] - base[:2]))
        duration = nominal_duration(ep_rng, movement, rotation, dist, model.style.duration_factor)
        if hook is not None and movement != "hold":
            duration = hook.duration(j, n_actions[j], duration)
        var = (_rig_variation(rig_rng, rig, movement, duration, grasp, free_at[_other(hand)])
               if rig is not None else _RigVariation())
        total = duration + var.extra_s
        if grasp + total + retract + 0.5 > duration_s:
            return None
        i0 = int(np.ceil(grasp * rate_hz - 1e-9))
        i1 = min(int(np.floor((grasp + total) * rate_hz + 1e-9)) + 1, n_samples)
        idx = np.arange(i0, i1)
        plan = ActionPlan(movement, rotation, base, yaw, end_base, duration)
        t_rel = idx / rate_hz - grasp
        if var.pause is not None:
            t_rel = _warp(t_rel, *var.pause)
        motion = synthesize_action(ep_rng, plan, model, t_rel)
        action = None
        if movement != "hold":
            action = GroundTruthAction(
                model.name, clock + grasp, clock + grasp + total, place, end_place,
                "push" if movement == "pushed" else "lift",
                "arbitrary" if movement == "arbitrary" else "constrained",
                rotation, movement, hand, model.class_name, (var.kind,) if var.kind else ())
        main_off = grasp + (var.main_off if var.main_off is not None else total)
        offset, frame = _grip_offset(rig_rng, rig, model)
        flex = rig.grip_flex_m if rig is not None else (0.0, 0.0)
        grips = [_Grip("hold", hand, j, grasp, main_off, reach, retract, offset, frame, flex)]
        if var.helper_off > var.helper_on:
            h_offset, h_frame = _grip_offset(rig_rng, rig, model, turn=np.pi)
            grips.append(_Grip(var.kind, _other(hand), j, grasp + var.helper_on, grasp + var.helper_off,
                               var.helper_reach, var.helper_retract, h_offset, h_frame, flex))
            free_at[_other(hand)] = grasp + var.helper_off + var.helper_retract
        ep = _Episode(j, hand, grasp, total, reach, retract, idx, motion, base, yaw, action, grips)
        episodes.append(ep)
        state[j] = (end_place, motion.end_base, motion.end_yaw)
        uses[j] += 1
        n_actions[j] += action is not None
        return ep

    while np.isfinite(min(free_at.values())):
        hand = min(free_at, key=free_at.get)
        t = free_at[hand] + rng.uniform(*idle)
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
        ep_rng = np.random.default_rng([seed, 3, 2, len(episodes)])
        grasp = t + reach
        retract = float(rng.uniform(0.5, 1.0))
        ep = episode(hand, j, grasp, reach, retract, ep_rng)
        if ep is None:
            free_at[hand] = np.inf
            continue
        busy_until[j] = grasp + ep.duration + rng.uniform(1.0, 4.0)
        free_at[hand] = ep.grips[0].t_off + retract
        relay = rig is not None and rig_rng.random() < rig.relay_fraction
        rest, b_reach, b_retract = (rig_rng.uniform(*rig.relay_rest_s), rig_rng.uniform(0.6, 1.2),
                                    rig_rng.uniform(0.5, 1.0)) if rig is not None else (0, 0, 0)
        other = _other(hand)
        b_grasp = grasp + ep.duration + rest
        if not relay or ep.action is None or free_at[other] > b_grasp - b_reach:
            continue
        # the other hand picks the object up again after a short rest: two actions
        b_rng = np.random.default_rng([seed, 3, 8, len(episodes)])
        first = ep
        place = state[j][0]
        movement, rotation, end_place = _choose_action(b_rng, place, own_places[j])
        ep = episode(other, j, b_grasp, b_reach, b_retract, b_rng, (movement, rotation, end_place))
        if ep is None:
            continue
        first.action = replace(first.action, events=(*first.action.events, "relay"))
        ep.action = replace(ep.action, events=(*ep.action.events, "relay"))
        busy_until[j] = b_grasp + ep.duration + rig_rng.uniform(1.0, 4.0)
        free_at[other] = max(free_at[other], ep.grips[0].t_off + b_retract)
    visits = []
    if rig is not None and (rig.pass_by_rate_hz > 0 or rig.brace_rate_hz > 0):
        visits = _visits(rig_rng, rig, models, episodes, duration_s)
    return episodes, initial, visits


def _visits(rng: np.random.Generator, rig: RigProperties, models: list[ObjectModel],
            episodes: list[_Episode], duration_s: float) -> list[_Grip]:
    """Free hands passing by and bracing resting objects (grips of no episode), in time order per hand."""
    grips = [g for ep in episodes for g in ep.grips]
    obj_busy = [[(ep.grasp - 0.5, ep.grasp + ep.duration + 0.5) for ep in episodes if ep.obj == j]
                for j in range(len(models))]
    rate = rig.pass_by_rate_hz + rig.brace_rate_hz
    visits: list[_Grip] = []
    for hand in HANDS:
        busy = sorted((g.t_on - g.reach, g.t_off + g.retract) for g in grips if g.hand == hand)
        edges = [(0.5, 0.5), *busy, (duration_s - 0.5, duration_s - 0.5)]
        for (_, g0), (g1, _) in zip(edges[:-1], edges[1:], strict=True):
            t = g0 + 0.2
            while True:
                t += rng.exponential(1.0 / rate)
                brace = rng.random() < rig.brace_rate_hz / rate
                reach, retract = rng.uniform(0.4, 0.8), rng.uniform(0.4, 0.8)
                linger = rng.uniform(*(rig.brace_s if brace else rig.pass_by_linger_s))
                end = t + reach + linger + retract
                if end + 0.2 > g1:
                    break
                free = [j for j in range(len(models))
                        if all(e < t - 0.3 or s > end + 0.3 for s, e in obj_busy[j])]
                if not free:
                    t = end
                    continue
                j = int(rng.choice(free))
                model = models[j]
                if brace:
                    dist = rig.hand_marker_distance_m or (0.12, 0.30)
                else:
                    dist = rig.pass_by_distance_m
                offset, frame = _grip_offset(rng, rig, model, dist, turn=rng.uniform(-np.pi, np.pi))
                jiggle = rng.uniform(*rig.brace_jiggle_m) if brace else 0.0
                visits.append(_Grip("brace" if brace else "pass-by", hand, j, t + reach,
                                    t + reach + linger, reach, retract, offset, frame, (0.0, 0.0), jiggle))
                obj_busy[j].append((t, end))
                t = end
    return visits


def _object_frames(initial, episodes: list[_Episode], n: int):
    """True object-frame pose (base (n, 3) m, rotation (n, 4) xyzw) and grasp flag (n,) of one object."""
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
    return base, quat, grasped


def _grip_samples(g: _Grip, rate_hz: float, n: int) -> np.ndarray:
    """Sample indices while a grip is attached (at least one)."""
    i0 = int(np.ceil(g.t_on * rate_hz - 1e-9))
    i1 = min(int(np.floor(g.t_off * rate_hz + 1e-9)) + 1, n)
    return np.arange(i0, max(i1, min(i0 + 1, n)))


def _hand_arrays(rng: np.random.Generator, flex_rng: np.random.Generator, hand: str,
                 grips: list[_Grip], models: list[ObjectModel], frames: list, t: np.ndarray,
                 rate_hz: float):
    """True pose (n, 3) m, (n, 4) xyzw of one tracked hand over the whole log, and where it holds (n,)."""
    n = t.shape[0]
    span = max(float(t[-1]), 1.0)
    pos = _HAND_IDLE[hand] + 0.02 * smooth_noise(rng, t / span, 3, (span / 30.0, span / 8.0), 6)
    pos = pos + tremor(rng, t, 0.5e-3, 3)
    q_idle = yaw_rotation(np.pi / 2 + (0.3 if hand == "HandLeft" else -0.3)).as_quat()
    quat = np.broadcast_to(q_idle, (n, 4)).copy()
    holding = np.zeros(n, dtype=bool)
    for g in sorted(grips, key=lambda g: g.t_on):
        idx = _grip_samples(g, rate_hz, n)
        if not idx.size:
            continue
        base, orientation = frames[g.obj]
        if g.offset is None:
            hp, hq = models[g.obj].hand_pose(base[idx], orientation[idx])
        else:
            offset = g.offset + grip_flex(flex_rng, t[idx], g.flex)
            hp, hq = _attached_pose(base[idx], orientation[idx], offset, g.frame)
        # reach: from wherever the idle hand is to the grasp pose
        r0 = max(int(np.ceil((g.t_on - g.reach) * rate_hz)), 0)
        r = np.arange(r0, int(idx[0]))
        if r.size:
            f = smoothstep((t[r] - (g.t_on - g.reach)) / g.reach)
            pos[r] = (1 - f)[:, None] * pos[r] + f[:, None] * hp[0]
            quat[r] = slerp(quat[r0], hq[0], f)
        pos[idx], quat[idx] = hp, hq
        holding[idx] = g.kind != "pass-by"
        # retract: back to idle
        e0 = int(idx[-1]) + 1
        e1 = min(int(np.ceil((g.t_off + g.retract) * rate_hz)), n)
        r = np.arange(e0, e1)
        if r.size:
            f = smoothstep((t[r] - g.t_off) / g.retract)
            pos[r] = (1 - f)[:, None] * hp[-1] + f[:, None] * pos[r]
            quat[r] = slerp(hq[-1], q_idle, f)
    return pos, quat, holding


def _brace_jiggle(seed: int, visits: list[_Grip], j: int, base: np.ndarray, t: np.ndarray,
                  rate_hz: float) -> None:
    """Move a braced object by its brace's jiggle (in place, object-frame origins (n, 3), m)."""
    for k, g in enumerate(visits):
        if g.obj != j or g.jiggle <= 0:
            continue
        idx = _grip_samples(g, rate_hz, t.shape[0])
        env = plateau(t[idx], g.t_on, g.t_off, 0.2)
        w = smooth_noise(np.random.default_rng([seed, 3, 7, 2, k]), t[idx], 3, (1.0, 4.0))
        w[:, 2] *= 0.3
        base[idx] += g.jiggle * w * env[:, None]


def _object_occlusion(rng: np.random.Generator, t: np.ndarray, episodes: list[_Episode]):
    """How much the hands hide one object (n,), 0..1, and the position bias that brings (n, 3), m."""
    occ = np.zeros(t.shape[0])
    bias = np.zeros((t.shape[0], 3))
    for ep in episodes:
        o = _occlusion(t - ep.grasp, ep.duration, ep.motion.adjust, ep.motion.settle, rng)
        direction = rng.normal(size=3)
        b = direction / np.linalg.norm(direction) * rng.uniform(0.003, 0.012)
        more = o > occ
        occ[more] = o[more]
        bias[more] = o[more, None] * b
    return occ, bias


def _check(n_objects, duration_s: float, rate_hz: float, sensor: str,
           rig: RigProperties | None) -> None:
    """Refuse arguments :func:`continuous_log` cannot generate from."""
    if int(n_objects) != n_objects or n_objects < 1:
        raise ConfigurationError(f"continuous_log: n_objects must be an integer >= 1, got {n_objects!r}")
    if not duration_s >= 10.0:
        raise ConfigurationError(f"continuous_log: duration_s must be at least 10 s, got {duration_s!r}")
    if not 5.0 <= rate_hz <= 1000.0:
        raise ConfigurationError(f"continuous_log: rate_hz must be within 5..1000 Hz, got {rate_hz!r}")
    if sensor not in _SENSORS:
        raise ConfigurationError(f"continuous_log: sensor must be one of {_SENSORS}, got {sensor!r}")
    if rig is not None and not isinstance(rig, RigProperties):
        raise ConfigurationError(f"continuous_log: rig must be RigProperties or None, got {type(rig).__name__}")


def _plan(seed: int, n_objects: int, duration_s: float, rate_hz: float, rig: RigProperties | None,
          hook: ActionHook | None = None):
    """The objects, their episodes and the free hands' visits of one log."""
    layout = np.random.default_rng([seed, 3, 0])
    models = [continuous_object(j, layout) for j in range(n_objects)]
    names = list(CONTINUOUS_PLACES)
    own_places = [[names[k] for k in sorted(layout.choice(len(names), 3, replace=False))]
                  for _ in range(n_objects)]
    slots = _slots(layout, n_objects)
    clock = float(layout.uniform(10.0, 5000.0))
    episodes, initial, visits = _schedule(seed, models, own_places, slots, duration_s, rate_hz,
                                          clock, rig, hook)
    return models, episodes, initial, visits, clock


def continuous_log(seed: int = 0, n_objects: int = 4, duration_s: float = 120.0,
                   rate_hz: float = 50.0, with_grasp_flag: bool = True, with_hands: bool = False,
                   *, ideal: bool = False, rig: RigProperties | None = None,
                   sensor: str = "tracking",
                   hook: ActionHook | None = None) -> tuple[Recording, list[GroundTruthAction]]:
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
        Tracker (camera) rate, Hz.
    with_grasp_flag : bool
        Set each object's ``TrackedBody.grasped`` (true from grasp to release,
        also during held-in-place episodes).
    with_hands : bool
        Add tracked bodies ``HandLeft`` and ``HandRight``.
    ideal : bool
        True poses, no sensor noise, repeats or lost frames (a rig's hand
        dropouts neither).
    rig : RigProperties, optional
        The rig's and the kitchen's departures from the defaults (None or
        ``RigProperties()``: none).
    sensor : {"tracking", "vision"}
        ``"tracking"``: a marker tracker (:class:`TrackingSensor`, sub-mm noise);
        ``"vision"``: the robot's stereo camera at
        :data:`CONTINUOUS_CAMERA_POSITION` (:class:`StereoCamera`: depth error
        8-12 mm at these ranges, hands occluding the objects they hold; the
        hands seen by it too); give it ``rate_hz=30``.
    hook : ActionHook, optional
        Alters the planned actions (:mod:`~integration.demonstrations.changes`);
        ``None``: the log the seed gives.

    Returns
    -------
    recording : Recording
        Source ``"generated:continuous-log:seed=N"``; objects first, then hands.
    actions : list of GroundTruthAction
        The true actions in grasp-time order (held-in-place episodes excluded).

    Raises
    ------
    ConfigurationError
        For ``n_objects < 1``, ``duration_s < 10``, ``rate_hz`` outside 5..1000,
        an unknown ``sensor`` or a ``rig`` that is no RigProperties.
    """
    _check(n_objects, duration_s, rate_hz, sensor, rig)
    n_objects = int(n_objects)
    models, episodes, initial, visits, clock = _plan(seed, n_objects, duration_s, rate_hz, rig, hook)
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    tracker = TrackingSensor(rate_hz=rate_hz)
    camera = stamps = None
    if sensor == "vision":
        cal = np.random.default_rng([seed, 3, 6, 0])
        camera = StereoCamera(CONTINUOUS_CAMERA_POSITION.copy(), rate_hz=rate_hz,
                              calibration_rotation=Rotation.from_rotvec(
                                  cal.normal(0.0, 0.15 * np.pi / 180.0, 3)).as_quat(),
                              calibration_translation=cal.normal(0.0, 0.002, 3))
        jitter = cal.normal(0.0, camera.jitter, n).clip(-3 * camera.jitter, 3 * camera.jitter)
        stamps = t if ideal else t + jitter
    bodies: dict[str, TrackedBody] = {}

    def add(name: str, pos, quat, held, flag, k: int, occlusion=None, lost=None):
        rng = np.random.default_rng([seed, 3, 4, k])
        if ideal:
            keep = np.ones(n, dtype=bool)
            quat = Rotation.from_quat(quat).as_quat(canonical=True)
        elif camera is None:
            obs = tracker.observe(rng, pos, quat, held)
            pos, quat, keep = obs.position, obs.orientation, obs.delivered
        else:
            occ, bias = occlusion if occlusion is not None else (np.zeros(n), np.zeros((n, 3)))
            obs = camera.observe(rng, pos + bias, quat, occ, np.zeros(3))
            pos, quat, keep = obs.position, obs.orientation, obs.delivered
        if lost is not None and not ideal:
            keep = keep & ~lost
        traj = Trajectory(clock + (t if stamps is None else stamps)[keep], pos[keep], quat[keep],
                          name=name)
        bodies[name] = TrackedBody(name, traj, flag[keep] if flag is not None else None)

    frames = []
    for j, model in enumerate(models):
        mine = [ep for ep in episodes if ep.obj == j]
        base, quat, grasped = _object_frames(initial[j], mine, n)
        _brace_jiggle(seed, visits, j, base, t, rate_hz)
        frames.append((base, quat))
        pos, ori = model.tracked_pose(base, quat)
        occlusion = None
        if camera is not None:
            occlusion = _object_occlusion(np.random.default_rng([seed, 3, 6, 1, j]), t, mine)
        add(model.name, pos, ori, grasped, grasped if with_grasp_flag else None, j, occlusion)
    if with_hands:
        grips = [g for ep in episodes for g in ep.grips] + visits
        for k, hand in enumerate(HANDS):
            mine = [g for g in grips if g.hand == hand]
            pos, quat, holding = _hand_arrays(np.random.default_rng([seed, 3, 5, k]),
                                              np.random.default_rng([seed, 3, 7, 3, k]),
                                              hand, mine, models, frames, t, rate_hz)
            lost = None
            if rig is not None and rig.dropout_rate_hz > 0:
                lost = hand_dropouts(np.random.default_rng([seed, 3, 7, 4, k]), t, holding,
                                     rig.dropout_rate_hz, rig.dropout_s)
            add(hand, pos, quat, np.zeros(n, dtype=bool), None, n_objects + k, None, lost)

    actions = sorted((ep.action for ep in episodes if ep.action is not None), key=lambda a: a.t_start)
    logger.debug("continuous log seed %d: %d objects, %d episodes, %d actions, %d visits", seed,
                 n_objects, len(episodes), len(actions), len(visits))
    return Recording(f"generated:continuous-log:seed={seed}", bodies), actions


def continuous_log_events(seed: int = 0, n_objects: int = 4, duration_s: float = 120.0,
                          rate_hz: float = 50.0, *, rig: RigProperties | None = None,
                          hook: ActionHook | None = None) -> list[HandEvent]:
    """What the hands do in :func:`continuous_log` with the same arguments (no sensor is run).

    Parameters
    ----------
    seed, n_objects, duration_s, rate_hz, rig, hook
        As for :func:`continuous_log` (the sensor does not change the events).

    Returns
    -------
    list of HandEvent
        Every grip (episodes' holds, second hands' grips, passing by, bracing),
        sorted by start time.

    Raises
    ------
    ConfigurationError
        As :func:`continuous_log`.
    """
    _check(n_objects, duration_s, rate_hz, "tracking", rig)
    models, episodes, _, visits, clock = _plan(seed, int(n_objects), duration_s, rate_hz, rig, hook)
    grips = [g for ep in episodes for g in ep.grips] + visits
    return sorted((HandEvent(g.kind, g.hand, models[g.obj].name, clock + g.t_on, clock + g.t_off)
                   for g in grips), key=lambda e: (e.t_start, e.hand))
