"""Transfer to a similar scene (issue 10, section 1): matching, transform, discounted evidence."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from atlas import default_atlas
from knowledge.errors import ConfigurationError, KnowledgeError, TransferRefusedError
from knowledge.maps.functionality_map import PROPERTIES
from knowledge.maps.object_container import ObjectContainer
from knowledge.maps.scene_knowledge import SceneKnowledge
from knowledge.pipeline.learning import register_object
from knowledge.pipeline.presets import PRESETS, get_preset
from knowledge.records.action import ActionRecord
from knowledge.records.scene import ObjectSpec, Scene, Surface
from knowledge.surprise.predictive import judge_action
from knowledge.transfer.evidence import apportion, apportion_rows, ranked_round, ranked_round_groups
from knowledge.transfer.params import TransferParams
from knowledge.transfer.scene_transfer import transfer_knowledge
from knowledge.transfer.similarity import SimilarityTransform, estimate_similarity
from knowledge.transfer.surface_matching import match_surfaces, search_assignments

UP = np.array([0.0, 0.0, 1.0])
PARAMS = TransferParams()

#: A kitchen: a table with a shelf board above its right end, a counter, a high
#: wall shelf, and the floor (unbounded).
SURFACES = (
    Surface("table", [0.0, 0.0, 0.75], UP, [1.8, 0.9]),
    Surface("shelf", [0.6, 0.25, 0.90], UP, [0.4, 0.3]),
    Surface("counter", [2.2, -1.0, 0.92], UP, [1.2, 0.6]),
    Surface("wall-shelf", [-1.2, 1.6, 1.45], UP, [0.8, 0.25]),
    Surface("floor", [0.5, 0.0, 0.0], UP, [np.inf, np.inf]),
)
#: Where objects stand (on the table, the shelf, the counter, the wall shelf), metres.
PLACES = np.array([(-0.6, 0.1, 0.75), (0.0, -0.25, 0.75), (0.6, 0.25, 0.90), (2.4, -1.0, 0.92),
                   (1.9, -1.1, 0.92), (-1.3, 1.6, 1.45)])
#: Each object's round of places (indices into PLACES).
ROUNDS = {"cup-1": [0, 2, 1, 3, 0, 2, 1, 0], "cup-2": [1, 4, 1, 5, 1], "plate-1": [4, 1, 4, 0, 4]}
CLASSES = {"cup-1": ("cup", "handle"), "cup-2": ("cup", "handle"), "plate-1": ("plate", None)}


def _scene(name="kitchen", surfaces=SURFACES, objects=None) -> Scene:
    objects = CLASSES if objects is None else objects
    return Scene(name, surfaces=tuple(surfaces),
                 objects={o: ObjectSpec(c, g) for o, (c, g) in objects.items()})


def _action(obj: str, t: float, a: np.ndarray, b: np.ndarray, rng: np.random.Generator, **kw) -> ActionRecord:
    jitter = lambda: rng.normal(0.0, 0.008, 3) * [1, 1, 0]  # noqa: E731
    cls, grasp = CLASSES.get(obj, (None, None))
    fields = dict(object=obj, class_name=None, t_start=t, t_end=t + 3.0, mode="lift",
                  path="constrained", rotation=False, max_acceleration=float(rng.uniform(1.0, 3.0)),
                  pickup_speed=float(rng.uniform(0.1, 0.3)),
                  start_position=tuple(map(float, a + jitter())),
                  end_position=tuple(map(float, b + jitter())), grasp=grasp)
    fields.update(kw)
    return ActionRecord(**fields)


def _plate_pushed(obj: str, a: int, b: int, r: int, i: int) -> str:
    """The plate is pushed from the counter to the table; everything else lifted."""
    return "push" if obj == "plate-1" and a == 4 and b == 1 else "lift"


def _source(seed: int = 0, repeats: int = 4, *, objects=None, rounds=None,
            mode: Callable[[str, int, int, int, int], str] = _plate_pushed) -> tuple[SceneKnowledge, Scene]:
    """A kitchen's knowledge learned from a few rounds of every object.

    ``mode(object, start place, end place, repeat, step)`` is each action's mode.
    """
    objects = CLASSES if objects is None else objects
    rounds = ROUNDS if rounds is None else rounds
    rng = np.random.default_rng(seed)
    scene = _scene(objects=objects)
    k = SceneKnowledge(scene.name, get_preset("default"))
    atlas = default_atlas()
    for name, spec in scene.objects.items():
        register_object(k, name, spec.class_name, spec.grasp, atlas.registration_prior)
    t = 0.0
    for r in range(repeats):
        for obj, seq in rounds.items():
            for i, (a, b) in enumerate(zip(seq[:-1], seq[1:], strict=True)):
                t += 5.0
                k.learn(_action(obj, t, PLACES[a], PLACES[b], rng, grasp=objects[obj][1],
                                mode=mode(obj, a, b, r, i)))
    return k, scene


def _moved(surfaces, t: SimilarityTransform, rng: np.random.Generator, noise_m: float = 0.01,
           prefix: str = "t-") -> list[Surface]:
    """The surfaces through ``t`` with noise, extents scaled (not turned, as a scene file), shuffled."""
    out = [Surface(prefix + s.name, t.apply(s.center) + rng.normal(0.0, noise_m, 3), t.turn(s.normal),
                   np.where(np.isfinite(s.size), s.size * t.scale * np.exp(rng.normal(0, 0.02, 2)), s.size))
           for s in surfaces]
    return [out[i] for i in rng.permutation(len(out))]


def _dissimilar(rng: np.random.Generator) -> list[Surface]:
    """Boards of random sizes at heights none of the kitchen's surfaces has (relative heights too)."""
    out = []
    while len(out) < int(rng.integers(3, 6)):
        z = float(rng.uniform(0.3, 1.8))
        centre = np.array([*rng.uniform(-2.5, 2.5, 2), z])
        out.append(Surface(f"board-{len(out)}", centre, UP, rng.uniform(0.3, 1.5, 2)))
    return out


# --------------------------------------------------------------- estimator
def _reference_fit(x, y, w):
    """Direct weighted least squares over (log scale, yaw, t) with scipy."""
    def residuals(p):
        s, yaw, t = math.exp(p[0]), p[1], p[2:]
        pred = s * Rotation.from_euler("z", yaw).apply(x) + t
        return ((pred - y) * np.sqrt(w)[:, None]).ravel()

    best = None
    for yaw0 in np.linspace(-np.pi, np.pi, 8, endpoint=False):
        r = least_squares(residuals, np.r_[0.0, yaw0, y.mean(axis=0) - x.mean(axis=0)], xtol=1e-14,
                          ftol=1e-14, gtol=1e-14)
        if best is None or r.cost < best.cost:
            best = r
    return best


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_estimator_is_the_least_squares_fit(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    x = rng.uniform(-2, 2, (n, 3))
    true = SimilarityTransform(float(rng.uniform(0.7, 1.3)), float(rng.uniform(-np.pi, np.pi)),
                               rng.uniform(-3, 3, 3))
    y = true.apply(x) + rng.normal(0, 0.05, (n, 3))
    w = rng.uniform(0.2, 3.0, n)
    got = estimate_similarity(x, y, w)
    ref = _reference_fit(x, y, w)
    assert got.scale == pytest.approx(math.exp(ref.x[0]), rel=1e-6)
    assert abs(math.remainder(got.yaw_rad - ref.x[1], 2 * math.pi)) < 1e-6
    np.testing.assert_allclose(got.translation_m, ref.x[2:], atol=1e-6)
    cost = 0.5 * float((w * ((got.apply(x) - y) ** 2).sum(axis=1)).sum())
    assert cost == pytest.approx(ref.cost, rel=1e-8, abs=1e-12)


def test_transform_round_trips_and_inverts():
    t = SimilarityTransform(1.25, 3.0, np.array([0.5, -1.0, 0.2]))
    p = np.random.default_rng(5).uniform(-1, 1, (6, 3))
    np.testing.assert_allclose(t.inverse().apply(t.apply(p)), p, atol=1e-12)
    np.testing.assert_allclose(t.apply(p[0]), t.apply(p)[0])
    back = SimilarityTransform.from_dict(t.to_dict())
    np.testing.assert_allclose(back.apply(p), t.apply(p), atol=1e-12)
    np.testing.assert_allclose(estimate_similarity(p, t.apply(p)).apply(p), t.apply(p), atol=1e-9)
    with pytest.raises(ConfigurationError):
        estimate_similarity(p[:1], p[:1])
    with pytest.raises(ConfigurationError):
        SimilarityTransform(-1.0, 0.0, np.zeros(3))


# ----------------------------------------------------------------- matching
@pytest.mark.parametrize("yaw_deg,scale", [(0.0, 1.0), (30.0, 0.7), (95.0, 1.3), (170.0, 0.85),
                                           (-135.0, 1.15), (-60.0, 0.75)])
def test_moved_turned_scaled_layout_matches(yaw_deg, scale):
    rng = np.random.default_rng([7, int(yaw_deg) % 360, int(100 * scale)])
    true = SimilarityTransform(scale, math.radians(yaw_deg), rng.uniform(-3, 3, 3) * [1, 1, 0.05])
    target = _moved(SURFACES, true, rng)
    match = match_surfaces(SURFACES, target)
    assert {(p.source, p.target) for p in match.pairs} == {(s.name, "t-" + s.name) for s in SURFACES}
    assert match.score >= PARAMS.min_match_score + 0.2
    t = match.transform
    assert t.scale == pytest.approx(scale, rel=0.03)
    assert abs(math.degrees(math.remainder(t.yaw_rad - true.yaw_rad, 2 * math.pi))) < 3.0
    # the whole layout lands where the true transform puts it (within the noise)
    probe = np.array([[x, y, 0.8] for x in (-1.5, 0.0, 1.5) for y in (-1.0, 1.0)])
    assert np.abs(t.apply(probe) - true.apply(probe)).max() < 0.08


@pytest.mark.parametrize("seed", range(6))
def test_dissimilar_layout_scores_below_the_threshold(seed):
    rng = np.random.default_rng([11, seed])
    match = match_surfaces(SURFACES, _dissimilar(rng))
    assert match.score < PARAMS.min_match_score - 0.1


def test_a_layout_with_other_heights_is_refused():
    k, scene = _source()
    rng = np.random.default_rng(3)
    # the same plan, every surface at another height
    raised = [Surface(s.name, s.center + [0, 0, dz], s.normal, s.size)
              for s, dz in zip(SURFACES, (0.3, -0.4, 0.5, -0.6, 0.9), strict=True)]
    for target in (_dissimilar(rng), raised):
        other = _scene("elsewhere", target, {"mug": ("cup", "handle")})
        with pytest.raises(TransferRefusedError) as info:
            transfer_knowledge(k, scene, other, k.preset)
        err = info.value
        assert isinstance(err, ValueError) and isinstance(err, KnowledgeError)
        assert err.score < err.threshold == PARAMS.min_match_score
        assert f"{err.score:.3f}" in str(err) and f"{err.threshold:.3f}" in str(err)


def test_symmetric_layout_is_matched_deterministically():
    twins = [Surface("left", [-1.0, 0.0, 0.75], UP, [1.0, 0.6]),
             Surface("right", [1.0, 0.0, 0.75], UP, [1.0, 0.6])]
    half_turn = SimilarityTransform(1.0, math.pi, np.zeros(3))  # maps left onto right and back
    target = [Surface("A", half_turn.apply(twins[0].center), UP, [1.0, 0.6]),
              Surface("B", half_turn.apply(twins[1].center), UP, [1.0, 0.6])]
    results = [match_surfaces(twins, target), match_surfaces(twins, target),
               match_surfaces(twins, target[::-1])]
    pairs = [{(p.source, p.target) for p in r.pairs} for r in results]
    assert pairs[0] == pairs[1] == pairs[2]
    # both assignments fit exactly: the tie goes to the smaller turn (left stays left)
    assert results[0].runner_up == pytest.approx(results[0].score, abs=1e-6)
    assert abs(results[0].transform.yaw_rad) < 1e-6
    assert pairs[0] == {("left", "B"), ("right", "A")}


def test_a_large_repetitive_layout_matches_without_exhausting_the_search(caplog):
    rng = np.random.default_rng(16)
    sizes = ([1.2, 0.6], [0.8, 0.8], [1.8, 0.9], [0.4, 0.3])
    source = [Surface(f"s{i}", [*rng.uniform(-4, 4, 2), rng.choice([0.45, 0.75, 0.9, 1.2])], UP,
                      sizes[int(rng.integers(4))]) for i in range(16)]
    true = SimilarityTransform(1.1, 2.2, np.array([1.0, 1.0, 0.0]))
    target = _moved(source, true, rng)
    with caplog.at_level("WARNING", logger="knowledge.transfer.surface_matching"):
        match = match_surfaces(source, target)
    assert not caplog.records
    assert {(p.source, p.target) for p in match.pairs} == {(s.name, "t-" + s.name) for s in source}
    assert abs(math.remainder(match.transform.yaw_rad - true.yaw_rad, 2 * math.pi)) < 0.02


def test_search_finds_the_best_assignment_by_enumeration():
    rng = np.random.default_rng(4)
    n, m = 4, 5
    U = rng.uniform(0, 1, (n, m))
    P = rng.uniform(0, 1, (n, n, m, m))
    P = 0.5 * (P + P.transpose(1, 0, 3, 2))
    P[np.arange(n), np.arange(n)] = 0
    P[:, :, np.arange(m), np.arange(m)] = 0
    best = search_assignments(U, P, max_candidates=3)[0]

    def value(assign):
        v = sum(U[i, a] - 0.5 for i, a in enumerate(assign) if a >= 0)
        return v + sum(P[i, j, assign[i], assign[j]] - 0.5 for i in range(n) for j in range(i + 1, n)
                       if assign[i] >= 0 and assign[j] >= 0)

    import itertools
    options = [a for a in itertools.product(range(-1, m), repeat=n)
               if len({x for x in a if x >= 0}) == sum(x >= 0 for x in a)]
    top = max(options, key=value)
    assert best[0] == pytest.approx(value(top))
    assert best[1] == top


def test_the_benchmark_kitchen_matches_its_moved_copies_and_not_other_kitchens():
    from integration.demonstrations import continuous_log_scene
    from integration.demonstrations.layouts import dissimilar_scene, draw_layout_change, moved_scene

    kitchen = continuous_log_scene(4)
    names = [s.name for s in kitchen.surfaces]
    for seed in range(5):
        change = draw_layout_change(seed, max_yaw_deg=180.0, scale_range=(0.7, 1.3))
        moved = moved_scene(kitchen, change, name="kitchen-2")
        match = match_surfaces(kitchen.surfaces, moved.surfaces[::-1])
        assert [(p.source, p.target) for p in match.pairs] == [(n, n) for n in names]
        assert match.score >= PARAMS.min_match_score
        assert match.transform.scale == pytest.approx(change.scale, rel=0.01)
        assert abs(math.remainder(match.transform.yaw_rad - change.yaw_rad, 2 * math.pi)) < 0.01
        other = dissimilar_scene(kitchen, name="elsewhere", seed=seed)
        assert match_surfaces(kitchen.surfaces, other.surfaces).score < PARAMS.min_match_score


# ------------------------------------------------------------------ transfer
def _target(seed: int, yaw_deg: float, scale: float, *, drop: tuple[str, ...] = (),
            objects=None) -> tuple[Scene, SimilarityTransform]:
    rng = np.random.default_rng([21, seed])
    true = SimilarityTransform(scale, math.radians(yaw_deg), np.array([1.5, -2.0, 0.05]))
    kept = [s for s in SURFACES if s.name not in drop]
    objects = {"mug": ("cup", "handle"), "dish": ("plate", None)} if objects is None else objects
    return _scene("kitchen-2", _moved(kept, true, rng, noise_m=0.005), objects), true


@pytest.mark.parametrize("yaw_deg,scale", [(40.0, 0.8), (120.0, 1.25), (-170.0, 1.0)])
def test_areas_land_on_their_target_surfaces(yaw_deg, scale):
    k, scene = _source()
    target, true = _target(1, yaw_deg, scale)
    result = transfer_knowledge(k, scene, target, k.preset)
    assert len(result.areas) == len(k.areas.areas_) and not result.areas_left_behind
    by_name = {s.name: s for s in target.surfaces}
    inverse = true.inverse()
    for a in result.areas:
        src = k.areas.area(a["source_area"])
        assert a["surface"] == "t-" + a["source_surface"]
        surface = by_name[a["surface"]]
        centre = np.asarray(a["center"])
        assert abs(float(surface.signed_distance(centre[None])[0])) < 1e-6  # on the target's plane
        assert np.linalg.norm(centre - true.apply(src.center)) < 0.05
        # inside the true extent of the turned surface (the source's, seen back in the source frame)
        source_surface = next(s for s in SURFACES if s.name == a["source_surface"])
        assert source_surface.contains_projection(inverse.apply(centre)[None], margin=0.03)[0]
        assert a["radius"] == pytest.approx(src.radius * result.match.transform.scale, abs=1e-6)
        live = result.knowledge.areas.area(a["area"])
        np.testing.assert_allclose(live.center, centre, atol=1e-6)


def test_unmatched_surfaces_leave_their_areas_and_edges_behind():
    k, scene = _source()
    target, _ = _target(2, 75.0, 1.1, drop=("counter",))
    result = transfer_knowledge(k, scene, target, k.preset)
    assert "counter" in result.match.unmatched_source
    counter = next(s for s in SURFACES if s.name == "counter")
    on_counter = {a.id for a in k.areas.areas_
                  if abs(counter.signed_distance(a.center[None])[0]) < 0.05
                  and counter.contains_projection(a.center[None], margin=0.05)[0]}
    assert on_counter and set(result.areas_left_behind) == on_counter
    touching = sum(1 for u, v in k.graph.edges() if u in on_counter or v in on_counter)
    assert result.edges_left_behind >= touching > 0
    assert {a["source_area"] for a in result.areas}.isdisjoint(on_counter)
    for _, _, d in result.knowledge.graph.edges(data=True):
        assert d["source"] in result.knowledge.graph and d["target"] in result.knowledge.graph


def test_edges_come_along_discounted_by_the_match():
    k, scene = _source(repeats=6)
    target, _ = _target(3, 60.0, 0.9, objects={"cup-1": ("cup", "handle"), "dish": ("plate", None)})
    params = TransferParams(evidence_discount=0.5, max_pseudo_actions=1000)
    result = transfer_knowledge(k, scene, target, k.preset, params)
    d = 0.5 * result.match.score
    assert result.discount == pytest.approx(d)
    assert result.objects == {"cup-1": "cup-1", "dish": "plate-1"}
    ids = {a["source_area"]: a["area"] for a in result.areas}
    G = result.knowledge.graph
    for u, v, data in k.graph.edges(data=True):
        name = {"cup-1": "cup-1", "plate-1": "dish"}.get(data["object"])
        if name is None:
            continue
        new = G.edges[ids[u], ids[v], f"{name}|{data['grasp']}"]
        c = data["count"]
        assert 1 <= new["count"] <= c
        assert new["count"] >= round(c * d) and (new["count"] <= math.floor(c * d + 0.5) + 2)
        for prop in PROPERTIES:
            assert sum(new[prop].values()) == new["count"]
        assert new["pickup_speed"]["n"] == new["count"]
        assert new["pickup_speed"]["mean"] == pytest.approx(data["pickup_speed"]["mean"])
    # the order of the targets from each start is kept
    for s in {u for u, _ in G.edges()}:
        for obj in ("cup-1", "dish"):
            old = {v: d["count"] for _, v, d in k.graph.out_edges(
                next(a for a, b in ids.items() if b == s), data=True)
                if d["object"] == {"dish": "plate-1"}.get(obj, obj)}
            new = {v: d["count"] for _, v, d in G.out_edges(s, data=True) if d["object"] == obj}
            for a1, c1 in old.items():
                for a2, c2 in old.items():
                    if c1 > c2:
                        assert new[ids[a1]] > new[ids[a2]]
    # a smaller discount brings less
    low = transfer_knowledge(k, scene, target, k.preset, TransferParams(evidence_discount=0.1))
    assert sum(c for _, _, c in low.knowledge.graph.edges(data="count")) \
        < sum(c for _, _, c in G.edges(data="count"))


def test_containers_start_from_discounted_source_evidence():
    k, scene = _source(repeats=6)
    target, _ = _target(4, -30.0, 1.2, objects={"mug": ("cup", "handle"), "jug": ("cup", "handle"),
                                                 "dish": ("plate", None), "bowl-9": ("bowl", None)})
    result = transfer_knowledge(k, scene, target, k.preset, TransferParams(max_pseudo_actions=12),
                                atlas=default_atlas())
    # two source cups of the target cups' grasp: both target cups share their pooled evidence
    assert result.objects == {"mug": "class:cup/handle", "jug": "class:cup/handle", "dish": "plate-1"}
    c = result.knowledge.containers
    pooled = k.containers["cup-1"].n_actions + k.containers["cup-2"].n_actions
    for name in ("mug", "jug"):
        assert c[name].provenance == "transferred"
        assert 1 <= c[name].transferred_actions == c[name].n_actions <= 12 < pooled
        assert c[name].acceleration_sketch.count == c[name].n_actions
        assert c[name].max_acceleration == pytest.approx(max(k.containers["cup-1"].max_acceleration,
                                                             k.containers["cup-2"].max_acceleration))
        assert c[name].prior is not None and c[name].prior.class_name == "cup"
        assert ObjectContainer.from_dict(c[name].to_dict()).to_dict() == c[name].to_dict()
    assert c["mug"].connections == c["jug"].connections
    assert c["bowl-9"].provenance == "atlas" and c["bowl-9"].n_actions == 0
    assert "bowl-9" not in result.objects


def test_a_target_without_objects_gets_the_source_objects_by_name():
    k, scene = _source()
    target, _ = _target(6, 200.0, 1.05, objects={})
    result = transfer_knowledge(k, scene, target, k.preset)
    assert result.objects == {name: name for name in k.containers}
    assert set(result.knowledge.containers) == set(k.containers)


def test_transferred_knowledge_survives_its_own_state():
    k, scene = _source()
    target, true = _target(7, -100.0, 0.9)
    kk = transfer_knowledge(k, scene, target, k.preset).knowledge
    again = SceneKnowledge.from_state(
        kk.scene, kk.preset, areas_state=kk.areas.to_dict(), acceleration_state=kk.acceleration.to_dict(),
        containers=[c.to_dict() for c in kk.containers.values()],
        edges=[dict(d) for _, _, d in kk.graph.edges(data=True)], n_actions=kk.n_actions)
    rng = np.random.default_rng(2)
    action = _action("mug", 10.0, true.apply(PLACES[1]), true.apply(PLACES[3]), rng, grasp="handle")
    a, b = (judge_action(action, x.container("mug"), x.areas, x.current_area, x.preset.surprise)
            for x in (kk, again))
    assert a.scores["unexpected_target"].expected == b.scores["unexpected_target"].expected
    assert {n: c.to_dict() for n, c in again.containers.items()} == \
        {n: c.to_dict() for n, c in kk.containers.items()}


def test_learning_after_transfer_starts_from_the_transferred_map():
    k, scene = _source(repeats=5)
    target, true = _target(5, 135.0, 0.8)
    result = transfer_knowledge(k, scene, target, k.preset, atlas=default_atlas())
    kk = result.knowledge
    rng = np.random.default_rng(8)
    mug = kk.container("mug")
    before = mug.n_actions
    # the first action of the target: cup's usual trip from place 0 to the shelf (place 2)
    first = _action("mug", 1000.0, true.apply(PLACES[0]), true.apply(PLACES[2]), rng, grasp="handle")
    judged = judge_action(first, mug, kk.areas, kk.current_area, kk.preset.surprise)
    expected = judged.scores["unexpected_target"].expected
    best = max((a for a in expected if a not in ("new", "other")), key=expected.get)
    assert judged.end_area == best
    # the source predicted the same area, carried over
    src_end = k.areas.assign(PLACES[2])
    assert {a["source_area"]: a["area"] for a in result.areas}[src_end] == best
    areas_before = {a.id for a in kk.areas.areas_}
    key = (judged.start_area, best, "mug|handle")
    transferred = kk.graph.edges[key]["count"]
    t = 1000.0
    seq = ROUNDS["cup-1"]
    for a, b in zip(seq[:-1], seq[1:], strict=True):
        t += 5.0
        update = kk.learn(_action("mug", t, true.apply(PLACES[a]), true.apply(PLACES[b]), rng,
                                  grasp="handle"))
        assert not [e for e in update.surprises if e.kind in ("unknown_area", "unexpected_target")]
    assert {a.id for a in kk.areas.areas_} == areas_before  # known places, no new area
    assert kk.container("mug").n_actions == before + len(seq) - 1
    assert kk.n_actions == len(seq) - 1
    trips = sum(1 for a, b in zip(seq[:-1], seq[1:], strict=True) if (a, b) == (0, 2))
    assert kk.graph.edges[key]["count"] == transferred + trips


#: Two cups of one class handled with two grasps, on different rounds (pushes among them).
GRASPED = {"cup-h": ("cup", "handle"), "cup-s": ("cup", "side"), "plate-1": ("plate", None)}
GRASPED_ROUNDS = {"cup-h": ROUNDS["cup-1"], "cup-s": ROUNDS["cup-2"], "plate-1": ROUNDS["plate-1"]}


def _grasped_source(repeats: int = 6) -> tuple[SceneKnowledge, Scene]:
    """A kitchen whose two cups were handled by their handle and by their side."""
    return _source(31, repeats, objects=GRASPED, rounds=GRASPED_ROUNDS,
                   mode=lambda obj, a, b, r, i: "push" if (r + i) % 3 == 0 else "lift")


def _source_edges(k: SceneKnowledge, objects: tuple[str, ...], ids: dict[str, str]) -> dict:
    """(target start, target end) -> the source edges of ``objects`` there."""
    out: dict[tuple[str, str], list[dict]] = {}
    for u, v, d in k.graph.edges(data=True):
        if d["object"] in objects:
            out.setdefault((ids[u], ids[v]), []).append(d)
    return out


def _discounted_actions(n: int, container: ObjectContainer, discount: float) -> int:
    """A transferred container's actions: ``round(n * discount)``, at least its connections' sum."""
    connections = sum(c["count"] for c in container.connections.values())
    return min(n, max(1, math.floor(n * discount + 0.5), connections))


def _assert_pooled_under(result, k, target_object: str, grasp: str, members: tuple[str, ...]) -> None:
    """``target_object``'s edges: one per connection of ``members``, under ``grasp``, counts exact."""
    ids = {a["source_area"]: a["area"] for a in result.areas}
    src = _source_edges(k, members, ids)
    G = result.knowledge.graph
    got = {(u, v): d for u, v, d in G.edges(data=True) if d["object"] == target_object}
    assert {d["grasp"] for d in got.values()} == {grasp}
    assert len(got) == sum(1 for _, _, d in G.edges(data=True) if d["object"] == target_object)
    assert set(got) == set(src)  # one edge per (start, end): no duplicate per source grasp
    keys = sorted(src)
    pooled = [sum(int(d["count"]) for d in src[key]) for key in keys]
    expected = ranked_round_groups(pooled, [key[0] for key in keys], result.discount)
    c = result.knowledge.containers[target_object]
    for key, n, n2 in zip(keys, pooled, expected, strict=True):
        e = got[key]
        assert e["count"] == n2 <= n
        for prop, values in PROPERTIES.items():
            parts = [sum(int(d[prop][v]) for d in src[key]) for v in values]
            assert sum(parts) == n  # the source's parts, summed before the discount
            assert [e[prop][v] for v in values] == apportion(parts, n2)
            assert sum(e[prop].values()) == e["count"]
        assert c.connections[f"{key[0]}>{key[1]}"]["count"] == e["count"]  # container and map agree
    assert dict(c.grasps) == {grasp: c.n_actions}


def test_cups_of_two_grasps_each_get_their_grasps_evidence_under_their_own_grasp():
    k, scene = _grasped_source()
    target, _ = _target(9, 50.0, 1.1, objects={"mug-h": ("cup", "handle"), "mug-s": ("cup", "side"),
                                                "mug-x": ("cup", None), "dish": ("plate", None)})
    result = transfer_knowledge(k, scene, target, k.preset, TransferParams(max_pseudo_actions=1000))
    assert result.objects == {"mug-h": "cup-h", "mug-s": "cup-s", "mug-x": "class:cup", "dish": "plate-1"}
    _assert_pooled_under(result, k, "mug-h", "handle", ("cup-h",))
    _assert_pooled_under(result, k, "mug-s", "side", ("cup-s",))
    c = result.knowledge.containers
    for name, member in (("mug-h", "cup-h"), ("mug-s", "cup-s")):  # the same-grasp cup's evidence only
        assert c[name].n_actions == _discounted_actions(k.containers[member].n_actions, c[name],
                                                        result.discount)
        assert c[name].max_acceleration == pytest.approx(k.containers[member].max_acceleration)
    assert c["mug-h"].connections != c["mug-s"].connections  # the rounds differ
    # without a grasp in its spec: as before, both cups pooled, one edge per source grasp
    G = result.knowledge.graph
    x = {(u, v, d["grasp"]) for u, v, d in G.edges(data=True) if d["object"] == "mug-x"}
    assert {g for *_, g in x} == {"handle", "side"}
    ids = {a["source_area"]: a["area"] for a in result.areas}
    assert x == {(ids[u], ids[v], d["grasp"]) for u, v, d in k.graph.edges(data=True)
                 if d["object"] in ("cup-h", "cup-s")}
    # the plate (no grasp named anywhere) keeps the source's grasp key
    assert {d["grasp"] for _, _, d in G.edges(data=True) if d["object"] == "dish"} == {None}


def test_a_grasp_no_source_object_has_falls_back_to_the_class_pooled_under_it():
    k, scene = _grasped_source()
    target, _ = _target(10, -20.0, 0.9, objects={"mug": ("cup", "rim"), "jug": ("cup", "rim")})
    result = transfer_knowledge(k, scene, target, k.preset, TransferParams(max_pseudo_actions=1000))
    assert result.objects == {"mug": "class:cup", "jug": "class:cup"}
    for name in ("mug", "jug"):
        _assert_pooled_under(result, k, name, "rim", ("cup-h", "cup-s"))
    c = result.knowledge.containers
    pooled = k.containers["cup-h"].n_actions + k.containers["cup-s"].n_actions
    assert c["mug"].n_actions == _discounted_actions(pooled, c["mug"], result.discount)
    # the pooled edges' counts add up: at least the discounted total, never the source's
    G = result.knowledge.graph
    total = sum(d["count"] for _, _, d in G.edges(data=True) if d["object"] == "mug")
    source_total = sum(d["count"] for _, _, d in k.graph.edges(data=True) if d["object"] in ("cup-h", "cup-s"))
    assert math.floor(source_total * result.discount + 0.5) <= total < source_total


def test_a_named_object_keeps_its_evidence_under_the_targets_grasp():
    k, scene = _grasped_source()
    target, _ = _target(11, 10.0, 1.0, objects={"cup-h": ("cup", "rim")})
    result = transfer_knowledge(k, scene, target, k.preset, TransferParams(max_pseudo_actions=1000))
    assert result.objects == {"cup-h": "cup-h"}  # by name first
    _assert_pooled_under(result, k, "cup-h", "rim", ("cup-h",))


# ---------------------------------------------------------------- arithmetic
@pytest.mark.parametrize("seed", range(5))
def test_apportion_adds_up_in_proportion(seed):
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 20, int(rng.integers(1, 7))).astype(float)
    total = int(rng.integers(0, 30))
    out = apportion(counts, total)
    if counts.sum() > 0:
        assert sum(out) == total
        assert np.all(np.abs(np.array(out) - counts * total / counts.sum()) < 1.0)
    assert all(o == 0 for o, c in zip(out, counts, strict=True) if c == 0)


def test_a_minority_part_below_one_unit_can_vanish():
    # three lifts and one push at discount 0.5 (docs/transfer.md, the discount): the push is gone
    assert apportion([3, 1], 2) == [2, 0]
    assert apportion([1.7, 1.7, 0.6], 4) == [2, 2, 0]
    assert apportion([6, 2], 4) == [3, 1]


def test_apportion_rows_is_apportion_of_each_row():
    rng = np.random.default_rng(12)
    counts = rng.integers(0, 9, (200, 3)).astype(float)
    counts[counts.sum(axis=1) == 0, 0] = 1.0
    counts[:20, 1] = counts[:20, 0]  # ties of count and remainder
    totals = rng.integers(0, 12, 200)
    rows = apportion_rows(counts, totals)
    for c, t, r in zip(counts, totals, rows, strict=True):
        assert list(r) == apportion(c, int(t))


def test_ranked_round_keeps_the_order():
    values = [0, 1, 2, 3, 3, 10, 40]
    out = ranked_round(values, 0.3)
    assert out[0] == 0 and all(o >= 1 for o in out[1:])
    for i, vi in enumerate(values):
        for j, vj in enumerate(values):
            if vi > vj:
                assert out[i] > out[j]
            if vi == vj:
                assert out[i] == out[j]
    assert all(o <= v for o, v in zip(out, values, strict=True))
    assert out[-1] == round(40 * 0.3)


# -------------------------------------------------------------- coordination
def test_every_preset_has_transfer_parameters():
    for preset in PRESETS.values():
        assert isinstance(preset.transfer, TransferParams)
    with pytest.raises(ConfigurationError):
        TransferParams(min_match_score=1.5)
    with pytest.raises(ConfigurationError):
        TransferParams(evidence_discount=0.0)


def test_container_provenance_defaults_and_round_trip():
    atlas = default_atlas()
    plain = ObjectContainer("cup")
    assert plain.provenance == "observed" and plain.to_dict()["provenance"] == "observed"
    seeded = ObjectContainer("cup").set_prior(atlas.registration_prior("cup", "handle"))
    assert seeded.provenance == "atlas"
    old = seeded.to_dict()
    del old["provenance"], old["transferred_actions"]  # a record written before provenance
    assert ObjectContainer.from_dict(old).provenance == "atlas"
    bad = dict(seeded.to_dict(), provenance="rumour")
    with pytest.raises(ConfigurationError):
        ObjectContainer.from_dict(bad)


def test_transferred_containers_keep_which_actions_could_be_pushed_and_the_peaks_per_path():
    """The surprise predictor reads ``level`` and the per-path peak moments: a transfer keeps them."""
    k, scene = _source(repeats=6)
    target, _ = _target(4, -30.0, 1.2, objects={"cup-1": ("cup", "handle")})
    result = transfer_knowledge(k, scene, target, k.preset, atlas=default_atlas())
    src, out = k.containers["cup-1"], result.knowledge.containers["cup-1"]
    src_level = sum(c["level"] for c in src.connection_counts().values())
    assert 0 < src_level < src.n_actions  # some of the cup's trips went up to the shelf
    conns = out.connection_counts()
    assert all(c["push"] <= c["level"] <= c["count"] for c in conns.values())
    level = sum(c["level"] for c in conns.values())
    count = sum(c["count"] for c in conns.values())
    assert 0 < level < count
    assert level / count == pytest.approx(src_level / src.n_actions, abs=0.2)
    assert set(out.log_acceleration_by_path) == set(src.log_acceleration_by_path)
    assert sum(m[0] for m in out.log_acceleration_by_path.values()) == out.n_actions
    for key, m in out.log_acceleration_by_path.items():  # the same mean log peak per path
        assert m[1] == pytest.approx(src.log_acceleration_by_path[key][1])
