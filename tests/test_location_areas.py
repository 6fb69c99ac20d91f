"""Location Areas: clustering without a given number of areas, assignment, ids, fusing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import mahalanobis

from knowledge.areas import geometry
from knowledge.areas.batch import (
    LocationArea,
    LocationAreaModel,
    action_points,
    assign_areas,
    connection_signature,
    learn_location_areas,
)
from knowledge.areas.geometry import (
    MAX_MERGED_FROM,
    fusion_groups,
    membership_shapes,
    merge_areas,
    merged_ids,
    normalized_distances,
    point_moments,
)
from knowledge.errors import ConfigurationError, NotFittedError, TrajectoryError, UnknownNameError
from knowledge.records.action import ActionRecord

CENTERS = np.array([[0.0, 0.0, 0.75], [0.6, 0.0, 0.75], [0.3, 0.5, 0.90]])


def noisy(center, n, rng, sigma=0.01):
    return np.asarray(center) + rng.normal(0.0, sigma, size=(n, 3))


def three_clusters(seed=0, n=12):
    rng = np.random.default_rng(seed)
    pts = np.vstack([noisy(c, n, rng) for c in CENTERS])
    truth = np.repeat(np.arange(3), n)
    order = rng.permutation(len(pts))
    return pts[order], truth[order]


def action(s, e, obj="cup", mode="lift", path="constrained"):
    return ActionRecord(obj, None, 0.0, 1.0, mode, path, False, 1.0, 0.1, tuple(s), tuple(e))


def test_finds_three_areas_without_being_told():
    pts, truth = three_clusters()
    model = LocationAreaModel().fit(pts)
    assert len(model.areas_) == 3
    # each fitted area corresponds to exactly one true centre, within noise
    for a in model.areas_:
        assert np.min(np.linalg.norm(CENTERS - a.center, axis=1)) < 0.01
    # fit labels are a relabelling of the truth
    pairs = set(zip(model.labels_.tolist(), truth.tolist(), strict=True))
    assert len(pairs) == 3
    assert sum(a.count for a in model.areas_) == len(pts)


def test_predict_assigns_new_points_and_rejects_far_ones():
    pts, _ = three_clusters()
    model = LocationAreaModel().fit(pts)
    rng = np.random.default_rng(1)
    new = np.vstack([noisy(c, 5, rng) for c in CENTERS])
    idx = model.predict(new)
    fitted = np.array([a.center for a in model.areas_])
    area_of = [int(np.argmin(np.linalg.norm(fitted - CENTERS[k], axis=1))) for k in range(3)]
    assert sorted(area_of) == [0, 1, 2]
    assert idx.tolist() == [area_of[k] for k in range(3) for _ in range(5)]
    far = np.array([[2.0, 2.0, 0.75], [0.3, 0.0, 0.75]])  # off the table; half-way between LA
    assert model.predict(far).tolist() == [-1, -1]
    assert model.area_ids(model.predict(far)) == [None, None]
    ids = model.area_ids(idx[:1])
    assert ids == [model.areas_[idx[0]].id]


def test_ids_follow_first_appearance_and_are_deterministic():
    rng = np.random.default_rng(2)
    # first point near CENTERS[2], then CENTERS[0], then CENTERS[1]
    pts = np.vstack([noisy(CENTERS[2], 1, rng), noisy(CENTERS[0], 1, rng),
                     noisy(CENTERS[1], 1, rng), noisy(CENTERS[0], 4, rng),
                     noisy(CENTERS[2], 4, rng), noisy(CENTERS[1], 4, rng)])
    m1 = LocationAreaModel().fit(pts)
    m2 = LocationAreaModel().fit(pts.copy())
    assert [a.id for a in m1.areas_] == ["LA1", "LA2", "LA3"]
    got = [int(np.argmin(np.linalg.norm(CENTERS - a.center, axis=1))) for a in m1.areas_]
    assert got == [2, 0, 1]
    assert [a.first_index for a in m1.areas_] == [0, 1, 2]
    for a, b in zip(m1.areas_, m2.areas_, strict=True):
        assert a.id == b.id
        np.testing.assert_array_equal(a.center, b.center)
    np.testing.assert_array_equal(m1.labels_, m2.labels_)


@pytest.mark.parametrize("metric", ["euclidean", "mahalanobis"])
def test_single_point_area_uses_radius_floor_plus_margin(metric):
    model = LocationAreaModel(min_radius_m=0.04, assign_margin_m=0.05, metric=metric)
    model.fit([[0.1, 0.2, 0.7]])
    assert len(model.areas_) == 1
    a = model.areas_[0]
    assert a.count == 1 and a.radius == 0.0
    np.testing.assert_allclose(a.center, [0.1, 0.2, 0.7])
    probe = np.array([[0.1 + 0.085, 0.2, 0.7], [0.1, 0.2 - 0.095, 0.7], [0.1, 0.2, 0.7]])
    assert model.predict(probe).tolist() == [0, -1, 0]


def test_empty_fit_gives_no_areas_and_unknown_places():
    model = LocationAreaModel().fit(np.zeros((0, 3)))
    assert model.areas_ == []
    assert model.predict([[0.0, 0.0, 0.0]]).tolist() == [-1]


def test_outlier_is_its_own_area_or_noise_and_does_not_move_real_centres():
    pts, _ = three_clusters()
    with_outlier = np.vstack([pts, [[1.5, -1.0, 0.2]]])
    m1 = LocationAreaModel().fit(with_outlier)
    assert len(m1.areas_) == 4
    assert m1.areas_[3].count == 1
    m0 = LocationAreaModel().fit(pts)
    for a, b in zip(m0.areas_, m1.areas_[:3], strict=True):
        np.testing.assert_array_equal(a.center, b.center)
    m2 = LocationAreaModel(min_count=2).fit(with_outlier)
    assert len(m2.areas_) == 3
    assert m2.labels_[-1] == -1
    assert (m2.labels_[:-1] >= 0).all()


def test_mahalanobis_test_follows_an_elongated_area():
    # 21 points evenly along x in [-0.1, 0.1]: sigma_x = 0.0606 m, other axes 0
    x = np.linspace(-0.1, 0.1, 21)
    pts = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    model = LocationAreaModel(n_sigma=2.5, min_radius_m=0.04, assign_margin_m=0.05).fit(pts)
    assert len(model.areas_) == 1
    # semi-axis along x: 2.5 * 0.0606 + 0.05 = 0.2016; along y, z: 0.04 + 0.05 = 0.09
    probe = np.array([[0.19, 0.0, 0.0], [0.21, 0.0, 0.0], [0.0, 0.085, 0.0], [0.0, 0.0, 0.12]])
    assert model.predict(probe).tolist() == [0, -1, 0, -1]
    # a sphere of radius max(0.1, 0.04) + 0.05 = 0.15 does not reach 0.19 along x but 0.12 along z
    sphere = LocationAreaModel(metric="euclidean").fit(pts)
    assert sphere.predict(probe).tolist() == [-1, -1, 0, 0]


def test_errors():
    with pytest.raises(NotFittedError):
        LocationAreaModel().predict([[0, 0, 0]])
    with pytest.raises(TrajectoryError, match=r"shape \(N, 3\)"):
        LocationAreaModel().fit(np.zeros((4, 2)))
    with pytest.raises(TrajectoryError, match="index 1"):
        LocationAreaModel().fit([[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(ConfigurationError, match="cluster_distance_m"):
        LocationAreaModel(cluster_distance_m=-1).fit([[0, 0, 0]])
    with pytest.raises(ConfigurationError, match="metric"):
        LocationAreaModel(metric="manhattan").fit([[0, 0, 0]])
    model = LocationAreaModel().fit([[0, 0, 0]])
    with pytest.raises(ConfigurationError, match="area index 5"):
        model.area_ids([5])
    with pytest.raises(UnknownNameError, match="LA9"):
        model.index_of("LA9")
    assert model.index_of("LA1") == 0


def test_hyper_parameters_are_stored_untouched():
    m = LocationAreaModel(cluster_distance_m=0.2, min_count=3)
    assert m.get_params()["cluster_distance_m"] == 0.2
    assert m.get_params()["min_count"] == 3
    assert not hasattr(m, "areas_")


def _area(i, center, count, cov_diag=(1e-4, 1e-4, 1e-4), radius=0.02):
    return LocationArea(f"LA{i}", np.asarray(center, float), radius, np.diag(cov_diag), count, i - 1)


def test_fuse_merges_close_areas_with_equal_signatures():
    areas = [_area(1, [0.0, 0.0, 0.0], 3), _area(2, [0.06, 0.0, 0.0], 1),
             _area(3, [1.0, 0.0, 0.0], 4)]
    model = LocationAreaModel.from_areas(areas, fuse_distance_m=0.10)
    model.fuse({0: "A", 1: "A", 2: "A"})
    assert [a.id for a in model.areas_] == ["LA1", "LA2"]
    merged = model.areas_[0]
    assert merged.count == 4
    np.testing.assert_allclose(merged.center, [0.015, 0.0, 0.0])  # (3*0 + 1*0.06) / 4
    # ML covariance of the union: within (1e-4) + between: 3*(0.015)^2 + 1*(0.045)^2, over 4
    np.testing.assert_allclose(merged.covariance[0, 0], 1e-4 + (3 * 0.015**2 + 0.045**2) / 4)
    assert merged.merged_from == ("LA1", "LA2")
    assert model.fused_ == [("LA1", "LA2")]
    assert model.fusion_map_ == {"LA1": "LA1", "LA2": "LA1", "LA3": "LA2"}
    np.testing.assert_array_equal(model.areas_[1].center, [1.0, 0.0, 0.0])


def test_fuse_keeps_areas_with_different_signatures_or_too_far():
    areas = [_area(1, [0.0, 0.0, 0.0], 3), _area(2, [0.06, 0.0, 0.0], 1),
             _area(3, [0.2, 0.0, 0.0], 2)]
    model = LocationAreaModel.from_areas(areas, fuse_distance_m=0.10)
    model.fuse({0: "A", 1: "B", 2: "A"})
    assert len(model.areas_) == 3 and model.fused_ == []
    model.fuse({1: "A", 2: "A"})  # area 0 has no signature: never fused; 1-2 are 0.14 m apart
    assert len(model.areas_) == 3


def test_connection_signature_uses_majority_per_object_and_direction():
    acts = [action((0, 0, 0), (1, 0, 0)), action((0, 0, 0), (1, 0, 0)),
            action((0, 0, 0), (1, 0, 0), path="arbitrary"),
            action((1, 0, 0), (0, 0, 0), obj="milk", mode="push")]
    sig = connection_signature(acts, [0, 0, 0, 1], [1, 1, 1, -1])
    assert sig == {
        0: frozenset({("cup", "out", "lift", "constrained")}),
        1: frozenset({("cup", "in", "lift", "constrained"), ("milk", "out", "push", "constrained")}),
    }
    with pytest.raises(ConfigurationError):
        connection_signature(acts, [0], [1])


def test_learn_location_areas_fuses_a_split_place_and_assigns_actions():
    rng = np.random.default_rng(3)
    # place A is two blobs 6 cm apart (a fine cluster threshold splits it), B is far away
    a_points = np.vstack([noisy([0.0, 0.0, 0.0], 4, rng, 0.003), noisy([0.06, 0.0, 0.0], 4, rng, 0.003)])
    b_points = noisy([0.8, 0.0, 0.0], 8, rng, 0.003)
    acts = [action(s, e) for s, e in zip(a_points, b_points, strict=True)]
    split = LocationAreaModel(cluster_distance_m=0.04).fit(action_points(acts))
    assert len(split.areas_) == 3
    model, assigned = learn_location_areas(acts, LocationAreaModel(cluster_distance_m=0.04))
    assert len(model.areas_) == 2
    assert model.fused_ == [("LA1", "LA3")]  # LA1 blob at 0, LA2 at B, LA3 blob at 0.06
    assert [(a.start_area, a.end_area) for a in assigned] == [("LA1", "LA2")] * 8
    # exact radius recomputed from the points: the farthest blob point from the union's mean
    union = a_points
    np.testing.assert_allclose(model.areas_[0].radius,
                               np.linalg.norm(union - union.mean(axis=0), axis=1).max())
    plain = assign_areas(split, acts)
    assert {a.start_area for a in plain} == {"LA1", "LA3"}


def test_area_dict_round_trip():
    a = _area(2, [0.1, 0.2, 0.3], 5)
    b = LocationArea.from_dict(a.to_dict())
    assert b.to_dict() == a.to_dict()
    with pytest.raises(ConfigurationError, match="center"):
        LocationArea.from_dict({"id": "LA1", "radius": 0.1, "covariance": np.eye(3).tolist(), "count": 1})


# ------------------------------------------------------------- shared geometry
def test_the_area_record_is_defined_once():
    from knowledge.areas import online

    assert LocationArea is geometry.LocationArea
    assert online.LocationArea is geometry.LocationArea and online.MAX_MERGED_FROM == MAX_MERGED_FROM


def _area_of(points, i):
    c, cov, r = point_moments(points)
    return LocationArea(f"LA{i}", c, r, cov, len(points), i - 1)


def test_merge_areas_is_the_exact_moment_union_of_the_points():
    rng = np.random.default_rng(5)
    parts = [noisy([0.1 * k, 0.0, 0.8], n, rng, 0.02) for k, n in enumerate((3, 7, 1, 12))]
    areas = [_area_of(p, i + 1) for i, p in enumerate(parts)]
    union = np.vstack(parts)
    c, cov, r = point_moments(union)
    scatters = [len(p) * a.covariance for p, a in zip(parts, areas, strict=True)]
    for given in (None, scatters):
        merged, scatter = merge_areas(areas[1:] + areas[:1], "LA9", given)
        assert merged.id == "LA9" and merged.count == len(union) and merged.first_index == 0
        np.testing.assert_allclose(merged.center, c, atol=1e-15)
        np.testing.assert_allclose(merged.covariance, np.cov(union.T, ddof=0), atol=1e-15)
        np.testing.assert_allclose(scatter, cov * len(union), atol=1e-14)
        assert r - 1e-12 <= merged.radius  # an upper bound of the true extent
        assert merged.merged_from == ("LA2", "LA3", "LA4", "LA1")


def test_merged_from_keeps_the_first_and_the_latest_ids_in_both_models():
    ids = tuple(f"LA{i}" for i in range(1, 31))
    capped = merged_ids([LocationArea(i, [0.0, 0.0, 0.0], 0.0, np.zeros((3, 3)), 1) for i in ids])
    assert len(capped) == MAX_MERGED_FROM and capped[0] == "LA1" and capped[1:] == ids[-(MAX_MERGED_FROM - 1):]
    same_place = [LocationArea(f"LA{i + 1}", [0.001 * i, 0.0, 0.0], 0.0, np.zeros((3, 3)), 1, i)
                  for i in range(30)]
    model = LocationAreaModel.from_areas(same_place).fuse({i: "A" for i in range(30)})
    assert [a.merged_from for a in model.areas_] == [capped]
    assert model.fused_ == [ids]  # the batch model's full record of the merge


def test_fusion_groups_are_transitive_and_skip_areas_without_a_signature():
    xs = [0.0, 0.125, 0.25, 0.5, 0.625, 0.75]  # exact in binary
    areas = [LocationArea(f"LA{i + 1}", [x, 0.0, 0.0], 0.0, np.zeros((3, 3)), 1) for i, x in enumerate(xs)]
    # 0-1-2 chain (12.5 cm steps, 25 cm end to end); 3-4 equal, 5 has another signature
    sig = {0: "a", 1: "a", 2: "a", 3: "b", 4: "b", 5: "c"}
    assert fusion_groups(areas, sig, 0.2) == [[0, 1, 2], [3, 4], [5]]
    assert fusion_groups(areas, {0: "a", 2: "a"}, 0.2) == [[0], [1], [2], [3], [4], [5]]
    assert fusion_groups(areas, sig, 0.125) == [[i] for i in range(6)]  # strictly closer
    assert fusion_groups(areas[:1], sig, 1.0) == [[0]] and fusion_groups([], {}, 1.0) == []


def test_normalized_distance_is_the_mahalanobis_distance_in_n_sigma():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(3, 3))
    cov = a @ a.T * 1e-3 + np.eye(3) * 1e-4
    area = LocationArea("LA1", [0.2, -0.1, 0.7], 0.3, cov, 50)
    points = area.center + rng.normal(0.0, 0.05, (20, 3))
    shapes = membership_shapes([area], metric="mahalanobis", min_radius_m=0.0, assign_margin_m=0.0,
                               n_sigma=2.5)
    q = normalized_distances(points, shapes)[:, 0]
    vi = np.linalg.inv(cov)
    np.testing.assert_allclose(q, [mahalanobis(p, area.center, vi) / 2.5 for p in points], rtol=1e-10)
    sphere = membership_shapes([area], metric="euclidean", min_radius_m=0.0, assign_margin_m=0.1,
                               n_sigma=2.5)
    np.testing.assert_allclose(normalized_distances(points, sphere)[:, 0],
                               np.linalg.norm(points - area.center, axis=1) / 0.4, rtol=1e-12)
