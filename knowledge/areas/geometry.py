"""Geometry shared by the batch and the online Location Areas (paper II-B, II-C-2a).

:class:`~knowledge.areas.batch.LocationAreaModel` (clustered over a batch) and
:class:`~knowledge.areas.online.OnlineLocationAreas` (learned point by point)
describe an area the same way and merge areas the same way; this module holds
that description once:

* :class:`LocationArea`, the record of one area, and its ids
  (:func:`area_id`, :func:`area_index`);
* the moments of points (:func:`point_moments`) and the exact moment union of
  areas (:func:`merge_areas`: count, mean, scatter; the extent as an upper
  bound), with the ``merged_from`` bookkeeping capped at
  :data:`MAX_MERGED_FROM` ids (:func:`merged_ids`);
* the distances both estimators decide with: between area centres
  (:func:`center_distances`), the groups that fuse on equal connection
  signatures (:func:`fusion_groups`, a :class:`networkx.utils.UnionFind`), and
  the membership test in units of each area's bound
  (:func:`membership_shapes`, :func:`normalized_distances`,
  :class:`ShapeCache`).

Membership is a Mahalanobis-style test with a floor: each area is an ellipsoid
whose semi-axes along the principal directions of its point covariance are
``max(n_sigma * sigma_j, min_radius_m) + assign_margin_m``; with
``metric="euclidean"`` a sphere of radius
``max(radius, min_radius_m) + assign_margin_m``. A normalised distance
``<= 1`` means inside.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from networkx.utils import UnionFind

from knowledge.errors import ConfigurationError, TrajectoryError

#: Prefix of Location Area ids.
AREA_PREFIX = "LA"
#: Most ids kept in an area's ``merged_from`` (its own first, then the latest
#: retired ones), which keeps the state bounded; fusion events are the full record.
MAX_MERGED_FROM = 16
#: Membership tests (see the module docstring).
METRICS = ("mahalanobis", "euclidean")

#: ``(centers (K, 3) m, principal axes (K, 3, 3) as columns, semi-axes (K, 3) m)``.
Shapes = tuple[np.ndarray, np.ndarray, np.ndarray]


def area_id(index: int) -> str:
    """The id of the area at 0-based ``index``: ``0 -> "LA1"``."""
    return f"{AREA_PREFIX}{index + 1}"


def area_index(id: str) -> int:
    """The 0-based index an id stands for, the inverse of :func:`area_id`: ``"LA1" -> 0``.

    Raises
    ------
    ConfigurationError
        ``id`` is not ``"LA<n>"``.
    """
    try:
        return int(id[len(AREA_PREFIX):]) - 1
    except ValueError:
        raise ConfigurationError(f"area id {id!r}: expected '{AREA_PREFIX}<n>'") from None


@dataclass
class LocationArea:
    """One Location Area.

    Attributes
    ----------
    id : str
        ``"LA1"``, ``"LA2"``, ... (1-based, ordered by first appearance).
    center : ndarray, shape (3,)
        Mean of the member points, metres, world frame.
    radius : float
        Extent: largest distance of a member point from ``center``, metres
        (0 for a single point). After fusing without the member points it is an
        upper bound.
    covariance : ndarray, shape (3, 3)
        Maximum-likelihood (``ddof=0``) covariance of the member points, m^2.
    count : int
        Number of member points (starts plus ends).
    first_index : int
        Index, in the ``fit`` input, of the first member point (orders the ids).
    merged_from : tuple of str
        Ids (before fusing) of the areas this one was fused from; empty if never
        fused. At most :data:`MAX_MERGED_FROM` ids (the first, then the latest).
    """

    id: str
    center: np.ndarray
    radius: float
    covariance: np.ndarray
    count: int
    first_index: int = 0
    merged_from: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self):
        c = np.asarray(self.center, dtype=float).reshape(-1)
        cov = np.asarray(self.covariance, dtype=float)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise ConfigurationError(
                f"Location Area {self.id!r}: center must be 3 finite numbers, got {self.center!r}"
            )
        if cov.shape != (3, 3) or not np.isfinite(cov).all():
            raise ConfigurationError(
                f"Location Area {self.id!r}: covariance must be a finite 3x3 matrix, "
                f"got shape {cov.shape}"
            )
        if not np.isfinite(self.radius) or self.radius < 0:
            raise ConfigurationError(
                f"Location Area {self.id!r}: radius must be a finite number >= 0 m, "
                f"got {self.radius!r}"
            )
        if int(self.count) < 1:
            raise ConfigurationError(
                f"Location Area {self.id!r}: count must be >= 1, got {self.count!r}"
            )
        self.center = c
        self.covariance = 0.5 * (cov + cov.T)
        self.radius = float(self.radius)
        self.count = int(self.count)
        self.first_index = int(self.first_index)
        self.merged_from = tuple(self.merged_from)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields (plain lists and numbers)."""
        return {
            "id": self.id,
            "center": [float(v) for v in self.center],
            "radius": float(self.radius),
            "covariance": [[float(v) for v in row] for row in self.covariance],
            "count": int(self.count),
            "first_index": int(self.first_index),
            "merged_from": list(self.merged_from),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> LocationArea:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ConfigurationError
            When a required field (``id``, ``center``, ``radius``, ``covariance``,
            ``count``) is missing or malformed.
        """
        try:
            return cls(
                id=str(d["id"]),
                center=np.asarray(d["center"], dtype=float),
                radius=float(d["radius"]),
                covariance=np.asarray(d["covariance"], dtype=float),
                count=int(d["count"]),
                first_index=int(d.get("first_index", 0)),
                merged_from=tuple(d.get("merged_from", ())),
            )
        except KeyError as exc:
            raise ConfigurationError(
                f"Location Area record {dict(d)!r}: missing field {exc.args[0]!r}"
            ) from None
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"Location Area record {dict(d)!r}: {exc}") from None


# ------------------------------------------------------------------ points
def check_points(points, name: str = "points") -> np.ndarray:
    """Points as a float array of shape (N, 3), metres.

    A single point of shape (3,) becomes (1, 3); an empty array becomes (0, 3).

    Raises
    ------
    TrajectoryError
        Another shape, or a non-finite position (its row index is named).
    """
    p = np.asarray(points, dtype=float)
    if p.ndim == 1 and p.shape == (3,):
        p = p[None, :]
    if p.ndim == 1 and p.size == 0:
        p = p.reshape(0, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise TrajectoryError(f"{name}: expected positions of shape (N, 3) in metres, got shape {p.shape}")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise TrajectoryError(f"{name}: non-finite position at index {i}: {p[i].tolist()}")
    return p


def check_point(point, where: str) -> np.ndarray:
    """One position as a float array of shape (3,), metres.

    Raises
    ------
    TrajectoryError
        Another shape, or a non-finite coordinate (its index and the values are named).
    """
    p = np.asarray(point, dtype=float)
    if p.shape != (3,):
        raise TrajectoryError(f"{where}: expected one position of shape (3,) in metres, "
                              f"got shape {p.shape}")
    if not np.isfinite(p).all():
        bad = [int(i) for i in np.flatnonzero(~np.isfinite(p))]
        raise TrajectoryError(f"{where}: non-finite coordinate at index {bad[0]}: {p.tolist()}")
    return p


def point_moments(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Mean, ML covariance and extent of points.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        N >= 1 finite positions, metres.

    Returns
    -------
    center : ndarray, shape (3,)
        Mean, metres.
    covariance : ndarray, shape (3, 3)
        Maximum-likelihood (``ddof=0``) covariance, symmetric, m^2.
    radius : float
        Largest distance of a point from the mean, metres.
    """
    c = points.mean(axis=0)
    d = points - c
    cov = d.T @ d / len(points)
    radius = float(np.sqrt((d * d).sum(axis=1).max()))
    return c, 0.5 * (cov + cov.T), radius


# ------------------------------------------------------------------ merging
def merged_ids(parts: Sequence[LocationArea]) -> tuple[str, ...]:
    """``merged_from`` of the union of ``parts``: each part's ``merged_from`` (or id), in order.

    Capped at :data:`MAX_MERGED_FROM` ids: the first one, then the latest.
    """
    ids: list[str] = []
    for a in parts:
        ids.extend(a.merged_from or (a.id,))
    if len(ids) > MAX_MERGED_FROM:
        ids = ids[:1] + ids[1 - MAX_MERGED_FROM:]
    return tuple(ids)


def merge_areas(parts: Sequence[LocationArea], new_id: str,
                scatters: Sequence[np.ndarray] | None = None) -> tuple[LocationArea, np.ndarray]:
    """The exact moment union of areas, as one area.

    Parameters
    ----------
    parts : sequence of LocationArea
        At least one area.
    new_id : str
        Id of the union.
    scatters : sequence of ndarray, shape (3, 3), optional
        Each part's scatter (sum of the outer products of its points' deviations
        from its centre, m^2) when known exactly; default ``count * covariance``.

    Returns
    -------
    area : LocationArea
        Count and centre of the union, its ML covariance ``scatter / count``,
        the earliest ``first_index``, :func:`merged_ids` of the parts and, as
        ``radius``, the upper bound ``max |c_i - c| + r_i`` of its extent (m;
        recompute it from the member points when they are at hand).
    scatter : ndarray, shape (3, 3)
        Scatter of the union, m^2.
    """
    counts = np.array([a.count for a in parts], dtype=float)
    total = counts.sum()
    centers = np.array([a.center for a in parts])
    c = (counts[:, None] * centers).sum(axis=0) / total
    scatter = np.zeros((3, 3))
    for i, (n, a) in enumerate(zip(counts, parts, strict=True)):
        d = a.center - c
        if scatters is None:  # n (C_i + d d^T): the rounding the batch model always had
            scatter += n * (a.covariance + np.outer(d, d))
        else:
            scatter += scatters[i] + n * np.outer(d, d)
    radius = float(max(np.linalg.norm(a.center - c) + a.radius for a in parts))
    area = LocationArea(new_id, c, radius, scatter / total, int(total),
                        min(a.first_index for a in parts), merged_ids(parts))
    return area, scatter


# ---------------------------------------------------------------- distances
def center_distances(areas: Sequence[LocationArea], to: np.ndarray | None = None) -> np.ndarray:
    """Euclidean distances between area centres, metres.

    Parameters
    ----------
    areas : sequence of LocationArea
        K areas.
    to : ndarray, shape (3,), optional
        A position, metres.

    Returns
    -------
    ndarray, shape (K, K), or shape (K,) with ``to``
        Between every two centres, or from each centre to ``to``.
    """
    centers = np.array([a.center for a in areas], dtype=float).reshape(len(areas), 3)
    if to is not None:
        return np.linalg.norm(centers - to, axis=1)
    return np.linalg.norm(centers[:, None, :] - centers[None, :, :], axis=2)


def fusion_groups(areas: Sequence[LocationArea], signatures: Mapping[int, Hashable],
                  fuse_distance_m: float) -> list[list[int]]:
    """Areas that fuse: closer than ``fuse_distance_m`` with equal connection signatures.

    Transitive (a chain of qualifying pairs is one group, paper II-C-2a); an
    area missing from ``signatures`` is never fused.

    Parameters
    ----------
    areas : sequence of LocationArea
        K areas.
    signatures : mapping of int to hashable
        Index into ``areas`` -> connection signature.
    fuse_distance_m : float
        Largest distance between fused centres (exclusive), metres.

    Returns
    -------
    list of list of int
        Every index exactly once; each group ascending, the groups ordered by
        their smallest index.
    """
    k = len(areas)
    groups = UnionFind(range(k))
    if k > 1:
        dist = center_distances(areas)
        limit = float(fuse_distance_m)
        for i in range(k):
            if i not in signatures:
                continue
            for j in range(i + 1, k):
                if j in signatures and dist[i, j] < limit and signatures[i] == signatures[j]:
                    groups.union(i, j)
    return sorted((sorted(g) for g in groups.to_sets()), key=lambda g: g[0])


def check_area_params(where: str, **params: Any) -> None:
    """Validate distance hyper-parameters by name.

    ``metric`` must be one of :data:`METRICS`; every other value (metres, or
    ``n_sigma``) a finite number >= 0, and ``cluster_distance_m`` > 0.

    Raises
    ------
    ConfigurationError
        Naming ``where``, the parameter and its value.
    """
    for name, v in params.items():
        if name == "metric":
            continue
        try:
            ok = np.isfinite(float(v)) and float(v) >= 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ConfigurationError(f"{where}: {name} must be a finite number >= 0, got {v!r}")
    if "cluster_distance_m" in params and float(params["cluster_distance_m"]) <= 0:
        raise ConfigurationError(
            f"{where}: cluster_distance_m must be > 0 m, got {params['cluster_distance_m']!r}")
    if "metric" in params and params["metric"] not in METRICS:
        raise ConfigurationError(
            f"{where}: metric must be 'mahalanobis' or 'euclidean', got {params['metric']!r}")


def membership_shapes(areas: Sequence[LocationArea], *, metric: str, min_radius_m: float,
                      assign_margin_m: float, n_sigma: float) -> Shapes:
    """The membership ellipsoids (or spheres) of areas.

    Parameters
    ----------
    areas : sequence of LocationArea
        K areas.
    metric : {"mahalanobis", "euclidean"}
    min_radius_m, assign_margin_m : float
        Floor of an extent and margin added to every semi-axis, metres.
    n_sigma : float
        Semi-axes of the Mahalanobis test in standard deviations.

    Returns
    -------
    centers : ndarray, shape (K, 3)
        Metres.
    axes : ndarray, shape (K, 3, 3)
        Principal directions as columns.
    semi : ndarray, shape (K, 3)
        Semi-axes, metres.
    """
    k = len(areas)
    centers = np.array([a.center for a in areas], dtype=float).reshape(k, 3)
    floor = float(min_radius_m)
    margin = float(assign_margin_m)
    if metric == "euclidean":
        radii = np.array([max(a.radius, floor) for a in areas], dtype=float)
        axes = np.broadcast_to(np.eye(3), (k, 3, 3))
        semi = np.repeat((radii + margin)[:, None], 3, axis=1)
        return centers, axes, semi
    if k == 0:
        return centers, np.zeros((0, 3, 3)), np.zeros((0, 3))
    covs = np.array([a.covariance for a in areas], dtype=float).reshape(k, 3, 3)
    eigval, axes = np.linalg.eigh(covs)
    sigma = np.sqrt(np.clip(eigval, 0.0, None))
    semi = np.maximum(float(n_sigma) * sigma, floor) + margin
    return centers, axes, semi


def normalized_distances(points: np.ndarray, shapes: Shapes) -> np.ndarray:
    """Distance of each point from each area in units of the area's membership bound.

    Parameters
    ----------
    points : ndarray, shape (M, 3)
        Checked positions (:func:`check_points`), metres.
    shapes : tuple
        :func:`membership_shapes` of K areas.

    Returns
    -------
    ndarray, shape (M, K)
        ``<= 1`` means inside the area's ellipsoid (or sphere).
    """
    centers, axes, semi = shapes
    if len(centers) == 0:
        return np.zeros((len(points), 0))
    d = points[:, None, :] - centers[None, :, :]  # (M, K, 3)
    proj = np.einsum("mkd,kdj->mkj", d, axes)  # coordinates along principal axes
    if semi.min() > 0:
        return np.sqrt(((proj / semi[None]) ** 2).sum(axis=2))
    with np.errstate(divide="ignore", invalid="ignore"):  # zero floor and margin
        q = (proj / semi[None]) ** 2
    q = np.where(np.abs(proj) == 0, 0.0, q)
    return np.sqrt(q.sum(axis=2))


class ShapeCache:
    """:func:`membership_shapes` of the last areas and parameters asked for.

    Assignment asks for the shapes of the same areas again and again; they are
    recomputed only when an area's centre, covariance or radius, or a
    parameter, changed. Parameters are validated (:func:`check_area_params`)
    whenever they differ from the last ones.

    Parameters
    ----------
    where : str
        Names the owner in error messages.
    """

    def __init__(self, where: str):
        self.where = where
        self._params: tuple | None = None
        self._key: tuple | None = None
        self._shapes: Shapes | None = None

    def get(self, areas: Sequence[LocationArea], *, metric: str, min_radius_m: float,
            assign_margin_m: float, n_sigma: float) -> Shapes:
        """:func:`membership_shapes` of ``areas`` (read-only arrays)."""
        params = (metric, min_radius_m, assign_margin_m, n_sigma)
        if params != self._params:
            check_area_params(self.where, metric=metric, min_radius_m=min_radius_m,
                              assign_margin_m=assign_margin_m, n_sigma=n_sigma)
            self._params = params
        key = (metric, float(min_radius_m), float(assign_margin_m), float(n_sigma),
               tuple((a.center.tobytes(), a.covariance.tobytes(), a.radius) for a in areas))
        if self._shapes is None or key != self._key:
            shapes = membership_shapes(areas, metric=metric, min_radius_m=min_radius_m,
                                       assign_margin_m=assign_margin_m, n_sigma=n_sigma)
            for a in shapes:
                a.setflags(write=False)
            self._key, self._shapes = key, shapes
        return self._shapes
