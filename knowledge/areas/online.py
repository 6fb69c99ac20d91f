"""Incremental Location Areas for a persistent Working Memory (paper II-C-2a, learned online).

:class:`knowledge.areas.batch.LocationAreaModel` clusters all start and end
positions at once. A Working Memory that learns action by action cannot reread
every earlier position; :class:`OnlineLocationAreas` updates the areas one
point at a time with a state whose size does not depend on the number of
points (``K`` areas, each its exact moments and a bounded window of its most
recent member points), so the cost per point stays flat as the memory grows.
:meth:`OnlineLocationAreas.fit` and :meth:`OnlineLocationAreas.partial_fit`
follow scikit-learn; :meth:`OnlineLocationAreas.add_point` learns one point and
reports what changed.

One step (:meth:`OnlineLocationAreas.add_point`):

1. **Assign or create.** The point joins the area whose membership ellipsoid
   contains it with the smallest normalised distance -- exactly the test of
   :meth:`LocationAreaModel.predict` (``n_sigma``, ``min_radius_m``,
   ``assign_margin_m``, ``metric``). The area's count, centre and ML covariance
   are updated exactly (Welford), its extent as an upper bound, and its
   window of recent points -- its ``split_window_size`` most recent points --
   takes the point. A point in no area founds a new area (radius 0, zero
   covariance).
2. **Merge.** When the touched area's centre now lies inside another area's
   ellipsoid, or the two areas are closer than ``cluster_distance_m`` by the
   batch model's average linkage (estimated from the moments: the root mean
   square distance between their points, ``sqrt(|c_a - c_b|^2 + tr S_a + tr S_b)``),
   the two are fused into the one created first (exact moment union); repeated
   while it applies. Two areas that appeared for one place (an early point
   outside the young area's ellipsoid) grow together and merge this way.
3. **Split.** Every ``split_check_every`` points added to an area (once it has
   ``2 * split_check_every`` points), 2-means on its recent points; the area is
   split when the two sub-centres are farther apart than
   ``cluster_distance_m``, the smaller part holds at least
   ``min_split_fraction`` of the window, and neither sub-centre lies inside
   the other part's ellipsoid (else step 2 would undo the split).

Ids are ``"LA1"``, ``"LA2"``, ... in order of creation and never reused: an id
retired by a merge stays retired, and a split-off part gets a new one. Every
structural change is reported as an :class:`AreaEvent`, so the caller (the
Working Memory) can rename the areas of stored actions and edges.

The area record, the membership test and the moment union of fused areas are
those of the batch model (:mod:`knowledge.areas.geometry`).

Randomness (subsampling the windows of fused areas) is derived
from ``(seed, point number)`` by a counter-based generator, and 2-means
(:func:`knowledge.areas.two_means.two_means`, numpy) has no random start: the
same point sequence gives the same areas and ids, also when the state is saved
with :meth:`OnlineLocationAreas.to_dict` and restored with
:meth:`OnlineLocationAreas.from_dict` in the middle of it.
"""

from __future__ import annotations

import logging
from collections.abc import Hashable, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from knowledge.areas.batch import LocationAreaModel
from knowledge.areas.geometry import (
    MAX_MERGED_FROM,
    LocationArea,
    ShapeCache,
    area_id,
    area_index,
    center_distances,
    check_area_params,
    check_point,
    check_points,
    fusion_groups,
    membership_shapes,
    merge_areas,
    normalized_distances,
    point_moments,
)
from knowledge.areas.two_means import two_means
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.estimator import Estimator

logger = logging.getLogger(__name__)

__all__ = ["EVENT_KINDS", "MAX_MERGED_FROM", "AreaEvent", "OnlineLocationAreas"]

#: Kinds of :class:`AreaEvent`.
EVENT_KINDS = ("created", "moved", "fused", "split")
#: Names that records written before the rename still use, read by
#: :meth:`OnlineLocationAreas.from_dict`: old name -> current name.
_OLD_PARAM_NAMES = {"reservoir_size": "split_window_size"}
_OLD_AREA_FIELDS = {"reservoir": "recent_points"}


@dataclass(frozen=True)
class AreaEvent:
    """A change of the Location Areas made by :class:`OnlineLocationAreas`.

    Attributes
    ----------
    kind : {"created", "moved", "fused", "split"}
        ``created``: a new area ``area`` at the point. ``moved``: the point
        joined ``area`` (its centre and shape were updated). ``fused``: ``other``
        was merged into ``area`` and its id is retired. ``split``: ``area`` kept
        the larger part, the other part became the new area ``other``.
    area : str
        The created / updated / kept area's id.
    other : str or None
        Retired id (``fused``), new id (``split``), else ``None``.
    """

    kind: str
    area: str
    other: str | None = None

    def __post_init__(self):
        if self.kind not in EVENT_KINDS:
            raise ConfigurationError(f"AreaEvent: kind must be one of {', '.join(EVENT_KINDS)}, "
                                     f"got {self.kind!r}")

    def as_tuple(self) -> tuple[str, str, str | None]:
        """``(kind, area, other)``."""
        return (self.kind, self.area, self.other)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields."""
        return {"kind": self.kind, "area": self.area, "other": self.other}


class _AreaState:
    """An area with what the online updates need beyond :class:`LocationArea`."""

    __slots__ = ("area", "index", "scatter", "recent_points", "since_check")

    def __init__(self, area: LocationArea, index: int, scatter: np.ndarray,
                 recent_points: np.ndarray, since_check: int = 0):
        self.area = area
        self.index = int(index)  # 0-based creation number: area.id == area_id(index)
        self.scatter = scatter  # (3, 3) sum of outer products of deviations, m^2
        self.recent_points = recent_points  # (r, 3), r <= split_window_size, metres
        self.since_check = int(since_check)


class OnlineLocationAreas(Estimator):
    """Location Areas learned one start / end position at a time.

    A scikit-learn estimator (:class:`knowledge.estimator.Estimator`, no
    scikit-learn import): the constructor stores the hyper-parameters
    untouched, :meth:`fit` learns a sequence of points from scratch and
    :meth:`partial_fit` (or :meth:`add_point`, which also reports the
    changes) continues learning. The learned state (``next_index_``,
    ``n_points_`` and the areas) exists only after one of them or
    :meth:`from_dict`; ``sklearn.utils.validation.check_is_fitted`` raises
    before. Reading never creates it: before learning, ``areas_`` is an empty
    list and every query answers as for a model without areas (:meth:`assign`
    gives ``None``, :meth:`normalized_distance` shape (0,), :meth:`has_area`
    ``False``), because an unknown place is a fact, not an error -- a Working
    Memory reads the areas of a scene that has learned no action yet.

    Parameters
    ----------
    cluster_distance_m : float
        Sub-centres of a split must be farther apart than this, metres; a
        touched area merges with another whose centre is closer than half of it.
    fuse_distance_m : float
        :meth:`fuse_by_signature` merges areas whose centres are closer, metres.
    min_radius_m, assign_margin_m, n_sigma, metric
        The membership test, as :class:`LocationAreaModel`.
    split_window_size : int
        Most recent member points kept per area, >= 2: the window the split
        test decides on (where the area is used now, not long ago).
    split_check_every : int
        Points added to an area between two split checks, >= 1.
    min_split_fraction : float
        Smallest share of the window the smaller part of a split must hold, in (0, 0.5].
    seed : int
        Seeds the subsampling of fused windows, >= 0 (2-means is deterministic).

    Attributes
    ----------
    areas_ : list of LocationArea
        Active areas in creation order (``first_index`` is the number of the
        point that created the area; ``count`` the points it represents);
        empty before learning (a view of the learned state, not part of it).
    next_index_ : int
        The next area gets id ``area_id(next_index_)``.
    n_points_ : int
        Points learned so far.
    """

    def __init__(
        self,
        cluster_distance_m: float = 0.15,
        fuse_distance_m: float = 0.10,
        min_radius_m: float = 0.04,
        assign_margin_m: float = 0.05,
        n_sigma: float = 2.5,
        metric: str = "mahalanobis",
        split_window_size: int = 64,
        split_check_every: int = 16,
        min_split_fraction: float = 0.2,
        seed: int = 0,
    ):
        self.cluster_distance_m = cluster_distance_m
        self.fuse_distance_m = fuse_distance_m
        self.min_radius_m = min_radius_m
        self.assign_margin_m = assign_margin_m
        self.n_sigma = n_sigma
        self.metric = metric
        self.split_window_size = split_window_size
        self.split_check_every = split_check_every
        self.min_split_fraction = min_split_fraction
        self.seed = seed

    # ------------------------------------------------------------------ checks
    def _membership_params(self) -> dict[str, Any]:
        return {"metric": self.metric, "min_radius_m": self.min_radius_m,
                "assign_margin_m": self.assign_margin_m, "n_sigma": self.n_sigma}

    def _model_params(self) -> dict[str, Any]:
        """Hyper-parameters of the equivalent :class:`LocationAreaModel`."""
        return {"cluster_distance_m": self.cluster_distance_m,
                "fuse_distance_m": self.fuse_distance_m, **self._membership_params()}

    def _check_params(self) -> None:
        check_area_params("OnlineLocationAreas", cluster_distance_m=self.cluster_distance_m,
                          fuse_distance_m=self.fuse_distance_m, min_radius_m=self.min_radius_m,
                          assign_margin_m=self.assign_margin_m, n_sigma=self.n_sigma,
                          metric=self.metric)
        for name, low in (("split_window_size", 2), ("split_check_every", 1), ("seed", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ConfigurationError(
                    f"OnlineLocationAreas: {name} must be an integer >= {low}, got {v!r}")
        f = self.min_split_fraction
        if isinstance(f, bool) or not isinstance(f, (int, float, np.floating)) \
                or not 0.0 < float(f) <= 0.5:
            raise ConfigurationError(
                f"OnlineLocationAreas: min_split_fraction must be a number in (0, 0.5], got {f!r}")

    # ------------------------------------------------------------------ state
    def _reset(self) -> None:
        """Validate the hyper-parameters and start from no area and no point."""
        self._check_params()
        self._areas: list[_AreaState] = []
        self.next_index_ = 0
        self.n_points_ = 0

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "_areas")

    def _state(self) -> list[_AreaState]:
        """The learned areas; an empty list (not stored) before learning."""
        return getattr(self, "_areas", [])

    @property
    def areas_(self) -> list[LocationArea]:
        """Active areas in creation order (the records themselves; do not modify).

        Empty before learning; reading it creates no state.
        """
        return [s.area for s in self._state()]

    # ------------------------------------------------------------ membership
    def _distances(self, points: np.ndarray) -> np.ndarray:
        """Normalised distances, shape (M, K), of checked points (M, 3) from the active areas."""
        areas = [s.area for s in self._state()]
        cache = getattr(self, "_shape_cache", None)
        if cache is None:
            cache = self._shape_cache = ShapeCache("OnlineLocationAreas")
        return normalized_distances(points, cache.get(areas, **self._membership_params()))

    def normalized_distance(self, point) -> np.ndarray:
        """Distance of ``point`` from each area in units of its membership bound.

        Parameters
        ----------
        point : array_like, shape (3,)
            Metres, world frame.

        Returns
        -------
        ndarray, shape (K,)
            In the order of ``areas_``; ``<= 1`` means inside.
        """
        p = check_point(point, "OnlineLocationAreas.normalized_distance")
        return self._distances(p[None, :])[0]

    def _best(self, p: np.ndarray) -> int:
        """Index into the areas of the area containing ``p`` (smallest distance), or -1."""
        q = self._distances(p[None, :])[0]
        if q.size == 0:
            return -1
        k = int(np.argmin(q))
        return k if q[k] <= 1.0 else -1

    def assign(self, point) -> str | None:
        """Id of the area containing ``point`` (shape (3,), metres), or ``None``; no update."""
        p = check_point(point, "OnlineLocationAreas.assign")
        k = self._best(p)
        return None if k < 0 else self._state()[k].area.id

    def has_area(self, id: str) -> bool:
        """Whether ``id`` is an active area (``False`` for retired or unknown ids)."""
        return any(s.area.id == id for s in self._state())

    def area(self, id: str) -> LocationArea:
        """The active area with id ``id``.

        Raises
        ------
        UnknownNameError
            No active area has that id (never created, or retired).
        """
        for s in self._state():
            if s.area.id == id:
                return s.area
        raise UnknownNameError(
            f"no active Location Area {id!r}; active: "
            f"{', '.join(s.area.id for s in self._state()) or 'none'}")

    def model(self) -> LocationAreaModel:
        """A fitted :class:`LocationAreaModel` of copies of the current areas (drawing, export)."""
        return LocationAreaModel.from_areas([replace(s.area) for s in self._state()],
                                            **self._model_params())

    # -------------------------------------------------------------- learning
    def fit(self, X, y=None) -> OnlineLocationAreas:
        """Forget what was learned, then :meth:`partial_fit` the points of ``X``.

        ``X`` (shape (n, 3), metres; n = 0 leaves no area) is checked first:
        on a :class:`TrajectoryError` nothing is forgotten. Returns ``self``;
        raises as :meth:`partial_fit`.
        """
        points = check_points(X, "OnlineLocationAreas.fit")
        self._reset()
        return self.partial_fit(points)

    def partial_fit(self, X, y=None) -> OnlineLocationAreas:
        """Learn the points of ``X`` one by one, in order (:meth:`add_point` each).

        Parameters
        ----------
        X : array_like, shape (n, 3)
            Start and end positions, metres, world frame. All are checked
            before the first is learned.
        y : ignored

        Returns
        -------
        self

        Raises
        ------
        TrajectoryError
            Wrong shape or a non-finite position (its index is named).
        ConfigurationError
            An invalid hyper-parameter.
        """
        points = check_points(X, "OnlineLocationAreas.partial_fit")
        if not hasattr(self, "_areas"):
            self._reset()
        for p in points:
            self.add_point(p)
        return self

    def add_point(self, point) -> list[AreaEvent]:
        """Learn one start or end position and report what changed.

        Parameters
        ----------
        point : array_like, shape (3,)
            Metres, world frame.

        Returns
        -------
        list of AreaEvent
            First ``moved`` or ``created``, then any ``fused`` / ``split``.

        Raises
        ------
        TrajectoryError
            Wrong shape or a non-finite coordinate (its index and the values are named).
        ConfigurationError
            An invalid hyper-parameter.
        """
        p = check_point(point, f"OnlineLocationAreas.add_point (point {getattr(self, 'n_points_', 0)})")
        if not hasattr(self, "_areas"):
            self._reset()
        states = self._areas
        step = self.n_points_
        self.n_points_ += 1
        events: list[AreaEvent] = []
        k = self._best(p)
        if k >= 0:
            s = states[k]
            self._update(s, p, step)
            events.append(AreaEvent("moved", s.area.id))
        else:
            s = self._create(p, step)
            events.append(AreaEvent("created", s.area.id))
        s = self._merge_touched(s, step, events)
        s.since_check += 1
        every = int(self.split_check_every)
        if s.since_check >= every:
            s.since_check = 0
            if s.area.count >= 2 * every:
                self._try_split(s, step, events)
        return events

    def _create(self, p: np.ndarray, step: int) -> _AreaState:
        index = self.next_index_
        self.next_index_ += 1
        area = LocationArea(area_id(index), p.copy(), 0.0, np.zeros((3, 3)), 1, step)
        s = _AreaState(area, index, np.zeros((3, 3)), p[None, :].copy())
        self._areas.append(s)
        logger.debug("created Location Area %s at %s", area.id, p.tolist())
        return s

    def _update(self, s: _AreaState, p: np.ndarray, step: int) -> None:
        a = s.area
        n = a.count + 1
        delta = p - a.center
        center = a.center + delta / n
        s.scatter = s.scatter + np.outer(delta, delta) * ((n - 1) / n)
        shift = float(np.linalg.norm(center - a.center))
        a.radius = float(max(a.radius + shift, np.linalg.norm(p - center)))
        a.center = center
        a.count = n
        a.covariance = s.scatter / n
        # The window holds the area's most recent points: a split is decided on where
        # the area is used now, not on where it was used long ago (after two areas
        # drifted together and fused, their old places must not split them again).
        if len(s.recent_points) < int(self.split_window_size):
            s.recent_points = np.vstack([s.recent_points, p[None, :]])
        else:
            s.recent_points = np.vstack([s.recent_points[1:], p[None, :]])

    # ----------------------------------------------------------------- merge
    def _merge_touched(self, s: _AreaState, step: int, events: list[AreaEvent]) -> _AreaState:
        cd = float(self.cluster_distance_m)
        while len(self._areas) > 1:
            states = self._areas
            me = states.index(s)
            q = self._distances(s.area.center[None, :])[0]
            dist = center_distances([t.area for t in states], to=s.area.center)
            # The batch model's average linkage, from the moments: the root mean square
            # distance between the points of two areas is sqrt(|c_a - c_b|^2 + tr S_a + tr S_b).
            spread = np.array([float(np.trace(t.area.covariance)) for t in states])
            linkage = np.sqrt(dist * dist + spread + spread[me])
            hit = (q <= 1.0) | (linkage < cd)
            hit[me] = False
            if not hit.any():
                break
            cand = np.flatnonzero(hit)
            j = int(cand[np.lexsort((cand, dist[cand]))[0]])  # nearest centre, then lower index
            s = self._fuse_pair(s, states[j], step, events)
        return s

    def _fuse_pair(self, a: _AreaState, b: _AreaState, step: int,
                   events: list[AreaEvent]) -> _AreaState:
        keep, gone = (a, b) if a.index < b.index else (b, a)
        self._absorb(keep, [gone], step)
        self._areas.remove(gone)
        events.append(AreaEvent("fused", keep.area.id, gone.area.id))
        logger.info("fused Location Area %s into %s", gone.area.id, keep.area.id)
        return keep

    def _absorb(self, keep: _AreaState, others: list[_AreaState], step: int) -> None:
        """Exact moment union of ``keep`` and ``others`` into ``keep``; windows subsampled."""
        parts = [keep, *others]
        merged, scatter = merge_areas([t.area for t in parts], keep.area.id,
                                      [t.scatter for t in parts])
        keep.recent_points = self._combine_windows(parts, step)
        keep.scatter = scatter
        keep.since_check = max(t.since_check for t in parts)
        for f in fields(LocationArea):  # in place: the record keeps its identity
            setattr(keep.area, f.name, getattr(merged, f.name))

    def _combine_windows(self, parts: list[_AreaState], step: int) -> np.ndarray:
        """A window of at most ``split_window_size`` points, each part in proportion to its count."""
        size = int(self.split_window_size)
        lengths = np.array([len(t.recent_points) for t in parts])
        if lengths.sum() <= size and all(len(t.recent_points) == t.area.count for t in parts):
            return np.vstack([t.recent_points for t in parts])
        counts = np.array([t.area.count for t in parts], dtype=float)
        target = min(size, int(lengths.sum()))
        quota = np.minimum(lengths, np.floor(target * counts / counts.sum()).astype(int))
        # hand out what rounding left, largest counts first, where points remain
        for i in np.argsort(-counts, kind="stable"):
            extra = min(target - int(quota.sum()), int(lengths[i] - quota[i]))
            if extra > 0:
                quota[i] += extra
        rng = np.random.default_rng([int(self.seed), int(step), 1])
        chosen = []
        for t, k in zip(parts, quota, strict=True):
            if k >= len(t.recent_points):
                chosen.append(t.recent_points)
            elif k > 0:
                idx = np.sort(rng.choice(len(t.recent_points), size=int(k), replace=False))
                chosen.append(t.recent_points[idx])
        return np.vstack(chosen)

    # ----------------------------------------------------------------- split
    @staticmethod
    def _part_shape(pts: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Centre (3,), scatter (3, 3) scaled to ``count`` points and extent of a split part."""
        c, cov, radius = point_moments(pts)
        return c, cov * count, radius

    def _try_split(self, s: _AreaState, step: int, events: list[AreaEvent]) -> None:
        res = s.recent_points
        r = len(res)
        f = float(self.min_split_fraction)
        cd = float(self.cluster_distance_m)
        if r < 4:
            return
        # Two sub-centres with weights w, 1 - w satisfy w (1 - w) |c1 - c2|^2 <= trace(cov):
        # when that cannot exceed cd^2 for w >= f, 2-means cannot split (exact shortcut).
        d = res - res.mean(axis=0)
        if float((d * d).sum()) / r <= f * (1.0 - f) * cd * cd:
            return
        labels = two_means(res)
        sizes = np.bincount(labels, minlength=2)
        if sizes.min() < max(1, int(np.ceil(f * r - 1e-9))):
            return
        c0 = res[labels == 0].mean(axis=0)
        c1 = res[labels == 1].mean(axis=0)
        if float(np.linalg.norm(c0 - c1)) <= cd:
            return
        if sizes[0] != sizes[1]:
            big = int(np.argmax(sizes))
        else:
            big = int(labels[0])  # tie: the part holding the window's first point
        small = 1 - big
        n = s.area.count
        n_big = int(round(n * sizes[big] / r))
        n_big = min(max(n_big, 1), n - 1)
        n_small = n - n_big
        pts_big, pts_small = res[labels == big], res[labels == small]
        cb, sb, rb = self._part_shape(pts_big, n_big)
        cs, ss, rs = self._part_shape(pts_small, n_small)
        # Refuse a split that the merge rule would undo at once.
        probe = membership_shapes(
            [LocationArea("big", cb, rb, sb / n_big, n_big), LocationArea("small", cs, rs, ss / n_small, n_small)],
            **self._membership_params())
        q = normalized_distances(np.array([cs, cb]), probe)
        if q[0, 0] <= 1.0 or q[1, 1] <= 1.0:
            return
        a = s.area
        a.center, a.covariance, a.radius, a.count = cb, sb / n_big, rb, n_big
        s.scatter, s.recent_points, s.since_check = sb, pts_big.copy(), 0
        index = self.next_index_
        self.next_index_ += 1
        new = LocationArea(area_id(index), cs, rs, ss / n_small, n_small, step)
        self._areas.append(_AreaState(new, index, ss, pts_small.copy()))
        events.append(AreaEvent("split", a.id, new.id))
        logger.info("split Location Area %s: new area %s (%d of %d points)", a.id, new.id,
                    n_small, n)

    # ---------------------------------------------------------------- fusing
    def fuse_by_signature(self, signatures: Mapping[str, Hashable]) -> list[AreaEvent]:
        """Merge areas closer than ``fuse_distance_m`` with equal connection signatures.

        As :meth:`LocationAreaModel.fuse` (paper II-C-2a; transitive chains
        become one area; areas missing from ``signatures`` are never merged),
        but keyed by id and without renumbering: each group is fused into its
        earliest-created area and the other ids are retired.

        Parameters
        ----------
        signatures : mapping of str to hashable
            Area id -> connection signature (e.g. from the Functionality Map,
            see :func:`knowledge.areas.batch.connection_signature`).

        Returns
        -------
        list of AreaEvent
            One ``("fused", kept, retired)`` per retired id.
        """
        states = self._state()
        if len(states) < 2:
            return []
        by_index = {i: signatures[s.area.id] for i, s in enumerate(states) if s.area.id in signatures}
        events: list[AreaEvent] = []
        step = self.n_points_
        gone: list[_AreaState] = []
        for members in fusion_groups([s.area for s in states], by_index, self.fuse_distance_m):
            if len(members) < 2:
                continue
            keep = states[members[0]]  # states are in creation order
            others = [states[i] for i in members[1:]]
            self._absorb(keep, others, step)
            for o in others:
                events.append(AreaEvent("fused", keep.area.id, o.area.id))
                logger.info("fused Location Area %s into %s (same signature)", o.area.id, keep.area.id)
            gone.extend(others)
        self._areas = [s for s in states if s not in gone]
        return events

    # ---------------------------------------------------------------- export
    def to_dict(self) -> dict[str, Any]:
        """The whole state as plain JSON data (bounded: K areas x ``split_window_size`` points).

        Keys: ``params`` (the constructor's), ``next_index``, ``n_points`` and
        ``areas`` (each :meth:`LocationArea.to_dict` plus ``scatter`` (3x3, m^2),
        ``recent_points`` (the window, list of [x, y, z], m) and ``since_check``).
        Before learning: the state of no point learned (0, 0 and no area).

        Raises
        ------
        ConfigurationError
            An invalid hyper-parameter.
        """
        self._check_params()
        states = self._state()
        params = self.get_params()
        return {
            "params": {k: (v if isinstance(v, str) else (int(v) if isinstance(v, (int, np.integer))
                                                        else float(v))) for k, v in params.items()},
            "next_index": int(getattr(self, "next_index_", 0)),
            "n_points": int(getattr(self, "n_points_", 0)),
            "areas": [{**s.area.to_dict(),
                       "scatter": [[float(v) for v in row] for row in s.scatter],
                       "recent_points": [[float(v) for v in row] for row in s.recent_points],
                       "since_check": int(s.since_check)} for s in states],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> OnlineLocationAreas:
        """Inverse of :meth:`to_dict`; learning continues exactly as without the round trip.

        Also reads records written before the window was renamed: parameter
        ``reservoir_size`` (now ``split_window_size``) and area field
        ``reservoir`` (now ``recent_points``), also mixed within one record.

        Raises
        ------
        ConfigurationError
            A missing or malformed field (named).
        """
        where = "online Location Areas record"
        params = dict(d.get("params", {}))
        for old, new in _OLD_PARAM_NAMES.items():
            if old in params:
                value = params.pop(old)
                params.setdefault(new, value)
        try:
            self = cls(**params)
        except TypeError as exc:
            raise ConfigurationError(f"{where}: field 'params': {exc}") from None
        self._reset()
        try:
            self.next_index_ = int(d["next_index"])
            self.n_points_ = int(d["n_points"])
            records = list(d["areas"])
        except KeyError as exc:
            raise ConfigurationError(f"{where}: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"{where}: {exc}") from None
        last = -1
        for pos, r in enumerate(records):
            area = LocationArea.from_dict(r)
            r = {_OLD_AREA_FIELDS.get(k, k): v for k, v in r.items()
                 if not (k in _OLD_AREA_FIELDS and _OLD_AREA_FIELDS[k] in r)}
            try:
                scatter = np.asarray(r["scatter"], dtype=float)
                window = np.asarray(r["recent_points"], dtype=float).reshape(-1, 3)
                since = int(r.get("since_check", 0))
            except KeyError as exc:
                raise ConfigurationError(f"{where}: area {pos} ({area.id}): missing field "
                                         f"{exc.args[0]!r}") from None
            except (TypeError, ValueError) as exc:
                raise ConfigurationError(f"{where}: area {pos} ({area.id}): {exc}") from None
            index = area_index(area.id)
            if area_id(index) != area.id or not last < index < self.next_index_:
                raise ConfigurationError(
                    f"{where}: area {pos}: id {area.id!r} out of order or >= next_index "
                    f"({self.next_index_})")
            last = index
            if scatter.shape != (3, 3) or not np.isfinite(scatter).all():
                raise ConfigurationError(f"{where}: area {area.id}: field 'scatter' must be a finite 3x3 matrix")
            if not 1 <= len(window) <= int(self.split_window_size) or not np.isfinite(window).all():
                raise ConfigurationError(
                    f"{where}: area {area.id}: field 'recent_points' must hold "
                    f"1..{self.split_window_size} finite positions")
            self._areas.append(_AreaState(area, index, scatter, window, since))
        return self
