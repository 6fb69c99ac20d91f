"""Location Areas: the places where manipulation actions start and end (paper II-B, II-C-2a).

The start and end positions of the observed actions are clustered; each cluster
is a Location Area ("LA1", "LA2", ...). The number of areas is *not* given:
clusters are found with agglomerative clustering and a distance threshold.

Why agglomerative clustering with **average linkage** and a threshold in metres:

* the number of areas is unknown, and a threshold in metres is a physical
  statement ("placements further apart than ~15 cm are different places");
* it is deterministic (no random initialisation, unlike k-means);
* it works for N = 1 (one area) and N = 2;
* unlike single linkage it does not chain distinct areas together through a few
  intermediate points, and unlike complete linkage it does not split a spread
  area (a long shelf) into pieces; an outlier far from every area stays a
  singleton and does not drag the centres of the real areas. With
  ``min_count > 1`` such singletons are discarded as noise (label -1).

Membership (``predict``) is a Mahalanobis-style test with a floor: each area is
an ellipsoid whose semi-axes along the principal directions of its point
covariance are ``max(n_sigma * sigma_j, min_radius_m) + assign_margin_m``; a
point belongs to the area whose ellipsoid contains it with the smallest
normalised distance, or to no area (-1) -- an unknown place is a fact, not an
error. ``metric="euclidean"`` uses spheres of radius
``max(radius, min_radius_m) + assign_margin_m`` instead. The area record, the
membership test and the moment union of fused areas are shared with the online
areas, in :mod:`knowledge.areas.geometry`.

Area ids are ordered by first appearance: the area containing the earliest
point of the ``fit`` input is ``LA1``, and so on. Feeding the points in time
order (start, end of action 1, start, end of action 2, ...; see
:func:`action_points`) makes ``LA1`` the place where the first action started.
"""

from __future__ import annotations

import logging
from collections import Counter, defaultdict
from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from knowledge.areas.geometry import (
    AREA_PREFIX,
    LocationArea,
    ShapeCache,
    Shapes,
    area_id,
    check_area_params,
    check_points,
    fusion_groups,
    merge_areas,
    normalized_distances,
    point_moments,
)
from knowledge.errors import ConfigurationError, UnknownNameError, not_fitted
from knowledge.estimator import ClusterMixin, Estimator
from knowledge.records.action import MODES, PATHS, ActionRecord

logger = logging.getLogger(__name__)

__all__ = ["AREA_PREFIX", "LocationArea", "LocationAreaModel", "action_points", "area_id",
           "assign_areas", "connection_signature", "learn_location_areas"]


class LocationAreaModel(ClusterMixin, Estimator):
    """Clusters start and end positions into Location Areas and assigns new positions.

    Parameters
    ----------
    cluster_distance_m : float
        Average-linkage threshold, metres: two groups of points are merged while
        the mean distance between their points is below it.
    fuse_distance_m : float
        :meth:`fuse` merges areas whose centres are closer than this, metres.
    min_radius_m : float
        Floor of an area's extent in the membership test, metres (an area seen
        once is not a point).
    assign_margin_m : float
        Added to every semi-axis of the membership test, metres.
    n_sigma : float
        Semi-axes of the Mahalanobis test in standard deviations.
    metric : {"mahalanobis", "euclidean"}
        Membership test, see the module docstring.
    min_count : int
        Clusters with fewer points are discarded as noise (their points get -1).
        With the default 1, every observed place is an area.

    Attributes
    ----------
    areas_ : list of LocationArea
        Ordered by first appearance; ``areas_[k].id == area_id(k)``.
    labels_ : ndarray of int, shape (N,)
        Area index of each ``fit`` point (-1 for discarded noise).
    points_ : ndarray, shape (N, 3) or None
        The ``fit`` points, metres (``None`` for a model made by :meth:`from_areas`).
    fused_ : list of tuple of str
        One entry per area produced by fusing: the ids (before fusing) it merged.
    fusion_map_ : dict of str to str
        Id before the last :meth:`fuse` -> id after it (identity when nothing was merged).
    """

    def __init__(
        self,
        cluster_distance_m: float = 0.15,
        fuse_distance_m: float = 0.10,
        min_radius_m: float = 0.04,
        assign_margin_m: float = 0.05,
        n_sigma: float = 2.5,
        metric: str = "mahalanobis",
        min_count: int = 1,
    ):
        self.cluster_distance_m = cluster_distance_m
        self.fuse_distance_m = fuse_distance_m
        self.min_radius_m = min_radius_m
        self.assign_margin_m = assign_margin_m
        self.n_sigma = n_sigma
        self.metric = metric
        self.min_count = min_count

    # ------------------------------------------------------------------ checks
    def _check_params(self) -> None:
        check_area_params("LocationAreaModel", cluster_distance_m=self.cluster_distance_m,
                          fuse_distance_m=self.fuse_distance_m, min_radius_m=self.min_radius_m,
                          assign_margin_m=self.assign_margin_m, n_sigma=self.n_sigma,
                          metric=self.metric)
        if not isinstance(self.min_count, (int, np.integer)) or self.min_count < 1:
            raise ConfigurationError(
                f"LocationAreaModel: min_count must be an integer >= 1, got {self.min_count!r}"
            )

    def _check_fitted(self) -> None:
        if not hasattr(self, "areas_"):
            raise not_fitted(
                "LocationAreaModel is not fitted: call fit(points) or from_areas(areas) first"
            )

    # --------------------------------------------------------------- learning
    def fit(self, points, y=None) -> LocationAreaModel:
        """Cluster positions into Location Areas.

        Parameters
        ----------
        points : array_like, shape (N, 3)
            Start and end positions, metres, world frame. N = 0 gives no areas.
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
        self._check_params()
        p = check_points(points)
        n = len(p)
        if n == 0:
            raw = np.zeros(0, dtype=int)
        elif n == 1:
            raw = np.zeros(1, dtype=int)
        else:
            from sklearn.cluster import AgglomerativeClustering  # ~1 s to import: where it runs

            raw = AgglomerativeClustering(
                n_clusters=None,
                distance_threshold=float(self.cluster_distance_m),
                linkage="average",
                metric="euclidean",
            ).fit(p).labels_
        sizes = np.bincount(raw) if n else np.zeros(0, dtype=int)
        # Order clusters by first appearance; drop the ones smaller than min_count.
        _, first = np.unique(raw, return_index=True)  # first index of each raw label
        order = [int(raw[i]) for i in np.sort(first) if sizes[raw[i]] >= self.min_count]
        remap = np.full(len(sizes), -1, dtype=int)
        remap[order] = np.arange(len(order))
        labels = remap[raw] if n else raw
        areas = []
        for k in range(len(order)):
            members = np.flatnonzero(labels == k)
            c, cov, r = point_moments(p[members])
            areas.append(LocationArea(area_id(k), c, r, cov, len(members), int(members[0])))
        self.areas_ = areas
        self.labels_ = labels
        self.points_ = p.copy()
        self.fused_ = []
        self.fusion_map_ = {a.id: a.id for a in areas}
        n_noise = int((labels < 0).sum())
        logger.debug("Location Areas: %d areas from %d points (%d noise)", len(areas), n, n_noise)
        return self

    @classmethod
    def from_areas(cls, areas: Sequence[LocationArea], **params) -> LocationAreaModel:
        """A fitted model from stored areas (e.g. from the Working Memory).

        Parameters
        ----------
        areas : sequence of LocationArea
            Kept in the given order; their ids are kept as they are.
        **params
            Hyper-parameters, as for the constructor.
        """
        model = cls(**params)
        model._check_params()
        model.areas_ = [replace(a) for a in areas]
        model.labels_ = np.zeros(0, dtype=int)
        model.points_ = None
        model.fused_ = []
        model.fusion_map_ = {a.id: a.id for a in model.areas_}
        return model

    # ------------------------------------------------------------- assignment
    def _shapes(self) -> Shapes:
        """Centres (K, 3), principal axes (K, 3, 3) as columns, semi-axes (K, 3) in metres.

        Cached on the areas' values and the hyper-parameters, which assignment
        reads again and again.
        """
        cache = getattr(self, "_shape_cache", None)
        if cache is None:
            cache = self._shape_cache = ShapeCache("LocationAreaModel")
        return cache.get(self.areas_, metric=self.metric, min_radius_m=self.min_radius_m,
                         assign_margin_m=self.assign_margin_m, n_sigma=self.n_sigma)

    def normalized_distance(self, points) -> np.ndarray:
        """Distance of each point from each area in units of the area's membership bound.

        Parameters
        ----------
        points : array_like, shape (M, 3)
            Positions, metres.

        Returns
        -------
        ndarray, shape (M, K)
            ``<= 1`` means inside the area's ellipsoid (or sphere); a useful
            surprise score for "unknown place".
        """
        self._check_fitted()
        return normalized_distances(check_points(points), self._shapes())

    def predict(self, points) -> np.ndarray:
        """Area index of each point, or -1 when it lies in no area.

        Parameters
        ----------
        points : array_like, shape (M, 3)
            Positions, metres, world frame.

        Returns
        -------
        ndarray of int, shape (M,)
            Index into ``areas_`` of the containing area with the smallest
            normalised distance; -1 outside every area.

        Raises
        ------
        NotFittedError
            Before :meth:`fit` / :meth:`from_areas`.
        """
        q = self.normalized_distance(points)
        if q.shape[1] == 0:
            return np.full(q.shape[0], -1, dtype=int)
        best = np.argmin(q, axis=1)
        inside = q[np.arange(len(q)), best] <= 1.0
        return np.where(inside, best, -1).astype(int)

    def area_ids(self, indices) -> list[str | None]:
        """Ids of area indices (as :meth:`predict` returns); -1 becomes ``None``.

        Raises
        ------
        ConfigurationError
            An index outside ``-1 .. len(areas_) - 1``.
        """
        self._check_fitted()
        out: list[str | None] = []
        for pos, i in enumerate(np.asarray(indices, dtype=int).reshape(-1)):
            if i == -1:
                out.append(None)
            elif 0 <= i < len(self.areas_):
                out.append(self.areas_[i].id)
            else:
                raise ConfigurationError(
                    f"area index {int(i)} at position {pos}: expected -1 or 0..{len(self.areas_) - 1}"
                )
        return out

    def index_of(self, area: str) -> int:
        """Index in ``areas_`` of the area with id ``area``.

        Raises
        ------
        UnknownNameError
            No such area.
        """
        self._check_fitted()
        for k, a in enumerate(self.areas_):
            if a.id == area:
                return k
        raise UnknownNameError(
            f"no Location Area {area!r}; known: {', '.join(a.id for a in self.areas_) or 'none'}"
        )

    # ----------------------------------------------------------------- fusing
    def fuse(self, signatures: Mapping[int, Hashable]) -> LocationAreaModel:
        """Merge areas that are close and have the same connection properties.

        Areas ``i`` and ``j`` are merged when their centres are closer than
        ``fuse_distance_m`` **and** ``signatures[i] == signatures[j]``
        (paper II-C-2a). Merging is transitive (a chain of qualifying pairs
        becomes one area). Areas missing from ``signatures`` are never merged.
        The merged area's centre and covariance are the exact moments of the
        union; its radius is recomputed from the ``fit`` points when the model
        has them, else bounded from above. Areas are renumbered by first
        appearance; ``fusion_map_`` translates old ids to new ones, ``labels_``
        is remapped and ``fused_`` records every merge.

        Parameters
        ----------
        signatures : mapping of int to hashable
            Area index -> connection signature (see :func:`connection_signature`).

        Returns
        -------
        self
        """
        self._check_fitted()
        areas = self.areas_
        k = len(areas)
        groups = fusion_groups(areas, signatures, self.fuse_distance_m)
        # New order: by first appearance of each group (the min first_index of its members).
        ordered = sorted(groups, key=lambda g: min(areas[i].first_index for i in g))
        old_to_new = np.full(k, -1, dtype=int)
        new_areas: list[LocationArea] = []
        fusion_map: dict[str, str] = {}
        for new_k, members in enumerate(ordered):
            new_id = area_id(new_k)
            for i in members:
                old_to_new[i] = new_k
                fusion_map[areas[i].id] = new_id
            if len(members) == 1:
                a = areas[members[0]]
                new_areas.append(replace(a, id=new_id))
                continue
            new_areas.append(self._merge([areas[i] for i in members], members, new_id))
            merged = tuple(areas[i].id for i in members)
            self.fused_.append(merged)
            logger.info("fused Location Areas %s into %s", ", ".join(merged), new_id)
        if len(self.labels_):
            self.labels_ = np.where(self.labels_ >= 0, old_to_new[np.clip(self.labels_, 0, None)], -1)
        self.areas_ = new_areas
        self.fusion_map_ = fusion_map
        return self

    def _merge(self, parts: list[LocationArea], indices: list[int], new_id: str) -> LocationArea:
        """The exact moment union of ``parts`` (areas ``indices``), its radius exact when possible."""
        merged, _ = merge_areas(parts, new_id)
        if self.points_ is not None and len(self.labels_):
            members = np.isin(self.labels_, indices)
            merged.radius = float(np.linalg.norm(self.points_[members] - merged.center, axis=1).max())
        return merged


# ---------------------------------------------------------------------- helpers
def action_points(actions: Sequence[ActionRecord]) -> np.ndarray:
    """Start and end positions of actions, interleaved in the actions' order.

    Parameters
    ----------
    actions : sequence of ActionRecord

    Returns
    -------
    ndarray, shape (2 * len(actions), 3)
        Row ``2 i`` is action ``i``'s start, row ``2 i + 1`` its end, metres.
    """
    if not actions:
        return np.zeros((0, 3))
    rows = []
    for a in actions:
        rows.append(a.start_position)
        rows.append(a.end_position)
    return check_points(rows, name="action start/end positions")


def _majority(counter: Counter, order: Sequence[str]) -> str:
    """Most common value; ties go to the earlier value in ``order``."""
    return max(order, key=lambda v: (counter[v], -order.index(v)))


def connection_signature(
    actions: Iterable[ActionRecord],
    area_of_start: Sequence[int],
    area_of_end: Sequence[int],
) -> dict[int, frozenset]:
    """Connection properties each area takes part in, for :meth:`LocationAreaModel.fuse`.

    The signature of an area is the set of ``(object, direction, mode, path)``
    with ``direction`` ``"out"`` for actions starting there and ``"in"`` for
    actions ending there, and ``mode`` / ``path`` the majority value over those
    actions (ties: ``lift`` before ``push``, ``constrained`` before
    ``arbitrary``). Majorities rather than every value seen make the signature
    robust to an occasional misclassified action.

    Parameters
    ----------
    actions : iterable of ActionRecord
    area_of_start, area_of_end : sequence of int, shape (N,)
        Area index of each action's start and end (-1 for no area), e.g. from
        ``model.predict``.

    Returns
    -------
    dict of int to frozenset
        Only areas that some action starts or ends in.
    """
    actions = list(actions)
    s = np.asarray(area_of_start, dtype=int).reshape(-1)
    e = np.asarray(area_of_end, dtype=int).reshape(-1)
    if len(s) != len(actions) or len(e) != len(actions):
        raise ConfigurationError(
            f"connection_signature: expected one start and one end area per action "
            f"({len(actions)}), got {len(s)} and {len(e)}"
        )
    tallies: dict[tuple[int, str, str], tuple[Counter, Counter]] = {}
    for a, i, j in zip(actions, s, e, strict=True):
        for area, direction in ((int(i), "out"), (int(j), "in")):
            if area < 0:
                continue
            modes, paths = tallies.setdefault((area, a.object, direction), (Counter(), Counter()))
            modes[a.mode] += 1
            paths[a.path] += 1
    sig: dict[int, set] = defaultdict(set)
    for (area, obj, direction), (modes, paths) in tallies.items():
        sig[area].add((obj, direction, _majority(modes, MODES), _majority(paths, PATHS)))
    return {k: frozenset(v) for k, v in sorted(sig.items())}


def assign_areas(model: LocationAreaModel, actions: Sequence[ActionRecord]) -> list[ActionRecord]:
    """Copies of the actions with ``start_area`` / ``end_area`` set from ``model``.

    Positions outside every area get ``None``.
    """
    if not actions:
        return []
    idx = model.predict(action_points(actions))
    ids = model.area_ids(idx)
    return [replace(a, start_area=ids[2 * i], end_area=ids[2 * i + 1])
            for i, a in enumerate(actions)]


def learn_location_areas(
    actions: Sequence[ActionRecord],
    model: LocationAreaModel | None = None,
    *,
    fuse: bool = True,
) -> tuple[LocationAreaModel, list[ActionRecord]]:
    """Cluster the actions' start/end positions, fuse, and assign areas.

    Parameters
    ----------
    actions : sequence of ActionRecord
        In time order (this orders the area ids).
    model : LocationAreaModel, optional
        Unfitted model carrying the hyper-parameters (default: defaults).
    fuse : bool
        Fuse close areas with equal :func:`connection_signature`, then re-assign.

    Returns
    -------
    model : LocationAreaModel
        Fitted (and fused).
    actions : list of ActionRecord
        Copies with ``start_area`` / ``end_area`` set.
    """
    model = LocationAreaModel() if model is None else model
    model.fit(action_points(actions))
    if fuse and len(model.areas_) > 1:
        idx = model.predict(action_points(actions))
        model.fuse(connection_signature(actions, idx[0::2], idx[1::2]))
    return model, assign_areas(model, actions)
