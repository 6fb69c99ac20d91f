"""Which support surface of a target scene is which of a source scene, by geometry alone.

No names and no semantics: a layout may be moved, turned about the vertical
by any angle and scaled as a whole, and the scene file gives no surface
orientation (a surface's extents are along the world's axes, whichever way
the layout was turned). So the matching uses what survives that
(``docs/transfer.md``):

**Unary** (one source surface ``i`` against one target surface ``a``,
without knowing the scale): the tilt of the normal against the vertical; the
extents as an unordered pair (sorted), whose two log ratios must agree (the
same aspect) and lie within the scale range; a bounded extent never matches
an unbounded one (factor :data:`SIZE_MISMATCH`).

**Pairwise** (source pair ``i, j`` against target pair ``a, b``): the ratio of
the centres' distances ``rho = |c_b - c_a| / |c_j - c_i|`` is the scale; it
must lie in the scale range and agree with the size ratios of both pairs; the
pair's horizontal and vertical separations must be the source's times
``rho`` (the elevation of one centre seen from the other survives turning
and scaling, and with it which surface is higher); the angle between the two
normals must agree, and so must "stands above" (one centre over the other's
extent, higher).

**Search.** Branch and bound over the assignments of source surfaces to
target surfaces or to nothing, maximising ``sum (unary - 1/2) + sum
(pairwise - 1/2)``: a pair that fits worse than even is better left out. The
bound adds to what is assigned the best that each remaining surface can
still gain against what is assigned, plus the best of every pair of
remaining ones. The ``max_candidates`` best assignments within ``SLACK`` of
the best are kept. The search
starts from the assignments of two-surface hypotheses (the source pairs
farthest apart, each with its most consistent target pairs: the transform of
the two correspondences, the other surfaces by fit), so that it prunes
against good solutions at once, and a large layout whose search runs out of
nodes (``max_search_nodes``) still has them.

**Transform and score.** For each candidate the similarity transform is
estimated by weighted least squares from the matched centres
(:func:`~knowledge.transfer.similarity.estimate_similarity`; weight: the
unary score times one plus the Location Areas the source surface carries,
so the transform is most exact where the knowledge is); with too little
horizontal spread the yaw is undetermined and taken as 0, with one pair the
scale comes from the size ratios. Under the transform every source surface
gets a **pair score** in [0, 1], the product of

* ``exp(-r^2 / 2 sigma^2)`` of its centre's residual ``r`` (``sigma`` =
  ``position_tolerance_m``);
* the extents' fit at the transform's scale (log ratios, ``size_tolerance``);
* the angle between the turned source normal and the target normal
  (``normal_tolerance_deg``);
* ``1 - area_weight + area_weight * share`` of its Location Areas that,
  carried through the transform, land within the target surface's extent
  (any orientation: the circle through its corners, plus ``area_margin_m``).

Surfaces are then reassigned greedily by pair score (pairs below
``min_pair_score`` are dropped) and the transform refitted until the
assignment is stable. The **match score** is the soft Dice coefficient
``2 sum(pair scores) / (n_source + n_target)``: 1 for every surface of both
layouts matched exactly, lowered by every unmatched surface on either side.

**Ties** (symmetric layouts) go to the smaller turn ``|yaw|``, then to a
positive yaw, then to the target centres in source order (coordinates, not
names or list order); :attr:`SurfaceMatch.runner_up` is the best score of
another assignment, so a caller can see an ambiguous match.
"""

from __future__ import annotations

import heapq
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.records.scene import Surface
from knowledge.transfer.params import TransferParams
from knowledge.transfer.similarity import SimilarityTransform, fit_similarity

logger = logging.getLogger(__name__)

#: Neutral level of the search's terms: a unary or pairwise fit below it costs.
THETA = 0.5
#: Factor of a bounded extent against an unbounded one.
SIZE_MISMATCH = 0.05
#: Factor of a pair whose "stands above" relation differs.
ABOVE_MISMATCH = 0.5
#: Separations below this are coincident centres, metres.
COINCIDENT_M = 1e-6
#: Refits of the transform after greedy reassignment, at most.
MAX_REFITS = 6
#: Scores within this are equal (ties).
TIE = 1e-9
#: The search keeps no assignment whose objective is more than this below the best one's:
#: the candidates are for the geometric verification, which needs the near-best only.
SLACK = 1.0


@dataclass(frozen=True)
class SurfacePair:
    """A source surface matched to a target surface.

    Attributes
    ----------
    source, target : str
        Surface names (only reported: the matching never reads them).
    score : float
        Pair score in [0, 1] (module docstring).
    residual_m : float
        Distance of the transformed source centre from the target centre, metres.
    """

    source: str
    target: str
    score: float
    residual_m: float = 0.0

    def to_json_dict(self) -> dict[str, Any]:
        """``{"source", "target", "score", "residual_m"}``."""
        return {"source": self.source, "target": self.target, "score": round(float(self.score), 6),
                "residual_m": round(float(self.residual_m), 6)}


@dataclass(frozen=True)
class SurfaceMatch:
    """The target's surfaces matched to the source's, the transform and the layout's score.

    Attributes
    ----------
    pairs : tuple of SurfacePair
        In source surface order.
    transform : SimilarityTransform or None
        Source world frame to target world frame; ``None`` without a pair.
    score : float
        Layout similarity in [0, 1] (module docstring).
    unmatched_source, unmatched_target : tuple of str
        Surfaces without a partner, in scene order.
    runner_up : float
        Best score of another assignment (0 without one): close to ``score``
        for a symmetric layout.
    """

    pairs: tuple[SurfacePair, ...]
    transform: SimilarityTransform | None
    score: float
    unmatched_source: tuple[str, ...]
    unmatched_target: tuple[str, ...]
    runner_up: float = 0.0

    def target_of(self, source: str) -> str | None:
        """The target surface matched to source surface ``source`` (``None``: unmatched)."""
        for p in self.pairs:
            if p.source == source:
                return p.target
        return None

    def to_json_dict(self) -> dict[str, Any]:
        """``{"score", "runner_up", "transform", "pairs", "unmatched_source", "unmatched_target"}``."""
        return {"score": round(float(self.score), 6), "runner_up": round(float(self.runner_up), 6),
                "transform": None if self.transform is None else self.transform.to_dict(),
                "pairs": [p.to_json_dict() for p in self.pairs],
                "unmatched_source": list(self.unmatched_source),
                "unmatched_target": list(self.unmatched_target)}


# ------------------------------------------------------------------ geometry
class _Layout:
    """Arrays of one scene's surfaces: centres, normals, sorted extents, tilts, radii."""

    def __init__(self, surfaces: Sequence[Surface]):
        for s in surfaces:
            if not isinstance(s, Surface):
                raise ConfigurationError(f"match_surfaces: expected Surface objects, got {s!r}")
        self.names = tuple(s.name for s in surfaces)
        n = len(surfaces)
        self.centers = np.array([s.center for s in surfaces], dtype=float).reshape(n, 3)
        self.normals = np.array([s.normal for s in surfaces], dtype=float).reshape(n, 3)
        self.sizes = np.sort(np.array([s.size for s in surfaces], dtype=float).reshape(n, 2), axis=1)
        self.tilts = np.arccos(np.clip(self.normals[:, 2], -1.0, 1.0))
        # the circle through the corners: contains the extent whichever way it is turned
        self.radii = 0.5 * np.hypot(self.sizes[:, 0], self.sizes[:, 1])
        d = self.centers[None, :, :] - self.centers[:, None, :]  # d[i, j] = c_j - c_i
        self.horizontal = np.hypot(d[..., 0], d[..., 1])
        self.vertical = d[..., 2]
        self.distance = np.linalg.norm(d, axis=-1)
        cos = np.clip(self.normals @ self.normals.T, -1.0, 1.0)
        self.normal_angles = np.arccos(cos)
        # above[i, j] = +1: i stands above j; -1: j above i; 0: neither
        over_j = (self.horizontal <= self.radii[None, :]) & (self.vertical < 0)
        over_i = (self.horizontal <= self.radii[:, None]) & (self.vertical > 0)
        self.above = over_j.astype(int) - over_i.astype(int)

    def __len__(self) -> int:
        return len(self.names)


def _size_logs(src: np.ndarray, tgt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Log ratios target / source of the sorted extents and the bounded/unbounded mismatches.

    Parameters
    ----------
    src : ndarray, shape (n, 2)
    tgt : ndarray, shape (m, 2)

    Returns
    -------
    logs : ndarray, shape (n, m, 2)
        ``log(tgt / src)`` where both are bounded, NaN elsewhere.
    mismatches : ndarray of int, shape (n, m)
        Extents bounded on one side and unbounded on the other.
    """
    fs, ft = np.isfinite(src)[:, None, :], np.isfinite(tgt)[None, :, :]
    both = fs & ft
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.where(both, np.log(np.where(both, tgt[None], 1.0) / np.where(both, src[:, None], 1.0)),
                        np.nan)
    return logs, (fs != ft).sum(axis=-1)


def _gauss(x: np.ndarray | float, sigma: np.ndarray | float) -> np.ndarray:
    """``exp(-x^2 / (2 sigma^2))``; NaN ``x`` gives 1 (no information)."""
    x = np.asarray(x, dtype=float)
    x = np.where(np.isnan(x), 0.0, x)
    with np.errstate(over="ignore", invalid="ignore"):
        return np.exp(-0.5 * (x / sigma) ** 2)


def _range_excess(log_scale: np.ndarray, params: TransferParams) -> np.ndarray:
    """How far a log scale lies outside the scale range (0 inside; NaN stays NaN)."""
    lo, hi = (math.log(v) for v in params.scale_range)
    return np.maximum(0.0, np.maximum(lo - log_scale, log_scale - hi))


def unary_scores(src: _Layout, tgt: _Layout, params: TransferParams) -> tuple[np.ndarray, np.ndarray]:
    """Scale-free compatibility of every source surface with every target surface.

    Returns
    -------
    scores : ndarray, shape (n, m)
        In [0, 1].
    log_scale : ndarray, shape (n, m)
        The scale the extents suggest (mean of the bounded log ratios; NaN when none).
    """
    sigma_n = math.radians(params.normal_tolerance_deg)
    tilt = _gauss(src.tilts[:, None] - tgt.tilts[None, :], sigma_n)
    logs, mismatch = _size_logs(src.sizes, tgt.sizes)
    known = np.isfinite(logs)
    n_known = known.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        log_scale = np.where(n_known > 0, np.where(known, logs, 0.0).sum(axis=-1) / n_known, np.nan)
    aspect = _gauss(logs[..., 0] - logs[..., 1], math.sqrt(2) * params.size_tolerance)
    bounds = _gauss(_range_excess(log_scale, params), params.size_tolerance)
    return tilt * aspect * bounds * SIZE_MISMATCH ** mismatch, log_scale


def pairwise_scores(src: _Layout, tgt: _Layout, log_scale: np.ndarray,
                    params: TransferParams) -> np.ndarray:
    """Consistency of matching source pair ``(i, j)`` to target pair ``(a, b)``.

    Returns
    -------
    ndarray, shape (n, n, m, m)
        ``P[i, j, a, b]`` in [0, 1]; 0 where ``i == j`` or ``a == b``.
    """
    n, m = len(src), len(tgt)
    sig = params.position_tolerance_m
    ds = src.distance[:, :, None, None]
    dt = tgt.distance[None, None, :, :]
    apart = ds > COINCIDENT_M
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(apart, dt / np.where(apart, ds, 1.0), np.nan)
        lr = np.log(rho)
    # the separations must be the source's times rho (elevation and which is higher)
    hs, zs = src.horizontal[:, :, None, None], src.vertical[:, :, None, None]
    ht, zt = tgt.horizontal[None, None], tgt.vertical[None, None]
    r = np.where(apart, rho, 0.0)
    e = np.hypot(ht - r * hs, zt - r * zs)
    shape = _gauss(e, 2.0 * sig)
    # noise of the distance ratio of short pairs
    sigma_r = np.sqrt(params.size_tolerance ** 2 + (2.0 * sig / np.maximum(ds, sig)) ** 2)
    bounds = _gauss(_range_excess(lr, params), sigma_r)
    lia = log_scale[:, None, :, None]
    ljb = log_scale[None, :, None, :]
    cons = _gauss(lr - lia, sigma_r) * _gauss(lr - ljb, sigma_r)
    sizes = _gauss(lia - ljb, math.sqrt(2) * params.size_tolerance)
    sigma_n = math.radians(params.normal_tolerance_deg)
    normals = _gauss(src.normal_angles[:, :, None, None] - tgt.normal_angles[None, None], sigma_n)
    above = np.where(src.above[:, :, None, None] == tgt.above[None, None], 1.0, ABOVE_MISMATCH)
    P = shape * bounds * cons * sizes * normals * above
    P[np.arange(n), np.arange(n)] = 0.0
    P[:, :, np.arange(m), np.arange(m)] = 0.0
    return P


# -------------------------------------------------------------------- search
def assignment_value(U: np.ndarray, P: np.ndarray, assignment: Sequence[int]) -> float:
    """The search's objective of one assignment (``assignment[i]``: target of source ``i`` or -1)."""
    matched = [(i, a) for i, a in enumerate(assignment) if a >= 0]
    v = sum(float(U[i, a]) - THETA for i, a in matched)
    for x, (i, a) in enumerate(matched):
        for j, b in matched[x + 1:]:
            v += float(P[i, j, a, b]) - THETA
    return v


def search_assignments(U: np.ndarray, P: np.ndarray, *, max_candidates: int = 16,
                       max_nodes: int = 50_000,
                       initial: Sequence[Sequence[int]] = ()) -> list[tuple[float, tuple[int, ...]]]:
    """The best assignments of source surfaces to target surfaces (branch and bound).

    Parameters
    ----------
    U : ndarray, shape (n, m)
        Unary scores in [0, 1].
    P : ndarray, shape (n, n, m, m)
        Pairwise scores in [0, 1], symmetric under ``(i, a) <-> (j, b)``.
    max_candidates : int
        Assignments kept.
    max_nodes : int
        Search nodes expanded at most (then the best found so far).
    initial : sequence of assignments, optional
        Assignments known beforehand (e.g. from hypotheses): they start the
        list of the best, so the search prunes against them from the start.

    Returns
    -------
    list of (float, tuple of int)
        ``(objective, assignment)``, best first, at most ``max_candidates``;
        ``assignment[i]`` is the target index of source ``i`` or -1.
        Objective ``sum_i (U - THETA) + sum_{i<j} (P - THETA)`` over the
        matched ones. Branches that cannot come within :data:`SLACK` of the
        best are pruned (some of the list may be below that, found before it).
    """
    n, m = U.shape
    if n == 0 or m == 0:
        return [(0.0, (-1,) * n)]
    gu = U - THETA
    gp = P - THETA
    invalid = np.zeros((m, m), dtype=bool)
    invalid[np.arange(m), np.arange(m)] = True
    gp_valid = np.where(invalid[None, None], -np.inf, gp)
    pair_best = np.maximum(gp_valid.reshape(n, n, -1).max(axis=-1), 0.0)  # (n, n)
    np.fill_diagonal(pair_best, 0.0)
    order = sorted(range(n), key=lambda i: (-float(U[i].max()), i))
    # the best the pairs among the sources from each depth on can add
    ordered = pair_best[np.ix_(order, order)]
    rest_pairs = [float(np.triu(ordered[d:, d:], 1).sum()) for d in range(n)] + [0.0]
    heap: list[tuple[float, tuple[int, ...]]] = []  # min-heap of the best
    held: set[tuple[int, ...]] = set()
    nodes = 0
    exhausted = False

    def offer(value: float, assignment: list[int]) -> None:
        item = (value, tuple(-a for a in assignment))  # ties: lower target indices first
        if item[1] in held:
            return
        held.add(item[1])
        if len(heap) < max_candidates:
            heapq.heappush(heap, item)
        elif item > heap[0]:
            heapq.heapreplace(heap, item)

    def worst() -> float:
        """Below this a branch cannot enter the list: the K-th best, or SLACK below the best."""
        kth = heap[0][0] if len(heap) >= max_candidates else -math.inf
        return max(kth, max(heap)[0] - SLACK) if heap else -math.inf

    def visit(depth: int, value: float, gains: np.ndarray, assignment: list[int],
              used: np.ndarray) -> None:
        nonlocal nodes, exhausted
        nodes += 1
        if depth == n:
            offer(value, assignment)
            return
        if nodes > max_nodes:
            exhausted = True
            offer(value, assignment)
            return
        rest = order[depth:]
        free_gain = np.where(used[None, :], -np.inf, gains[rest])
        bound = value + float(np.maximum(free_gain.max(axis=1), 0.0).sum()) + rest_pairs[depth]
        if bound <= worst() + TIE:
            return
        i = order[depth]
        row = np.where(used, -np.inf, gains[i])
        for a in sorted(np.flatnonzero(np.isfinite(row)), key=lambda a: (-row[a], a)):
            new_gains = gains + gp[i, :, a, :]
            used[a] = True
            assignment[i] = int(a)
            visit(depth + 1, value + float(row[a]), new_gains, assignment, used)
            used[a] = False
            assignment[i] = -1
        visit(depth + 1, value, gains, assignment, used)

    for assignment in dict.fromkeys(tuple(int(a) for a in x) for x in initial):
        offer(assignment_value(U, P, assignment), list(assignment))
    visit(0, 0.0, gu.copy(), [-1] * n, np.zeros(m, dtype=bool))
    if exhausted:
        logger.warning("surface matching: search stopped after %d nodes (max_search_nodes); "
                       "using the best assignments found", max_nodes)
    out = sorted(heap, reverse=True)
    return [(v, tuple(-a for a in key)) for v, key in out]


# ------------------------------------------------------- supporting surfaces
def supporting_surfaces(surfaces: Sequence[Surface], points: np.ndarray,
                        max_distance_m: float = 0.10, margin_m: float = 0.05) -> np.ndarray:
    """The surface each point rests on: nearest plane within ``max_distance_m`` that it lies over.

    A point lies over a surface when it projects inside the extent plus
    ``margin_m`` (the scene file's axes), or, for none of them, inside the
    circle through the extent's corners plus ``margin_m`` (the extent turned
    any way).

    Parameters
    ----------
    surfaces : sequence of Surface
    points : ndarray, shape (k, 3)
        Metres, the surfaces' world frame.
    max_distance_m, margin_m : float

    Returns
    -------
    ndarray of int, shape (k,)
        Index into ``surfaces``, -1 for a point on none.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    k = len(p)
    if not surfaces or k == 0:
        return np.full(k, -1, dtype=int)
    dist = np.stack([np.abs(s.signed_distance(p)) for s in surfaces], axis=1)  # (k, n)
    inside = np.stack([s.contains_projection(p, margin=margin_m) for s in surfaces], axis=1)
    radii = np.array([0.5 * math.hypot(*s.size) for s in surfaces])
    loose = np.stack([np.linalg.norm((p - s.center) - np.outer((p - s.center) @ s.normal, s.normal),
                                     axis=1) for s in surfaces], axis=1) <= radii + margin_m
    near = dist <= max_distance_m
    ok = near & inside
    ok = np.where(ok.any(axis=1, keepdims=True), ok, near & loose)
    cost = np.where(ok, dist, np.inf)
    best = np.argmin(cost, axis=1)
    return np.where(np.isfinite(cost[np.arange(k), best]), best, -1)


# --------------------------------------------------------------- the fit
@dataclass
class _Fit:
    pairs: tuple[tuple[int, int], ...]
    transform: SimilarityTransform | None
    scores: np.ndarray  # (n, m) pair scores under the transform
    residuals: np.ndarray  # (n, m) metres
    score: float


class _Matcher:
    """The state of one matching: both layouts, the areas, the unary and pairwise scores."""

    def __init__(self, source: Sequence[Surface], target: Sequence[Surface], params: TransferParams,
                 areas: np.ndarray | None, area_weights: np.ndarray | None):
        self.params = params
        self.src, self.tgt = _Layout(source), _Layout(target)
        n = len(self.src)
        if areas is None:
            areas = np.zeros((0, 3))
        self.areas = np.asarray(areas, dtype=float).reshape(-1, 3)
        if area_weights is None:
            area_weights = np.ones(len(self.areas))
        self.area_weights = np.asarray(area_weights, dtype=float).reshape(-1)
        if self.area_weights.shape != (len(self.areas),) or (self.area_weights < 0).any():
            raise ConfigurationError(f"match_surfaces: area_weights must be {len(self.areas)} numbers >= 0")
        self.area_surface = supporting_surfaces(source, self.areas, params.support_distance_m,
                                                params.area_margin_m)
        self.areas_on = np.bincount(self.area_surface[self.area_surface >= 0], minlength=n)[:n]
        self.U, self.log_scale = unary_scores(self.src, self.tgt, params)
        self.P = pairwise_scores(self.src, self.tgt, self.log_scale, params)
        self._scored: dict[tuple[tuple[int, int], ...], tuple[SimilarityTransform | None, np.ndarray,
                                                              np.ndarray]] = {}

    # ..................................................... transform of pairs
    def _ratio_scale(self, pairs: Sequence[tuple[int, int]]) -> float:
        """The scale from ratios: median of the pairs' distance ratios and size ratios."""
        logs = [float(self.log_scale[i, a]) for i, a in pairs if np.isfinite(self.log_scale[i, a])]
        for x, (i, a) in enumerate(pairs):
            for j, b in pairs[x + 1:]:
                ds, dt = self.src.distance[i, j], self.tgt.distance[a, b]
                if ds > 2 * self.params.position_tolerance_m and dt > COINCIDENT_M:
                    logs.append(math.log(dt / ds))
        s = math.exp(float(np.median(logs))) if logs else 1.0
        lo, hi = self.params.scale_range
        return min(max(s, lo), hi)

    def transform(self, pairs: Sequence[tuple[int, int]]) -> SimilarityTransform | None:
        """Weighted least-squares transform of the matched centres (module docstring)."""
        if not pairs:
            return None
        i_s = np.array([i for i, _ in pairs])
        i_t = np.array([a for _, a in pairs])
        x, y = self.src.centers[i_s], self.tgt.centers[i_t]
        w = (self.U[i_s, i_t] + 0.05) * (1.0 + self.areas_on[i_s])
        wn = w / w.sum()
        xc = x - wn @ x
        spread_xy = math.sqrt(float(wn @ (xc[:, :2] ** 2).sum(axis=1)))
        spread = math.sqrt(float(wn @ (xc ** 2).sum(axis=1)))
        lo, hi = self.params.scale_range
        if len(pairs) < 2 or spread < self.params.position_tolerance_m:
            return fit_similarity(x, y, w, yaw_rad=0.0, scale=self._ratio_scale(pairs))
        yaw = None if spread_xy >= self.params.position_tolerance_m else 0.0
        t = fit_similarity(x, y, w, yaw_rad=yaw)
        if not lo <= t.scale <= hi:
            t = fit_similarity(x, y, w, yaw_rad=t.yaw_rad, scale=min(max(t.scale, lo), hi))
        return t

    def pair_scores(self, t: SimilarityTransform) -> tuple[np.ndarray, np.ndarray]:
        """Every source surface's pair score against every target surface under ``t``.

        Returns
        -------
        scores : ndarray, shape (n, m)
        residuals : ndarray, shape (n, m)
            Metres, target frame.
        """
        p = self.params
        q = t.apply(self.src.centers)
        res = np.linalg.norm(q[:, None, :] - self.tgt.centers[None, :, :], axis=-1)
        f_pos = _gauss(res, p.position_tolerance_m)
        logs, mismatch = _size_logs(self.src.sizes * t.scale, self.tgt.sizes)
        f_size = np.prod(_gauss(logs, p.size_tolerance), axis=-1) * SIZE_MISMATCH ** mismatch
        cos = np.clip(t.turn(self.src.normals) @ self.tgt.normals.T, -1.0, 1.0)
        f_normal = _gauss(np.arccos(cos), math.radians(p.normal_tolerance_deg))
        scores = f_pos * f_size * f_normal
        on = self.area_surface >= 0
        if on.any() and p.area_weight > 0:
            qa = t.apply(self.areas[on])
            off = qa[:, None, :2] - self.tgt.centers[None, :, :2]
            outside = np.maximum(0.0, np.hypot(off[..., 0], off[..., 1])
                                 - (self.tgt.radii[None, :] + p.area_margin_m))
            land = _gauss(np.nan_to_num(outside, nan=0.0), p.position_tolerance_m)  # (k, m)
            w = self.area_weights[on]
            idx = self.area_surface[on]
            total = np.bincount(idx, weights=w, minlength=len(self.src))
            share = np.stack([np.bincount(idx, weights=w * land[:, a], minlength=len(self.src))
                              for a in range(len(self.tgt))], axis=1)
            frac = np.where(total[:, None] > 0, share / np.where(total[:, None] > 0, total[:, None], 1),
                            1.0)
            scores = scores * (1.0 - p.area_weight + p.area_weight * frac)
        return scores, res

    def hypotheses(self, max_source_pairs: int = 8, per_pair: int = 3) -> list[tuple[int, ...]]:
        """Assignments from two-surface hypotheses: a source pair, a consistent target pair, the rest by fit.

        The ``max_source_pairs`` source pairs farthest apart (the best lever
        on the turn), each with its ``per_pair`` most consistent target pairs
        (pairwise score times both unary scores): the transform of the two
        correspondences, then the greedy assignment under it.
        """
        n, m = len(self.src), len(self.tgt)
        if n < 2 or m < 2:
            return []
        iu, ju = np.triu_indices(n, 1)
        far = np.argsort(-self.src.distance[iu, ju], kind="stable")[:max_source_pairs]
        out = []
        for k in far:
            i, j = int(iu[k]), int(ju[k])
            fit = self.P[i, j] * self.U[i][:, None] * self.U[j][None, :]
            for flat in np.argsort(-fit, axis=None, kind="stable")[:per_pair]:
                a, b = divmod(int(flat), m)
                if fit[a, b] <= 0:
                    break
                t, scores, _ = self.scored(tuple(sorted(((i, a), (j, b)))))
                if t is None:
                    continue
                assignment = [-1] * n
                for x, y in self.greedy(scores):
                    assignment[x] = y
                out.append(tuple(assignment))
        return out

    def greedy(self, scores: np.ndarray) -> tuple[tuple[int, int], ...]:
        """Pairs by decreasing score (each surface once), those of at least ``min_pair_score``."""
        n, m = scores.shape
        flat = sorted((-float(scores[i, a]), i, a) for i in range(n) for a in range(m))
        used_s, used_t, out = set(), set(), []
        for neg, i, a in flat:
            if -neg < self.params.min_pair_score:
                break
            if i in used_s or a in used_t:
                continue
            used_s.add(i)
            used_t.add(a)
            out.append((i, a))
        return tuple(sorted(out))

    def scored(self, pairs: tuple[tuple[int, int], ...]) -> tuple[SimilarityTransform | None,
                                                                   np.ndarray, np.ndarray]:
        """The transform of ``pairs`` and the pair scores and residuals under it (memoised)."""
        hit = self._scored.get(pairs)
        if hit is None:
            t = self.transform(pairs)
            n, m = len(self.src), len(self.tgt)
            scores, res = self.pair_scores(t) if t is not None else (np.zeros((n, m)), np.zeros((n, m)))
            hit = self._scored[pairs] = (t, scores, res)
        return hit

    def fit(self, pairs: tuple[tuple[int, int], ...]) -> _Fit:
        """Transform from ``pairs``, then reassign greedily and refit until stable."""
        n, m = len(self.src), len(self.tgt)
        seen = set()
        t, scores, res = self.scored(pairs)
        for _ in range(MAX_REFITS):
            if t is None:
                break
            new = self.greedy(scores)
            if new == pairs or new in seen or not new:
                break
            seen.add(pairs)
            pairs = new
            t, scores, res = self.scored(pairs)
        if t is None or not pairs:
            return _Fit((), None, np.zeros((n, m)), np.zeros((n, m)), 0.0)
        pairs = tuple((i, a) for i, a in pairs if scores[i, a] >= self.params.min_pair_score)
        total = float(sum(scores[i, a] for i, a in pairs))
        return _Fit(pairs, t if pairs else None, scores, res, 2.0 * total / (n + m))

    def tie_key(self, f: _Fit) -> tuple:
        """Larger is better: score, then the smaller turn, a positive turn, the target centres."""
        yaw = 0.0 if f.transform is None else f.transform.yaw_rad
        centres = tuple(round(float(v), 6) for _, a in f.pairs for v in self.tgt.centers[a])
        return (round(f.score / TIE), -round(abs(yaw), 9), yaw > 0, tuple(-c for c in centres))


def match_surfaces(source: Sequence[Surface], target: Sequence[Surface],
                   params: TransferParams | None = None, *, source_areas: np.ndarray | None = None,
                   area_weights: np.ndarray | None = None) -> SurfaceMatch:
    """Match the target's support surfaces to the source's by geometry alone.

    Parameters
    ----------
    source, target : sequence of Surface
        Each in its scene's world frame (z up), metres.
    params : TransferParams, optional
        Tolerances, scale range, search limits (default: :class:`TransferParams`).
    source_areas : ndarray, shape (k, 3), optional
        Centres of the source's Location Areas, metres, source frame: a pair
        scores lower when the areas of its source surface, carried through the
        transform, do not land on its target surface; the transform is
        weighted towards the surfaces that carry areas.
    area_weights : ndarray, shape (k,), optional
        Weight of each area (e.g. its point count; default 1).

    Returns
    -------
    SurfaceMatch
        Score 0, no pair and no transform when either side has no surface.
    """
    params = params or TransferParams()
    m = _Matcher(source, target, params, source_areas, area_weights)
    ns, nt = len(m.src), len(m.tgt)
    if ns == 0 or nt == 0:
        return SurfaceMatch((), None, 0.0, m.src.names, m.tgt.names)
    candidates = search_assignments(m.U, m.P, max_candidates=params.max_candidates,
                                    max_nodes=params.max_search_nodes, initial=m.hypotheses())
    fits: dict[tuple[tuple[int, int], ...], _Fit] = {}
    for _, assignment in candidates:
        pairs = tuple((i, a) for i, a in enumerate(assignment) if a >= 0)
        f = m.fit(pairs)
        if f.pairs not in fits or m.tie_key(f) > m.tie_key(fits[f.pairs]):
            fits[f.pairs] = f
    ranked = sorted(fits.values(), key=m.tie_key, reverse=True)
    best = ranked[0]
    runner_up = ranked[1].score if len(ranked) > 1 else 0.0
    matched_s = {i for i, _ in best.pairs}
    matched_t = {a for _, a in best.pairs}
    pairs = tuple(SurfacePair(m.src.names[i], m.tgt.names[a], float(best.scores[i, a]),
                              float(best.residuals[i, a])) for i, a in best.pairs)
    match = SurfaceMatch(pairs, best.transform, float(min(max(best.score, 0.0), 1.0)),
                         tuple(nm for i, nm in enumerate(m.src.names) if i not in matched_s),
                         tuple(nm for a, nm in enumerate(m.tgt.names) if a not in matched_t),
                         float(runner_up))
    logger.debug("surface matching: score %.3f (runner-up %.3f), %d pairs, %d candidates",
                 match.score, runner_up, len(pairs), len(candidates))
    return match
