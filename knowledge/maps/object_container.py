"""The Object Container: object-centric handling properties of one object in one state.

Paper Sections II-A and II-C-1, Table III. The container holds what is tied to
the object itself and not to where it is (those properties live in the
Functionality Map):

* the number of actions per acceleration class and rotation class (Table III:
  rows = acceleration classes 1..n, columns = [no rotation, rotation]);
* the **maximal acceleration**: the largest ``max_acceleration`` observed over
  all actions (m/s^2, the paper's "maximal acceleration value"), and beside it a
  robust figure, the ``acceleration_quantile`` quantile (default 0.9) of the
  per-action maxima, which a single tracking spike cannot inflate. The per-action
  maxima are kept in a bounded :class:`~knowledge.acceleration_classes.sketch.LogHistogram`
  (exact values up to :data:`EXACT_ACCELERATIONS` actions, then log bins with 1 %
  relative error), so the container stays the same size however many actions it
  has learned from;
* whether rotation (tilting against gravity) is allowed: it is when rotation
  was observed in at least ``rotation_threshold`` (default 0.25) of the
  actions. A smaller fraction is read as classifier noise or a rare accident --
  a filled cup is carried upright and that must not be unlearned by one
  misclassified action; the fraction itself is kept too;
* the grasp types used, with counts.

With no actions, ``max_acceleration``, ``allow_rotation`` and
``rotation_fraction`` are ``None`` (no evidence; the planner falls back on the
Atlas).

**Atlas priors.** :meth:`ObjectContainer.set_prior` attaches a
:class:`~knowledge.maps.handling_prior.HandlingPrior` worth ``w = prior.weight``
pseudo-observations. Then the first query is answered from the prior and the
evidence takes over as actions accumulate:

* ``rotation_fraction = (rotation_count + w * [prior.allow_rotation]) / (n_actions + w)``
  and ``allow_rotation`` is that fraction against ``rotation_threshold``
  (with no action: ``prior.allow_rotation``);
* ``max_acceleration`` is ``prior.max_acceleration`` with no action, else the
  largest observed value (exact); the planner's limit
  ``acceleration_limit = (w * prior.max_acceleration + n * max_acceleration_robust) / (w + n)``;
* ``grasp`` falls back on ``prior.grasp`` while no grasp has been observed.

Without a prior every figure is the evidence alone (``acceleration_limit`` is
``max_acceleration_robust``).

**Provenance.** :attr:`ObjectContainer.provenance` says where the container's
evidence started from (one of :data:`PROVENANCES`): ``"observed"`` (nothing
but what this scene observed), ``"atlas"`` (an Atlas prior was set before any
action; :meth:`~ObjectContainer.set_prior` sets it), ``"transferred"`` (seeded
from a similar scene's knowledge, :mod:`knowledge.transfer`) or ``"class"``
(seeded from what the memory knows of the class elsewhere). It does not
change as observations accumulate; :attr:`ObjectContainer.transferred_actions`
says how many of ``n_actions`` are pseudo-observations carried over (the
rest were observed here).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from knowledge.acceleration_classes.sketch import LogHistogram
from knowledge.errors import ConfigurationError
from knowledge.formatting import plain
from knowledge.maps.handling_prior import HandlingPrior
from knowledge.records.action import ActionRecord

logger = logging.getLogger(__name__)

#: Column of the acceleration table for actions without / with rotation.
NO_ROTATION, ROTATION = 0, 1
#: Floor of an action's maximal acceleration in the log moments, m/s^2 (a resting
#: object measures 0).
MIN_ACCELERATION = 1e-2
#: Per-action maximal accelerations kept exactly (exact quantiles) before the
#: sketch relies on its log bins alone.
EXACT_ACCELERATIONS = 128
#: Where an Object Container's evidence started from (module docstring).
PROVENANCES = ("observed", "atlas", "transferred", "class")
#: Largest height difference between an action's start and end, m, at which the
#: object could have been pushed (a push slides it along the surface it stands on).
LEVEL_TOLERANCE = 0.05
#: Smallest horizontal distance between an action's start and end, m, at which it
#: could have been a push: one that puts the object back where it was is no trip.
PUSH_DISTANCE = 0.10


def path_key(mode: str, path: str) -> str:
    """Key of :attr:`ObjectContainer.log_acceleration_by_path`: ``"lift arbitrary"``."""
    return f"{mode} {path}"


def is_level(action: ActionRecord) -> bool:
    """Whether the action could have been a push: it ends at its start's height, elsewhere.

    Within :data:`LEVEL_TOLERANCE` of the start's height and at least
    :data:`PUSH_DISTANCE` from it (horizontally). A push slides an object
    along one support surface to another place; a trip from the table to a
    shelf (or the floor), or one that puts the object back where it was, can
    only be a lift, so it says nothing of how often the object is pushed where
    it could be.
    """
    s, e = action.start_position, action.end_position
    return (abs(float(e[2]) - float(s[2])) <= LEVEL_TOLERANCE
            and math.hypot(float(e[0]) - float(s[0]), float(e[1]) - float(s[1])) >= PUSH_DISTANCE)


def level_count(counts: Mapping[str, int]) -> int:
    """Actions of a connection's counts that could have been pushes.

    ``counts["level"]`` (at least its pushes); records written before it was
    kept count every action.
    """
    return max(int(counts.get("level", counts["count"])), int(counts.get("push", 0)))


def connection_key(start: str, end: str) -> str:
    """Key of a connection in :attr:`ObjectContainer.connections`: ``"LA1>LA3"``."""
    return f"{start}>{end}"


def _where(action: ActionRecord) -> str:
    return action.describe()


class ObjectContainer:
    """Handling properties of one object in one state, accumulated action by action.

    Parameters
    ----------
    object : str
        Tracked body name.
    class_name : str, optional
        Atlas class; taken from the first action that names one when not given.
    state : str
        The object's physical state (e.g. ``"filled"``); ``"default"`` until a
        state change is known.
    n_acceleration_classes : int
        Rows of the acceleration table (the paper uses 3). Grows when an action
        carries a higher class.
    rotation_threshold : float
        Fraction of actions with rotation from which rotation counts as allowed.
    acceleration_quantile : float
        Quantile (0..1) of the per-action maxima reported as the robust maximal
        acceleration.

    Attributes
    ----------
    n_actions : int
    acceleration_sketch : LogHistogram
        Per-action maximal accelerations, m/s^2 (bounded sketch; exact
        ``max``, ``min``, ``count``).
    rotation_count : int
        Actions with rotation.
    unclassified_acceleration : int
        Actions without an acceleration class (not in the table).
    grasps : collections.Counter
        Grasp type -> number of actions (actions without grasp are not counted).
    prior : HandlingPrior or None
        Atlas prior set by :meth:`set_prior`.
    connections : dict of str to dict
        The object's connections in this state: ``"LA1>LA3"`` (start and end
        area ids as learned) -> ``{"count", "push", "arbitrary", "rotation", "level"}``
        action counts (``level``: could have been pushed, :func:`is_level`;
        records written before it was kept lack it and count every action,
        :func:`level_count`). The Functionality Map holds the same counts summed
        over the object's states; these are what the object's expectation in its
        current state rests on (:mod:`knowledge.surprise.predictive`).
    log_acceleration : tuple of 3 floats
        ``(n, mean, m2)`` of ``ln(max_acceleration / (1 m/s^2))`` over the
        actions (Welford's running moments; ``m2`` is the sum of squared deviations).
    log_acceleration_by_mode : dict of str to tuple of 3 floats
        The same per mode (``"lift"``, ``"push"``): a push is gentler than a lift.
    log_acceleration_by_path : dict of str to tuple of 3 floats
        The same per mode and path shape, ``"lift constrained"``,
        ``"lift arbitrary"``, ... (:func:`path_key`): an arbitrary movement
        peaks higher than one carried along a line or curve. Records written
        before it was kept have none; the actions they counted are then in
        their mode's moments only.
    provenance : str
        Where the evidence started from, one of :data:`PROVENANCES` (module docstring).
    transferred_actions : int
        How many of ``n_actions`` are pseudo-observations carried over from
        another scene (0 unless ``provenance`` is ``"transferred"`` or ``"class"``).
    """

    def __init__(
        self,
        object: str,
        class_name: str | None = None,
        state: str = "default",
        *,
        n_acceleration_classes: int = 3,
        rotation_threshold: float = 0.25,
        acceleration_quantile: float = 0.9,
    ):
        if not isinstance(object, str) or not object:
            raise ConfigurationError(f"ObjectContainer: object must be a non-empty name, got {object!r}")
        if not isinstance(n_acceleration_classes, (int, np.integer)) or n_acceleration_classes < 1:
            raise ConfigurationError(
                f"ObjectContainer {object!r}: n_acceleration_classes must be an integer >= 1, "
                f"got {n_acceleration_classes!r}"
            )
        for name, v in (("rotation_threshold", rotation_threshold),
                        ("acceleration_quantile", acceleration_quantile)):
            if not isinstance(v, (int, float)) or not 0.0 <= float(v) <= 1.0:
                raise ConfigurationError(
                    f"ObjectContainer {object!r}: {name} must be a number in [0, 1], got {v!r}"
                )
        self.object = object
        self.class_name = class_name
        self.state = state
        self.rotation_threshold = float(rotation_threshold)
        self.acceleration_quantile = float(acceleration_quantile)
        self.n_actions = 0
        self.acceleration_sketch = LogHistogram(exact_capacity=EXACT_ACCELERATIONS)
        self.prior: HandlingPrior | None = None
        self.rotation_count = 0
        self.unclassified_acceleration = 0
        self.grasps: Counter = Counter()
        self.connections: dict[str, dict[str, int]] = {}
        self.log_acceleration: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.log_acceleration_by_mode: dict[str, tuple[float, float, float]] = {}
        self.log_acceleration_by_path: dict[str, tuple[float, float, float]] = {}
        self.provenance = "observed"
        self.transferred_actions = 0
        self._table = np.zeros((int(n_acceleration_classes), 2), dtype=int)

    # ---------------------------------------------------------------- updates
    def add(self, action: ActionRecord) -> ObjectContainer:
        """Account for one more action on this object.

        Raises
        ------
        ConfigurationError
            The action is on another object, names another class, or carries a
            malformed ``max_acceleration``, ``acceleration_class`` or ``rotation``.
        """
        if action.object != self.object:
            raise ConfigurationError(
                f"{_where(action)}: expected an action on {self.object!r} for this container"
            )
        if action.class_name is not None:
            if self.class_name is None:
                self.class_name = action.class_name
            elif action.class_name != self.class_name:
                raise ConfigurationError(
                    f"{_where(action)}: field 'class' is {action.class_name!r}, but the object "
                    f"is of class {self.class_name!r}"
                )
        acc = action.max_acceleration
        if isinstance(acc, bool) or not isinstance(acc, (int, float, np.number)) \
                or not math.isfinite(float(acc)) or float(acc) < 0:
            raise ConfigurationError(
                f"{_where(action)}: field 'max_acceleration' expected a finite number >= 0 m/s^2, "
                f"got {plain(acc)}"
            )
        if not isinstance(action.rotation, (bool, np.bool_)):
            raise ConfigurationError(
                f"{_where(action)}: field 'rotation' expected true or false, got {plain(action.rotation)}"
            )
        cls = action.acceleration_class
        if cls is not None and (isinstance(cls, bool) or not isinstance(cls, (int, np.integer))
                                or cls < 1):
            raise ConfigurationError(
                f"{_where(action)}: field 'acceleration_class' expected an integer >= 1 or null, "
                f"got {plain(cls)}"
            )
        rotated = bool(action.rotation)
        self.n_actions += 1
        self.acceleration_sketch.add(float(acc))
        self.rotation_count += int(rotated)
        if cls is None:
            self.unclassified_acceleration += 1
        else:
            cls = int(cls)
            if cls > len(self._table):
                grown = np.zeros((cls, 2), dtype=int)
                grown[: len(self._table)] = self._table
                self._table = grown
            self._table[cls - 1, ROTATION if rotated else NO_ROTATION] += 1
        if action.grasp is not None:
            self.grasps[action.grasp] += 1
        self._count_connection(action, rotated)
        x = math.log(max(float(acc), MIN_ACCELERATION))
        self.log_acceleration = _welford(self.log_acceleration, x)
        self.log_acceleration_by_mode[action.mode] = _welford(
            self.log_acceleration_by_mode.get(action.mode, (0.0, 0.0, 0.0)), x)
        key = path_key(action.mode, action.path)
        self.log_acceleration_by_path[key] = _welford(
            self.log_acceleration_by_path.get(key, (0.0, 0.0, 0.0)), x)
        return self

    def _count_connection(self, action: ActionRecord, rotated: bool) -> None:
        if action.start_area is None or action.end_area is None:
            return
        c = self.connections.setdefault(connection_key(action.start_area, action.end_area),
                                        {"count": 0, "push": 0, "arbitrary": 0, "rotation": 0, "level": 0})
        if "level" not in c:  # kept from a record without it: its actions all counted as pushable
            c["level"] = c["count"]
        c["level"] += int(is_level(action))
        c["count"] += 1
        c["push"] += int(action.mode == "push")
        c["arbitrary"] += int(action.path == "arbitrary")
        c["rotation"] += int(rotated)

    def connection_counts(self, area_of=None) -> dict[tuple[str, str], dict[str, int]]:
        """:attr:`connections` by ``(start, end)``, area ids mapped through ``area_of``.

        Every connection has ``"level"`` (an older record's without it: its ``count``).

        Parameters
        ----------
        area_of : callable, optional
            Maps a learned area id to the id it goes by now (fusions); the
            counts of connections that end up equal are added.
        """
        out: dict[tuple[str, str], dict[str, int]] = {}
        for key, counts in self.connections.items():
            s, t = key.split(">", 1)
            if area_of is not None:
                s, t = area_of(s) or s, area_of(t) or t
            into = out.setdefault((s, t), {})
            for name, v in {**counts, "level": counts.get("level", counts["count"])}.items():
                into[name] = into.get(name, 0) + int(v)
        return out

    def set_prior(self, prior: HandlingPrior) -> ObjectContainer:
        """Set the Atlas prior ``prior`` of this container, in place (see the module docstring).

        From now on the estimates blend the prior with the evidence. Setting
        another prior replaces it. ``class_name`` and ``state`` are taken from
        the prior when unset (``None`` / ``"default"``). Returns ``self``, as
        :meth:`add` does, so calls can be chained; nothing is copied.

        Parameters
        ----------
        prior : HandlingPrior
            Weighted as ``prior.weight`` pseudo-observations.

        Returns
        -------
        self

        Raises
        ------
        ConfigurationError
            ``prior`` is not a :class:`HandlingPrior`, or names another class
            (or another explicit state) than the container.
        """
        if not isinstance(prior, HandlingPrior):
            raise ConfigurationError(
                f"ObjectContainer {self.object!r}: expected a HandlingPrior, got {prior!r}")
        if self.class_name is not None and prior.class_name != self.class_name:
            raise ConfigurationError(
                f"ObjectContainer {self.object!r}: the prior is for class {prior.class_name!r}, "
                f"but the object is of class {self.class_name!r}")
        if self.state != "default" and prior.state != self.state:
            raise ConfigurationError(
                f"ObjectContainer {self.object!r}: the prior is for state {prior.state!r}, "
                f"but the container is for state {self.state!r}")
        self.prior = prior
        if self.provenance == "observed" and self.n_actions == 0:
            self.provenance = "atlas"
        if self.class_name is None:
            self.class_name = prior.class_name
        if self.state == "default":
            self.state = prior.state
        return self

    def extend(self, actions: Iterable[ActionRecord]) -> ObjectContainer:
        """:meth:`add` every action; returns self."""
        for a in actions:
            self.add(a)
        return self

    @classmethod
    def from_actions(cls, actions: Iterable[ActionRecord], object: str | None = None,
                     **params) -> ObjectContainer:
        """A container filled with actions on one object.

        Parameters
        ----------
        actions : iterable of ActionRecord
            All on the same object.
        object : str, optional
            The object; default: that of the first action.
        **params
            ``class_name``, ``state`` and the keyword parameters of the constructor.

        Raises
        ------
        ConfigurationError
            No action and no ``object``, or actions on several objects.
        """
        actions = list(actions)
        if object is None:
            if not actions:
                raise ConfigurationError("ObjectContainer.from_actions: no actions and no object named")
            object = actions[0].object
        return cls(object, **params).extend(actions)

    # ------------------------------------------------------------- properties
    @property
    def n_acceleration_classes(self) -> int:
        """Rows of the acceleration table."""
        return int(len(self._table))

    def acceleration_table(self) -> np.ndarray:
        """Actions per acceleration class and rotation class (Table III).

        Returns
        -------
        ndarray of int, shape (n_classes, 2)
            Row ``c - 1`` is acceleration class ``c``; columns ``[no rotation, rotation]``.
        """
        return self._table.copy()

    @property
    def evidence(self) -> int:
        """Observed actions the estimates rest on (``n_actions``; the prior is not counted)."""
        return int(self.n_actions)

    @property
    def max_acceleration(self) -> float | None:
        """Largest observed maximal acceleration, m/s^2 (exact).

        Without actions: ``prior.max_acceleration`` with a prior, else ``None``.
        """
        if self.acceleration_sketch.count:
            return float(self.acceleration_sketch.max)
        return None if self.prior is None else self.prior.max_acceleration

    @property
    def max_acceleration_robust(self) -> float | None:
        """The ``acceleration_quantile`` quantile of the per-action maxima, m/s^2.

        Exact (``numpy.quantile``) for up to :data:`EXACT_ACCELERATIONS`
        actions, then within 1 % (relative); ``None`` without actions.
        """
        return self.acceleration_sketch.quantile(self.acceleration_quantile)

    @property
    def acceleration_limit(self) -> float | None:
        """Acceleration the planner should respect, m/s^2.

        ``(w * prior.max_acceleration + n * max_acceleration_robust) / (w + n)``
        with ``w = prior.weight`` and ``n = n_actions``; without prior
        ``max_acceleration_robust`` (``None`` without actions).
        """
        robust = self.max_acceleration_robust
        if self.prior is None:
            return robust
        n = self.acceleration_sketch.count
        w = self.prior.weight
        if n == 0 or robust is None:
            return self.prior.max_acceleration
        return float((w * self.prior.max_acceleration + n * robust) / (w + n))

    @property
    def max_acceleration_class(self) -> int | None:
        """Highest acceleration class with an observation (``None`` if none)."""
        rows = np.flatnonzero(self._table.sum(axis=1) > 0)
        return int(rows[-1]) + 1 if len(rows) else None

    @property
    def rotation_fraction(self) -> float | None:
        """Fraction of actions with rotation (``None`` without actions and prior).

        With a prior of weight ``w``:
        ``(rotation_count + w * [prior.allow_rotation]) / (n_actions + w)``.
        """
        if self.prior is None:
            return self.rotation_count / self.n_actions if self.n_actions else None
        w = self.prior.weight
        pseudo = w * (1.0 if self.prior.allow_rotation else 0.0)
        if self.n_actions + w == 0:
            return 1.0 if self.prior.allow_rotation else 0.0
        return (self.rotation_count + pseudo) / (self.n_actions + w)

    @property
    def allow_rotation(self) -> bool | None:
        """Whether ``rotation_fraction >= rotation_threshold``.

        Without actions: ``prior.allow_rotation`` with a prior, else ``None``.
        """
        if self.n_actions == 0 and self.prior is not None:
            return self.prior.allow_rotation
        f = self.rotation_fraction
        return None if f is None else bool(f >= self.rotation_threshold)

    @property
    def grasp(self) -> str | None:
        """Most used grasp type (ties: alphabetical); else the prior's; else ``None``."""
        if not self.grasps:
            return None if self.prior is None else self.prior.grasp
        return min(self.grasps, key=lambda g: (-self.grasps[g], g))

    # ----------------------------------------------------------------- export
    def summary(self) -> dict[str, Any]:
        """The contract's per-object fields and the planner's estimates (JSON-safe).

        Keys: ``class``, ``state``, ``max_acceleration``, ``allow_rotation``,
        ``acceleration_classes``, ``n_actions``, ``acceleration_limit``,
        ``rotation_fraction``, ``grasp``, ``evidence``.
        """
        frac = self.rotation_fraction
        return {
            "class": self.class_name,
            "state": self.state,
            "max_acceleration": self.max_acceleration,
            "allow_rotation": self.allow_rotation,
            "acceleration_classes": [
                {"class": i + 1, "no_rotation": int(row[NO_ROTATION]), "rotation": int(row[ROTATION])}
                for i, row in enumerate(self._table)
            ],
            "n_actions": int(self.n_actions),
            "acceleration_limit": self.acceleration_limit,
            "rotation_fraction": None if frac is None else float(frac),
            "grasp": self.grasp,
            "evidence": self.evidence,
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe record: the contract's keys plus what :meth:`from_dict` needs.

        Keys: ``object``, ``class``, ``state``, ``max_acceleration``,
        ``allow_rotation``, ``acceleration_classes`` (list, one per class, of
        ``{"class", "no_rotation", "rotation"}``), and ``max_acceleration_robust``,
        ``acceleration_quantile``, ``max_acceleration_class``, ``rotation_fraction``,
        ``rotation_threshold``, ``rotation_count``, ``n_actions``,
        ``unclassified_acceleration``, ``grasps``, ``grasp``,
        ``acceleration_sketch`` (:meth:`LogHistogram.to_dict` of the per-action
        maxima), ``prior`` (:meth:`HandlingPrior.to_dict` or ``None``),
        ``acceleration_limit``, ``evidence``, ``provenance`` and
        ``transferred_actions`` (module docstring), ``connections``, and the
        peak moments ``log_acceleration``, ``log_acceleration_by_mode`` and
        ``log_acceleration_by_path``.
        """
        return {
            "object": self.object,
            **self.summary(),
            "max_acceleration_robust": self.max_acceleration_robust,
            "acceleration_quantile": self.acceleration_quantile,
            "max_acceleration_class": self.max_acceleration_class,
            "rotation_threshold": self.rotation_threshold,
            "rotation_count": int(self.rotation_count),
            "unclassified_acceleration": int(self.unclassified_acceleration),
            "grasps": {str(g): int(n) for g, n in sorted(self.grasps.items())},
            "acceleration_sketch": self.acceleration_sketch.to_dict(),
            "prior": None if self.prior is None else self.prior.to_dict(),
            "connections": {k: dict(v) for k, v in sorted(self.connections.items())},
            "log_acceleration": [float(v) for v in self.log_acceleration],
            "log_acceleration_by_mode": {m: [float(v) for v in t] for m, t in
                                         sorted(self.log_acceleration_by_mode.items())},
            "log_acceleration_by_path": {m: [float(v) for v in t] for m, t in
                                         sorted(self.log_acceleration_by_path.items())},
            "provenance": self.provenance,
            "transferred_actions": int(self.transferred_actions),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ObjectContainer:
        """Inverse of :meth:`to_dict` (``to_dict(from_dict(d)) == d``).

        Older records with a list ``accelerations`` (every per-action maximum)
        instead of ``acceleration_sketch`` are accepted and converted.

        Raises
        ------
        ConfigurationError
            A missing or malformed field, or counts that do not add up.
        """
        where = f"Object Container record for {d.get('object')!r}"
        try:
            rows = d["acceleration_classes"]
            table = np.zeros((max(len(rows), 1), 2), dtype=int)
            for r in rows:
                c = int(r["class"])
                if not 1 <= c <= len(rows):
                    raise ValueError(f"acceleration class {c} outside 1..{len(rows)}")
                table[c - 1] = (int(r["no_rotation"]), int(r["rotation"]))
            oc = cls(
                str(d["object"]),
                d.get("class"),
                str(d.get("state", "default")),
                n_acceleration_classes=len(table),
                rotation_threshold=float(d.get("rotation_threshold", 0.25)),
                acceleration_quantile=float(d.get("acceleration_quantile", 0.9)),
            )
            oc._table = table
            if d.get("acceleration_sketch") is not None:
                try:
                    oc.acceleration_sketch = LogHistogram.from_dict(d["acceleration_sketch"])
                except ConfigurationError as exc:
                    raise ValueError(f"field 'acceleration_sketch': {exc}") from None
            else:
                oc.acceleration_sketch = LogHistogram(exact_capacity=EXACT_ACCELERATIONS)
                try:
                    oc.acceleration_sketch.add_many(list(d.get("accelerations", [])))
                except ConfigurationError as exc:
                    raise ValueError(f"field 'accelerations': {exc}") from None
            if d.get("prior") is not None:
                try:
                    oc.prior = HandlingPrior.from_dict(d["prior"])
                except ConfigurationError as exc:
                    raise ValueError(f"field 'prior': {exc}") from None
            oc.n_actions = int(d.get("n_actions", oc.acceleration_sketch.count))
            oc.rotation_count = int(d.get("rotation_count", table[:, ROTATION].sum()))
            oc.unclassified_acceleration = int(d.get("unclassified_acceleration", 0))
            oc.grasps = Counter({str(g): int(n) for g, n in dict(d.get("grasps", {})).items()})
            oc.connections = {str(k): {str(n): int(v) for n, v in dict(c).items()}
                              for k, c in dict(d.get("connections") or {}).items()}
            la = d.get("log_acceleration")
            if la is None:  # an older record: the moments of the values the sketch holds
                la = _log_moments(oc.acceleration_sketch.values())
            n, mean, m2 = (float(v) for v in la)
            oc.log_acceleration = (n, mean, m2)
            oc.log_acceleration_by_mode = {
                str(m): tuple(float(v) for v in t)  # type: ignore[misc]
                for m, t in dict(d.get("log_acceleration_by_mode") or {}).items()}
            oc.log_acceleration_by_path = {
                str(m): tuple(float(v) for v in t)  # type: ignore[misc]
                for m, t in dict(d.get("log_acceleration_by_path") or {}).items()}
            # records written before provenance was kept: an Atlas prior, else observed
            oc.provenance = str(d.get("provenance") or ("atlas" if oc.prior is not None else "observed"))
            if oc.provenance not in PROVENANCES:
                raise ValueError(f"field 'provenance' must be one of {', '.join(PROVENANCES)}, "
                                 f"got {oc.provenance!r}")
            oc.transferred_actions = int(d.get("transferred_actions") or 0)
            if not 0 <= oc.transferred_actions <= oc.n_actions:
                raise ValueError(f"field 'transferred_actions' must be in 0..n_actions "
                                 f"({oc.n_actions}), got {oc.transferred_actions}")
        except KeyError as exc:
            raise ConfigurationError(f"{where}: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"{where}: {exc}") from None
        if oc.acceleration_sketch.count != oc.n_actions:
            raise ConfigurationError(
                f"{where}: expected {oc.n_actions} per-action maximal accelerations (n_actions) "
                f"in 'acceleration_sketch', got {oc.acceleration_sketch.count}"
            )
        if int(table.sum()) + oc.unclassified_acceleration != oc.n_actions:
            raise ConfigurationError(
                f"{where}: acceleration_classes hold {int(table.sum())} actions plus "
                f"{oc.unclassified_acceleration} unclassified, expected n_actions={oc.n_actions}"
            )
        return oc

    def __repr__(self) -> str:
        return (f"ObjectContainer(object={self.object!r}, class_name={self.class_name!r}, "
                f"state={self.state!r}, n_actions={self.n_actions})")


def _welford(moments: tuple[float, float, float], x: float) -> tuple[float, float, float]:
    """``(n, mean, m2)`` with one more value ``x`` (Welford's update)."""
    n, mean, m2 = moments
    n += 1
    delta = x - mean
    mean += delta / n
    return (n, mean, m2 + delta * (x - mean))


def _log_moments(values: Iterable[float]) -> tuple[float, float, float]:
    """``(n, mean, m2)`` of the logs of ``values`` (m/s^2), floored at :data:`MIN_ACCELERATION`."""
    x = np.log(np.maximum(np.asarray(list(values), dtype=float), MIN_ACCELERATION))
    if not len(x):
        return (0.0, 0.0, 0.0)
    return (float(len(x)), float(x.mean()), float(((x - x.mean()) ** 2).sum()))


def build_containers(actions: Iterable[ActionRecord], **params) -> dict[str, ObjectContainer]:
    """One container per object, in order of first appearance.

    Parameters
    ----------
    actions : iterable of ActionRecord
    **params
        Keyword parameters of :class:`ObjectContainer` (``state``, thresholds).
    """
    out: dict[str, ObjectContainer] = {}
    for a in actions:
        if a.object not in out:
            out[a.object] = ObjectContainer(a.object, **params)
        out[a.object].add(a)
    return out
