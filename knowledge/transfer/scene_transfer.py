"""Seed a new scene's knowledge from a similar scene's (issue 10, section 1).

:func:`transfer_knowledge` matches the target scene's support surfaces to the
source's (:func:`~knowledge.transfer.surface_matching.match_surfaces`), refuses
a layout that matches poorly (:class:`~knowledge.errors.TransferRefusedError`),
and builds the target's :class:`~knowledge.maps.scene_knowledge.SceneKnowledge`
(not stored; the caller writes it):

* **Location Areas.** Every source area lying on a matched surface (or on
  none: a place in mid-air goes with the layout) is carried through the
  similarity transform: centre, recent points (its split window) and
  covariance turned and scaled (``radius * s``, ``covariance * s^2``), then
  moved along the target surface's normal so it stands as high above it as
  the source area stood above its own, scaled (an area on a table lands on
  the target table's plane). Its point count is discounted like the evidence
  (``max(1, round(count * discount))``), so the target's own points soon
  move it. Areas are renumbered ``LA1``, ``LA2``, ... in source
  id order; areas on an unmatched surface stay behind.
* **Objects.** Each object of the target scene is matched to source objects:
  by name where the source has an object of that name (and the classes do not
  differ); else, when its scene spec names a grasp, the source's objects of
  its Atlas class with that grasp (their most used grasp, else the one
  their scene names), pooled; else (no grasp named, or no source object of the
  class has it) all the source's objects of that class, pooled. Several
  target objects of a class (and grasp) share that evidence. A target scene
  that lists no objects gets every source object by its own name.
* **Edges and Object Containers.** The matched source evidence comes over with
  the areas renamed and its counts multiplied by ``discount =
  evidence_discount * match score``, lowered for an object whose evidence
  would exceed ``max_pseudo_actions`` (:mod:`knowledge.transfer.evidence`:
  whole pseudo-counts, ranks kept). Each target object gets its own copy of
  the edges (key ``object|grasp``). A target object whose spec names a grasp
  gets them under that grasp: the source edges of one (start, end) are pooled
  into one edge (counts and their parts summed) before the discount, and its
  container's grasp counts likewise; one without gets the source's grasps. The containers record
  ``provenance="transferred"`` and ``transferred_actions``; they take the
  Atlas's registration prior of their class when ``atlas`` is given, else the
  source container's prior. Target objects with nothing to transfer are
  registered as usual (Atlas prior, ``provenance="atlas"``, when given).
* **Acceleration classes** are object-centric, not tied to the layout: the
  source's class boundaries come along (the transferred tables are in them).

The map's ``actions`` counter stays 0 (the target has observed nothing);
edge counts are pseudo-counts, so unlike a learned map their sum is not the
number of actions. Hypotheses and the aliases of retired areas do not come
along.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from knowledge.errors import TransferRefusedError
from knowledge.maps.handling_prior import HandlingPrior
from knowledge.maps.object_container import ObjectContainer
from knowledge.maps.scene_knowledge import SceneKnowledge, online_area_params
from knowledge.records.scene import Scene
from knowledge.transfer.evidence import (
    discounted_container,
    discounted_edges,
    edge_record,
    pool_containers,
    pool_edges,
    ranked_round_groups,
    round_half_up,
)
from knowledge.transfer.params import TransferParams
from knowledge.transfer.similarity import SimilarityTransform
from knowledge.transfer.surface_matching import SurfaceMatch, match_surfaces, supporting_surfaces

if TYPE_CHECKING:
    from knowledge.pipeline.presets import Preset

logger = logging.getLogger(__name__)

#: ``(class_name, grasp) -> HandlingPrior or None`` (e.g. ``Atlas.registration_prior``).
PriorLookup = Callable[[str | None, str | None], HandlingPrior | None]


@dataclass
class TransferResult:
    """A target scene's knowledge seeded from a source scene, and what came along.

    Attributes
    ----------
    match : SurfaceMatch
    knowledge : SceneKnowledge
        The target's seeded knowledge (not yet stored).
    areas : list of dict
        Per transferred area: ``source_area`` (source id), ``area`` (target
        id), ``center`` ([x, y, z], m, target frame), ``radius`` (m),
        ``surface`` (target surface name, ``None`` for a place on no surface),
        ``source_surface``, ``count`` (its discounted point count) and
        ``points`` (the source area's point count).
    edges_transferred : int
        Edges of the target's map (one per target object and source edge or pooled edge).
    areas_left_behind : list of str
        Source area ids not transferred (on an unmatched surface).
    edges_left_behind : int
        Source edges that no target edge came from (an end left behind, or
        an object no target object matched).
    objects : dict of str to str
        Target object -> where its evidence came from: the source object's
        name (the same name, or the only source object of its class and
        grasp, or of its class), ``"class:<name>/<grasp>"`` when pooled over
        several source objects of that class with the target object's grasp,
        or ``"class:<name>"`` when pooled over all (several) of that class.
    discount : float
        ``evidence_discount * match score``.
    """

    match: SurfaceMatch
    knowledge: SceneKnowledge
    areas: list[dict[str, Any]] = field(default_factory=list)
    edges_transferred: int = 0
    areas_left_behind: list[str] = field(default_factory=list)
    edges_left_behind: int = 0
    objects: dict[str, str] = field(default_factory=dict)
    discount: float = 0.0

    def to_json_dict(self) -> dict[str, Any]:
        """JSON-safe summary: ``match``, ``discount``, ``areas``, the counts, ``objects``."""
        return {"match": self.match.to_json_dict(), "discount": round(float(self.discount), 6),
                "areas": [dict(a) for a in self.areas],
                "edges_transferred": int(self.edges_transferred),
                "areas_left_behind": list(self.areas_left_behind),
                "edges_left_behind": int(self.edges_left_behind),
                "objects": dict(self.objects)}


def _prior_lookup(atlas: Any) -> PriorLookup | None:
    """``atlas.registration_prior`` of an Atlas, a lookup itself, or ``None``."""
    if atlas is None:
        return None
    lookup = getattr(atlas, "registration_prior", None)
    if lookup is not None:
        return lookup
    if callable(atlas):
        return atlas
    raise TypeError(f"transfer_knowledge: atlas must be an Atlas or a prior lookup, got {atlas!r}")


def _moved_areas(source: SceneKnowledge, source_scene: Scene, target_scene: Scene,
                 match: SurfaceMatch, t: SimilarityTransform, discount: float,
                 params: TransferParams, preset: Preset) -> tuple[dict[str, Any], list[dict[str, Any]],
                                                                   dict[str, str], list[str]]:
    """The target's Location Areas record, the per-area report, source id -> target id, left behind."""
    record = source.areas.to_dict()
    areas = record["areas"]
    centres = np.array([a["center"] for a in areas], dtype=float).reshape(-1, 3)
    on = supporting_surfaces(source_scene.surfaces, centres, params.support_distance_m,
                             params.area_margin_m)
    targets_by_name = {s.name: s for s in reversed(target_scene.surfaces)}
    counts = [max(1, round_half_up(int(a["count"]) * discount)) for a in areas]
    R, s = t.rotation, t.scale
    out, report, ids, behind = [], [], {}, []
    n_points = 0
    for a, k, count in zip(areas, on, counts, strict=True):
        src_surface = source_scene.surfaces[k] if k >= 0 else None
        tgt_surface = None
        if src_surface is not None:
            name = match.target_of(src_surface.name)
            if name is None:
                behind.append(a["id"])
                continue
            tgt_surface = targets_by_name[name]
        centre = t.apply(np.asarray(a["center"], dtype=float))
        shift = np.zeros(3)
        if tgt_surface is not None:  # stand as high above the target surface as above the source's
            height = s * float(src_surface.signed_distance(np.asarray(a["center"])[None, :])[0])
            shift = (height - float(tgt_surface.signed_distance(centre[None, :])[0])) * tgt_surface.normal
        centre = centre + shift
        old = int(a["count"])
        window = t.apply(np.asarray(a["recent_points"], dtype=float).reshape(-1, 3)) + shift
        window = window[-count:]
        cov = s * s * (R @ np.asarray(a["covariance"], dtype=float) @ R.T)
        new_id = f"LA{len(out) + 1}"
        ids[a["id"]] = new_id
        out.append({"id": new_id, "center": centre.tolist(), "radius": s * float(a["radius"]),
                    "covariance": cov.tolist(), "count": int(count), "first_index": n_points,
                    "merged_from": [], "scatter": (cov * count).tolist(),
                    "recent_points": window.tolist(), "since_check": 0})
        n_points += int(count)
        report.append({"source_area": a["id"], "area": new_id,
                       "center": [round(float(v), 6) for v in centre],
                       "radius": round(s * float(a["radius"]), 6),
                       "surface": None if tgt_surface is None else tgt_surface.name,
                       "source_surface": None if src_surface is None else src_surface.name,
                       "count": int(count), "points": old})
    state = {"params": {**record["params"], **online_area_params(preset)},
             "next_index": len(out), "n_points": n_points, "areas": out}
    return state, report, ids, behind


def _source_grasp(source: SceneKnowledge, source_scene: Scene, name: str) -> str | None:
    """The grasp of source object ``name``: its most used one, else the one its scene names.

    What the actions say comes first: a stored scene's object grasp is written
    when the object is registered, from its prior when it has no action yet
    (a GRASP taxonomy name such as ``medium_wrap``, not the scene file's
    ``handle``).
    """
    c = source.containers[name]
    if c.grasps:
        return min(c.grasps, key=lambda g: (-c.grasps[g], g))
    spec = source_scene.objects.get(name)
    return None if spec is None else spec.grasp


def _object_sources(source: SceneKnowledge, source_scene: Scene,
                    target_scene: Scene) -> dict[str, tuple[list[str], str]]:
    """Target object -> (source objects its evidence comes from, what to report).

    By name where the names are equal (and the classes do not differ); else,
    for a target object whose spec names a grasp, the source objects of its
    class with that grasp (``class:<name>/<grasp>`` when several); else all
    the source objects of its class (``class:<name>`` when several).
    """
    by_class: dict[str, list[str]] = {}
    for name, c in source.containers.items():
        if c.class_name is not None:
            by_class.setdefault(c.class_name, []).append(name)
    out: dict[str, tuple[list[str], str]] = {}
    if not target_scene.objects:
        return {name: ([name], name) for name in source.containers}
    for name, spec in target_scene.objects.items():
        same = source.containers.get(name)
        if same is not None and (spec.class_name is None or same.class_name in (None, spec.class_name)):
            out[name] = ([name], name)
            continue
        members = sorted(by_class.get(spec.class_name or "", []))
        label = f"class:{spec.class_name}"
        if spec.grasp is not None:
            gripped = [m for m in members if _source_grasp(source, source_scene, m) == spec.grasp]
            if gripped:
                members, label = gripped, f"class:{spec.class_name}/{spec.grasp}"
        if len(members) == 1:
            out[name] = (members, members[0])
        elif members:
            out[name] = (members, label)
    return out


def _seed_evidence(source: SceneKnowledge, members: list[str], src_edges: dict[str, list],
                   ids: dict[str, str],
                   area_of: Callable[[str | None], str | None], discount: float,
                   prior: HandlingPrior | None, class_name: str | None, params: TransferParams,
                   used_edges: set[tuple[str, str, str]],
                   grasp: str | None = None) -> tuple[dict[str, Any], list[tuple[Any, dict]]]:
    """The discounted container record and edge templates of source objects ``members``.

    Each edge template comes with its ``(source, target, grasp)`` in the
    target's areas (:func:`~knowledge.transfer.evidence.discounted_edges`).
    With ``grasp`` (the target object's own), the edges of each ``(start,
    end)`` are pooled over the source's grasps into one edge under ``grasp``,
    and so are the container's grasp counts, before the discount; without
    it, the source's grasps are kept.

    The discount is lowered for evidence above ``params.max_pseudo_actions``;
    the source edges used are added to ``used_edges``.
    """
    pooled = pool_containers([source.containers[m] for m in members], members[0], area_of)
    if grasp is not None and pooled.grasps:
        pooled.grasps = Counter({grasp: sum(pooled.grasps.values())})
    d = min(discount, params.max_pseudo_actions / pooled.n_actions) if pooled.n_actions else discount
    record = discounted_container(pooled, d, prior=prior, class_name=class_name).to_dict()
    groups: dict[tuple[str, str, str | None], list[dict[str, Any]]] = {}
    for u, v, k, data in (e for m in members for e in src_edges.get(m, ())):
        s2, t2 = ids.get(u), ids.get(v)
        if s2 is None or t2 is None:
            continue
        used_edges.add((u, v, k))
        groups.setdefault((s2, t2, data.get("grasp") if grasp is None else grasp), []).append(data)
    keys = sorted(groups, key=lambda g: (g[0], g[1], str(g[2])))
    pooled_edges = [pool_edges(groups[g]) for g in keys]
    counts = ranked_round_groups([int(e["count"]) for e in pooled_edges], [g[0] for g in keys], d)
    kept = [k for k, c2 in enumerate(counts) if c2 > 0]
    templates = discounted_edges([pooled_edges[k] for k in kept], [counts[k] for k in kept])
    return record, [(keys[k], t) for k, t in zip(kept, templates, strict=True)]


def transfer_knowledge(source: SceneKnowledge, source_scene: Scene, target_scene: Scene,
                       preset: Preset, params: TransferParams | None = None, *,
                       atlas: Any = None) -> TransferResult:
    """Seed ``target_scene``'s knowledge from ``source`` (module docstring).

    Parameters
    ----------
    source : SceneKnowledge
        The source scene's knowledge (not changed).
    source_scene, target_scene : Scene
        Their scene descriptions (surfaces, objects), each in its world frame.
    preset : Preset
        The target's preset (Location Area and acceleration parameters).
    params : TransferParams, optional
        Default: ``preset.transfer``.
    atlas : Atlas or callable, optional
        Registration priors (``Atlas.registration_prior`` or a
        ``(class_name, grasp) -> HandlingPrior`` lookup) of the target's objects.

    Returns
    -------
    TransferResult

    Raises
    ------
    TransferRefusedError
        The layouts' match score is below ``params.min_match_score`` (nothing built).
    """
    params = params or getattr(preset, "transfer", None) or TransferParams()
    priors = _prior_lookup(atlas)
    src_areas = source.areas.areas_
    centres = np.array([a.center for a in src_areas], dtype=float).reshape(-1, 3)
    weights = np.array([a.count for a in src_areas], dtype=float)
    match = match_surfaces(source_scene.surfaces, target_scene.surfaces, params,
                           source_areas=centres, area_weights=weights)
    if match.transform is None or match.score < params.min_match_score:
        raise TransferRefusedError(
            f"scene {target_scene.name!r} is not similar enough to scene {source.scene!r} to transfer: "
            f"layout match score {match.score:.3f} is below the threshold {params.min_match_score:.3f}",
            score=match.score, threshold=params.min_match_score)
    discount = params.discount(match.score)
    areas_state, report, ids, behind = _moved_areas(source, source_scene, target_scene, match,
                                                    match.transform, discount, params, preset)

    def area_of(area: str | None) -> str | None:
        return ids.get(source.current_area(area)) if area is not None else None

    # objects and their evidence
    sources = _object_sources(source, source_scene, target_scene)
    containers: list[dict[str, Any]] = []
    edges: list[dict[str, Any]] = []
    used_edges: set[tuple[str, str, str]] = set()
    reported: dict[str, str] = {}
    src_edges: dict[str, list[tuple[str, str, str, dict[str, Any]]]] = {}  # by object
    for e in source.graph.edges(keys=True, data=True):
        src_edges.setdefault(e[3]["object"], []).append(e)
    seeded: dict[tuple[tuple[str, ...], Any], tuple[dict[str, Any], list[tuple[Any, dict]]]] = {}
    for name in list(target_scene.objects) or list(source.containers):
        spec = target_scene.objects.get(name)
        class_name = spec.class_name if spec is not None else source.containers[name].class_name
        grasp = spec.grasp if spec is not None else None
        prior = priors(class_name, grasp) if priors is not None else None
        if name not in sources:
            c = ObjectContainer(name, class_name, prior.state if prior else "default",
                                n_acceleration_classes=preset.acceleration.n_classes)
            if prior is not None:
                c.set_prior(prior)
            containers.append(c.to_dict())
            continue
        members, label = sources[name]
        reported[name] = label
        key = (tuple(members), prior, grasp)
        if key not in seeded:  # objects of one class (and grasp) share the pooled, discounted evidence
            seeded[key] = _seed_evidence(source, members, src_edges, ids, area_of, discount, prior,
                                         class_name, params, used_edges, grasp)
        record, object_edges = seeded[key]
        containers.append({**record, "object": name})
        edges.extend(edge_record(e, source=s2, target=t2, object=name, grasp=g)
                     for (s2, t2, g), e in object_edges)
    knowledge = SceneKnowledge.from_state(
        target_scene.name, preset, areas_state=areas_state,
        acceleration_state=source.acceleration.to_dict(),
        containers=containers, edges=edges, n_actions=0)
    result = TransferResult(match=match, knowledge=knowledge, areas=report,
                            edges_transferred=len(edges), areas_left_behind=behind,
                            edges_left_behind=source.graph.number_of_edges() - len(used_edges), objects=reported,
                            discount=discount)
    logger.info("transfer %s -> %s: score %.3f, %d areas (%d left behind), %d edges (%d source edges "
                "left behind), %d objects", source.scene, target_scene.name, match.score,
                len(report), len(behind), len(edges), result.edges_left_behind, len(reported))
    return result

