"""Incremental Location Areas (paper II-C-2a learned one point at a time)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError as SklearnNotFittedError
from sklearn.utils.validation import check_is_fitted

from knowledge.areas.batch import LocationAreaModel
from knowledge.areas.online import AreaEvent, OnlineLocationAreas
from knowledge.areas.two_means import two_means
from knowledge.errors import ConfigurationError, TrajectoryError, UnknownNameError

PLACES = np.array([[0.0, 0.0, 0.8], [0.5, 0.0, 0.8], [0.0, 0.5, 0.8]])


def three_places(n: int, seed: int = 0, noise: float = 0.02) -> np.ndarray:
    """``n`` points cycling through the three places (2 cm noise per axis), shape (n, 3)."""
    rng = np.random.default_rng(seed)
    return PLACES[np.arange(n) % 3] + rng.normal(0.0, noise, (n, 3))


def feed(model: OnlineLocationAreas, points) -> list[AreaEvent]:
    events: list[AreaEvent] = []
    for p in points:
        events.extend(model.add_point(p))
    return events


def split_sequence(seed: int = 0) -> np.ndarray:
    """One area grown along a 0.3 m line, then points concentrated at both ends."""
    rng = np.random.default_rng(seed)
    line = np.array([[0.01 * k, 0.0, 0.0] for k in range(31)]) + rng.normal(0, 0.003, (31, 3))
    ends = np.array([[0.3 * (k % 2), 0.0, 0.0] for k in range(200)]) + rng.normal(0, 0.01, (200, 3))
    return np.vstack([line, ends])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_three_places_give_three_areas_in_order_of_appearance(seed):
    pts = three_places(600, seed)
    m = OnlineLocationAreas()
    events = feed(m, pts)
    assert [a.id for a in m.areas_] == ["LA1", "LA2", "LA3"]
    for a, truth in zip(m.areas_, PLACES):
        assert np.linalg.norm(a.center - truth) < 0.01
    assert sum(a.count for a in m.areas_) == 600
    assert events[0] == AreaEvent("created", "LA1")
    assert [e.area for e in events[:3]] == ["LA1", "LA2", "LA3"]
    # the batch model on the same points agrees
    batch = LocationAreaModel().fit(pts)
    assert len(batch.areas_) == len(m.areas_)
    for a, b in zip(m.areas_, batch.areas_):
        assert np.linalg.norm(a.center - b.center) < 0.01
        assert a.count == b.count
    # exact moments: the online covariance is that of the members
    members = pts[np.arange(600) % 3 == 1]
    np.testing.assert_allclose(m.area("LA2").covariance, np.cov(members.T, ddof=0), atol=1e-12)
    assert m.area("LA2").radius >= np.linalg.norm(members - members.mean(axis=0), axis=1).max() - 1e-12


def test_assign_model_and_far_point():
    m = OnlineLocationAreas()
    feed(m, three_places(90))
    assert m.assign(PLACES[1]) == "LA2"
    assert m.assign([3.0, 3.0, 3.0]) is None
    q = m.normalized_distance(PLACES[2])
    assert q.shape == (3,) and int(np.argmin(q)) == 2 and q[2] <= 1
    fitted = m.model()
    assert fitted.area_ids(fitted.predict(PLACES)) == ["LA1", "LA2", "LA3"]
    np.testing.assert_allclose(fitted.normalized_distance(PLACES[2])[0], q)
    before = m.to_dict()
    m.assign(PLACES[0])
    assert m.to_dict() == before  # assign does not learn
    events = m.add_point([2.0, 0.0, 0.8])
    assert events == [AreaEvent("created", "LA4")]
    assert m.area("LA4").count == 1 and m.area("LA4").radius == 0.0
    np.testing.assert_array_equal(m.area("LA4").covariance, np.zeros((3, 3)))
    assert m.next_index_ == 4
    with pytest.raises(UnknownNameError, match="LA9"):
        m.area("LA9")


def test_first_point_on_an_empty_model():
    m = OnlineLocationAreas()
    assert m.areas_ == [] and m.assign([0, 0, 0]) is None
    assert m.normalized_distance([0, 0, 0]).shape == (0,)
    assert not m.has_area("LA1") and m.fuse_by_signature({}) == []
    assert m.to_dict()["areas"] == [] and m.to_dict()["n_points"] == 0
    # reading created no learned state: still unfitted for scikit-learn
    assert not hasattr(m, "n_points_") and not hasattr(m, "next_index_")
    with pytest.raises(SklearnNotFittedError):
        check_is_fitted(m)
    assert m.add_point([0.1, 0.2, 0.3]) == [AreaEvent("created", "LA1")]
    assert m.add_point([0.11, 0.2, 0.3]) == [AreaEvent("moved", "LA1")]
    np.testing.assert_allclose(m.area("LA1").center, [0.105, 0.2, 0.3])


def test_areas_drifting_together_fuse_and_the_retired_id_is_never_reused():
    rng = np.random.default_rng(0)
    m = OnlineLocationAreas()
    pts = []
    for _ in range(20):
        pts += [rng.normal([0.0, 0, 0], 0.01), rng.normal([0.3, 0, 0], 0.01)]
    for k in range(200):
        x = min(0.15, 0.002 * k)
        pts += [rng.normal([x, 0, 0], 0.01), rng.normal([0.3 - x, 0, 0], 0.01)]
    events = feed(m, pts)
    fused = [e for e in events if e.kind == "fused"]
    assert fused and fused[0] == AreaEvent("fused", "LA1", "LA2")
    assert [a.id for a in m.areas_] == ["LA1"]
    assert np.linalg.norm(m.areas_[0].center - [0.15, 0, 0]) < 0.03
    assert m.areas_[0].count == len(pts)
    assert "LA2" in m.areas_[0].merged_from
    assert m.has_area("LA1") and not m.has_area("LA2") and not m.has_area("LA99")
    new = m.add_point([2.0, 2.0, 0.0])[0]
    assert new.kind == "created" and new.area == f"LA{m.next_index_}"
    created = [e.area for e in events + [new] if e.kind == "created"] + \
              [e.other for e in events if e.kind == "split"]
    assert len(created) == len(set(created))  # no id is ever given out twice
    retired = {e.other for e in events if e.kind == "fused"}
    assert new.area not in retired


def test_area_covering_two_places_splits():
    m = OnlineLocationAreas()
    events = feed(m, split_sequence())
    assert [e.as_tuple() for e in events if e.kind != "moved"] == [
        ("created", "LA1", None), ("split", "LA1", "LA2")]
    assert len(m.areas_) == 2
    xs = sorted(a.center[0] for a in m.areas_)
    assert xs[0] < 0.05 and xs[1] > 0.25
    assert sum(a.count for a in m.areas_) == len(split_sequence())
    assert m.assign([0.0, 0.0, 0.0]) != m.assign([0.3, 0.0, 0.0])
    assert m.area("LA2").first_index > 31  # created by the split, after the line
    # no split without enough separation between the parts
    tight = OnlineLocationAreas(cluster_distance_m=0.5)
    assert not [e for e in feed(tight, split_sequence()) if e.kind == "split"]


def test_fuse_by_signature():
    # A linkage threshold below 9.5 cm keeps the pairs apart until their signatures fuse them.
    m = OnlineLocationAreas(cluster_distance_m=0.09)
    # 9.5 cm apart: outside each other's membership bound (9 cm) but closer than fuse_distance_m
    feed(m, [[0.0, 0, 0], [0.095, 0, 0], [0.5, 0, 0], [0.595, 0, 0], [0.0, 0.095, 0]])
    ids = [a.id for a in m.areas_]
    assert ids == ["LA1", "LA2", "LA3", "LA4", "LA5"]
    counts = {a.id: a.count for a in m.areas_}
    sig = {"LA1": "a", "LA2": "a", "LA3": "b", "LA4": "c", "LA5": "a"}
    events = m.fuse_by_signature(sig)
    assert [e.as_tuple() for e in events] == [("fused", "LA1", "LA2"), ("fused", "LA1", "LA5")]
    assert [a.id for a in m.areas_] == ["LA1", "LA3", "LA4"]  # different signatures: kept apart
    la1 = m.area("LA1")
    assert la1.count == counts["LA1"] + counts["LA2"] + counts["LA5"]
    members = np.array([[0, 0, 0], [0.095, 0, 0], [0, 0.095, 0]])
    np.testing.assert_allclose(la1.center, members.mean(axis=0))
    np.testing.assert_allclose(la1.covariance, np.cov(members.T, ddof=0), atol=1e-15)
    assert la1.merged_from == ("LA1", "LA2", "LA5")
    assert m.fuse_by_signature({"LA3": "b"}) == []
    assert m.add_point([5.0, 0, 0])[0].area == "LA6"


def test_no_fuse_of_areas_missing_a_signature():
    m = OnlineLocationAreas(cluster_distance_m=0.09)
    feed(m, [[0.0, 0, 0], [0.095, 0, 0]])
    assert len(m.areas_) == 2
    assert m.fuse_by_signature({"LA1": "a"}) == []


def test_state_is_bounded_and_json_safe():
    pts = three_places(20_000, seed=3)
    m = OnlineLocationAreas()
    sizes, leaves = {}, {}
    for i, p in enumerate(pts, start=1):
        m.add_point(p)
        if i in (2_000, 20_000):
            d = m.to_dict()
            text = json.dumps(d)
            assert json.loads(text) == d
            sizes[i] = len(text)
            leaves[i] = sum(len(a["recent_points"]) for a in d["areas"]), len(d["areas"])
    assert sizes[20_000] < 50_000
    # the same amount of state after 2 000 and 20 000 points (only float digits differ)
    assert leaves[2_000] == leaves[20_000] == (3 * 64, 3)
    assert abs(sizes[20_000] - sizes[2_000]) < 0.02 * sizes[2_000]


@pytest.mark.parametrize("cut", [5, 40, 60, 300, 383])
def test_round_trip_mid_sequence_is_deterministic(cut):
    # a split (point 47), three new places, then two areas 9.5 cm apart pulled together (fuse)
    pts = np.vstack([split_sequence(1), three_places(150, seed=4) + [1.0, 0, 0],
                     [[2.0, 0.0, 0.0], [2.095, 0.0, 0.0]], [[2.05, 0.0, 0.0]] * 20])
    whole = OnlineLocationAreas(seed=3)
    events_whole = feed(whole, pts)
    first = OnlineLocationAreas(seed=3)
    events = feed(first, pts[:cut])
    restored = OnlineLocationAreas.from_dict(json.loads(json.dumps(first.to_dict())))
    assert restored.get_params() == first.get_params()
    assert restored.to_dict() == first.to_dict()
    events += feed(restored, pts[cut:])
    assert events == events_whole
    assert restored.to_dict() == whole.to_dict()
    assert {e.kind for e in events_whole} == {"created", "moved", "split", "fused"}


def test_bad_input_is_rejected_with_the_problem_named():
    m = OnlineLocationAreas()
    m.add_point([0.0, 0.0, 0.0])
    with pytest.raises(TrajectoryError, match=r"shape \(2,\)"):
        m.add_point([0.0, 1.0])
    with pytest.raises(TrajectoryError, match=r"index 1.*nan"):
        m.add_point([0.0, float("nan"), 0.0])
    with pytest.raises(TrajectoryError, match="point 1"):
        m.add_point([np.inf, 0.0, 0.0])
    with pytest.raises(TrajectoryError):
        m.assign([[0.0, 0.0, 0.0]])
    assert m.n_points_ == 1 and len(m.areas_) == 1
    with pytest.raises(ConfigurationError, match="metric"):
        OnlineLocationAreas(metric="manhattan").add_point([0, 0, 0])
    with pytest.raises(ConfigurationError, match="split_window_size"):
        OnlineLocationAreas(split_window_size=1).add_point([0, 0, 0])
    with pytest.raises(ConfigurationError, match="min_split_fraction"):
        OnlineLocationAreas(min_split_fraction=0.7).add_point([0, 0, 0])
    d = m.to_dict()
    with pytest.raises(ConfigurationError, match="next_index"):
        OnlineLocationAreas.from_dict({k: v for k, v in d.items() if k != "next_index"})
    bad = json.loads(json.dumps(d))
    bad["areas"][0]["scatter"] = [[0.0]]
    with pytest.raises(ConfigurationError, match="scatter"):
        OnlineLocationAreas.from_dict(bad)


def test_euclidean_metric():
    m = OnlineLocationAreas(metric="euclidean")
    feed(m, three_places(60))
    assert [a.id for a in m.areas_] == ["LA1", "LA2", "LA3"]
    assert m.model().metric == "euclidean"


# ------------------------------------------------------- scikit-learn contract
def test_hyper_parameters_are_stored_untouched_and_clone_gives_an_unlearned_copy():
    m = OnlineLocationAreas(cluster_distance_m=0.2, metric="euclidean", split_window_size=8, seed=3)
    assert m.get_params()["split_window_size"] == 8 and m.get_params()["metric"] == "euclidean"
    bad = OnlineLocationAreas(metric="manhattan")  # validated when learning, not stored altered
    assert bad.get_params()["metric"] == "manhattan"
    m.fit(three_places(60))
    check_is_fitted(m)
    fresh = clone(m)
    assert fresh.get_params() == m.get_params()
    assert not hasattr(fresh, "n_points_") and fresh.areas_ == []
    assert [a.id for a in fresh.fit(three_places(60)).areas_] == [a.id for a in m.areas_]
    assert fresh.to_dict() == m.to_dict()


def test_fit_equals_partial_fit_equals_add_point_over_the_same_points():
    pts = np.vstack([split_sequence(2), three_places(90, seed=6) + [1.0, 0, 0]])
    one_by_one = OnlineLocationAreas(seed=1)
    events = feed(one_by_one, pts)
    assert {e.kind for e in events} >= {"created", "split"}
    fitted = OnlineLocationAreas(seed=1)
    assert fitted.fit(pts) is fitted
    chunks = OnlineLocationAreas(seed=1)
    for part in np.array_split(pts, [1, 40, 41, 200]):
        assert chunks.partial_fit(part) is chunks
    assert fitted.to_dict() == one_by_one.to_dict() == chunks.to_dict()
    assert fitted.n_points_ == len(pts)
    # fit starts over; partial_fit continues
    again = fitted.fit(pts[:10])
    assert again.n_points_ == 10 and again.to_dict() == OnlineLocationAreas(seed=1).fit(pts[:10]).to_dict()
    assert OnlineLocationAreas().fit(np.zeros((0, 3))).n_points_ == 0


def test_fit_rejects_bad_points_before_forgetting_anything():
    m = OnlineLocationAreas().fit(three_places(30))
    before = m.to_dict()
    with pytest.raises(TrajectoryError, match="index 2"):
        m.fit([[0.0, 0, 0], [0.1, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(TrajectoryError, match="shape"):
        m.partial_fit(np.zeros((4, 2)))
    assert m.to_dict() == before
    with pytest.raises(ConfigurationError, match="metric"):
        OnlineLocationAreas(metric="manhattan").fit(three_places(3))


#: A state written before the window was renamed (``reservoir_size`` / ``reservoir``):
#: 6 points at two places with reservoir_size=4 and seed=2, as the Working Memory stored it.
OLD_RECORD = {
    "params": {"assign_margin_m": 0.05, "cluster_distance_m": 0.15, "fuse_distance_m": 0.1,
               "metric": "mahalanobis", "min_radius_m": 0.04, "min_split_fraction": 0.2,
               "n_sigma": 2.5, "reservoir_size": 4, "seed": 2, "split_check_every": 16},
    "next_index": 2, "n_points": 6,
    "areas": [
        {"id": "LA1", "center": [0.003333333333333333, 0.0033333333333333335, 0.8],
         "radius": 0.00872677996249965,
         "covariance": [[2.2222222222222223e-05, -1.1111111111111112e-05, 0.0],
                        [-1.1111111111111112e-05, 2.2222222222222223e-05, 0.0], [0.0, 0.0, 0.0]],
         "count": 3, "first_index": 0, "merged_from": [],
         "scatter": [[6.666666666666667e-05, -3.3333333333333335e-05, 0.0],
                     [-3.3333333333333335e-05, 6.666666666666667e-05, 0.0], [0.0, 0.0, 0.0]],
         "reservoir": [[0.0, 0.0, 0.8], [0.01, 0.0, 0.8], [0.0, 0.01, 0.8]], "since_check": 3},
        {"id": "LA2", "center": [0.49666666666666665, 0.006666666666666666, 0.8],
         "radius": 0.014714045207910333,
         "covariance": [[2.222222222222226e-05, 2.222222222222224e-05, 0.0],
                        [2.222222222222224e-05, 8.888888888888889e-05, 0.0], [0.0, 0.0, 0.0]],
         "count": 3, "first_index": 1, "merged_from": [],
         "scatter": [[6.666666666666678e-05, 6.666666666666672e-05, 0.0],
                     [6.666666666666672e-05, 0.0002666666666666667, 0.0], [0.0, 0.0, 0.0]],
         "reservoir": [[0.5, 0.0, 0.8], [0.5, 0.02, 0.8], [0.49, 0.0, 0.8]], "since_check": 3},
    ],
}
OLD_POINTS = [[0.0, 0.0, 0.8], [0.5, 0.0, 0.8], [0.01, 0.0, 0.8], [0.5, 0.02, 0.8],
              [0.0, 0.01, 0.8], [0.49, 0.0, 0.8]]


def test_state_written_with_the_old_names_loads_and_continues_identically():
    old = OnlineLocationAreas.from_dict(json.loads(json.dumps(OLD_RECORD)))
    assert old.split_window_size == 4 and "reservoir_size" not in old.get_params()
    fresh = OnlineLocationAreas(split_window_size=4, seed=2).fit(OLD_POINTS)
    assert old.to_dict() == fresh.to_dict()
    written = fresh.to_dict()
    assert written["params"]["split_window_size"] == 4 and "reservoir_size" not in written["params"]
    assert [a["recent_points"] for a in written["areas"]] == [a["reservoir"] for a in OLD_RECORD["areas"]]
    assert all("reservoir" not in a for a in written["areas"])
    more = [[0.02, 0.0, 0.8], [0.51, 0.01, 0.8], [0.01, 0.01, 0.8], [1.0, 1.0, 0.8]]
    assert feed(old, more) == feed(fresh, more)
    assert old.to_dict() == fresh.to_dict()
    # the window slides: LA1 keeps its 4 most recent points
    assert old.to_dict()["areas"][0]["recent_points"] == [[0.01, 0.0, 0.8], [0.0, 0.01, 0.8],
                                                          [0.02, 0.0, 0.8], [0.01, 0.01, 0.8]]
    # a store holds area rows of both ages side by side
    mixed = json.loads(json.dumps(OLD_RECORD))
    mixed["params"]["split_window_size"] = mixed["params"].pop("reservoir_size")
    mixed["areas"][1]["recent_points"] = mixed["areas"][1].pop("reservoir")
    assert OnlineLocationAreas.from_dict(mixed).to_dict() == \
        OnlineLocationAreas.from_dict(OLD_RECORD).to_dict()
    missing = json.loads(json.dumps(OLD_RECORD))
    del missing["areas"][0]["reservoir"]
    with pytest.raises(ConfigurationError, match="recent_points"):
        OnlineLocationAreas.from_dict(missing)


def test_areas_closer_than_the_linkage_threshold_merge_like_the_batch_model():
    """Two places 11 cm apart are one place for the batch model (average linkage < 15 cm).

    Online, the second is founded as an area of its own (outside the first's
    9 cm membership bound) and must be merged once the linkage says so.
    """
    rng = np.random.default_rng(5)
    a = rng.normal([0.0, 0.0, 0.75], 0.01, size=(6, 3))
    b = rng.normal([0.11, 0.0, 0.75], 0.01, size=(6, 3))
    far = rng.normal([0.6, 0.0, 0.75], 0.01, size=(6, 3))
    points = np.vstack([a, b, far])
    online = OnlineLocationAreas().fit(points)
    batch = LocationAreaModel().fit(points)
    assert len(online.areas_) == len(batch.areas_) == 2
    labels_online = [online.assign(p) for p in points]
    labels_batch = batch.predict(points).tolist()
    # The same partition (ids differ: the online one retired the id of the merged area).
    pairs = {(o, b) for o, b in zip(labels_online, labels_batch, strict=True)}
    assert len(pairs) == 2 and None not in labels_online and -1 not in labels_batch


# ------------------------------------------------------------------- 2-means
def _kmeans_labels(points: np.ndarray, seed: int, n_init: int = 1) -> np.ndarray:
    """scikit-learn's 2-means partition, the first point in part 0."""
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labels = KMeans(n_clusters=2, n_init=n_init, random_state=seed).fit(points).labels_
    return labels if labels[0] == 0 else 1 - labels


def _inertia(points: np.ndarray, labels: np.ndarray) -> float:
    return float(sum(((points[labels == k] - points[labels == k].mean(axis=0)) ** 2).sum()
                     for k in (0, 1)))


def _point_sets(n_sets: int, seed: int):
    """Windows of 4..64 points: blobs, slabs, two places of random separation and share."""
    rng = np.random.default_rng(seed)
    for i in range(n_sets):
        n = int(rng.integers(4, 65))
        kind = i % 4
        if kind == 0:
            x = rng.normal(size=(n, 3))
        elif kind == 1:
            x = rng.uniform(size=(n, 3)) * [1.0, 0.3, 0.1]
        elif kind == 2:
            x = rng.normal(size=(n, 3))
            x[: max(1, int(n * rng.uniform(0.1, 0.5)))] += [rng.uniform(0.0, 4.0), 0.0, 0.0]
        else:  # an area's window: 1 cm noise, a share of its points at a second place nearby
            x = rng.normal([0.3, 0.2, 0.8], 0.01, size=(n, 3))
            x[rng.random(n) < rng.uniform(0.1, 0.6)] += rng.normal(0.0, 0.1, 3)
        yield x


def test_two_means_finds_scikit_learns_partition_where_its_restarts_agree():
    """Held against ``KMeans(n_clusters=2)``: its partition wherever 5 random restarts agree on one.

    Where they agree, two_means gives the same partition, or (a restart-proof
    local optimum of scikit-learn's) one of strictly smaller inertia; on every
    set its inertia is within 2 % of the best of the restarts.
    """
    agreed = same = 0
    for x in _point_sets(300, seed=11):
        ours = two_means(x)
        assert ours.shape == (len(x),) and set(ours.tolist()) == {0, 1} and ours[0] == 0
        runs = [_kmeans_labels(x, s) for s in range(5)]
        best = min(_inertia(x, r) for r in runs)
        assert _inertia(x, ours) <= 1.02 * best + 1e-15
        if all((r == runs[0]).all() for r in runs[1:]):
            agreed += 1
            if (ours == runs[0]).all():
                same += 1
            else:
                assert _inertia(x, ours) < _inertia(x, runs[0]) * (1 - 1e-12)
    assert agreed >= 90  # a third of the sets or so: the test is not vacuous
    assert same >= 0.95 * agreed


def test_two_means_is_deterministic_and_handles_small_and_degenerate_sets():
    x = split_sequence(2)[:64]
    labels = two_means(x)
    np.testing.assert_array_equal(two_means(x.copy()), labels)
    np.testing.assert_array_equal(two_means(x + [5.0, -3.0, 1.0]), labels)  # no dependence on the origin
    np.testing.assert_array_equal(two_means(np.array([[0.0, 0, 0], [1.0, 0, 0]])), [0, 1])
    np.testing.assert_array_equal(two_means(np.ones((5, 3))), np.zeros(5))  # all equal: one part
    np.testing.assert_array_equal(two_means([[0.0, 0, 0]] * 3 + [[1.0, 1, 1]] * 2), [0, 0, 0, 1, 1])
    with pytest.raises(ValueError, match="at least 2 points"):
        two_means(np.zeros((1, 3)))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_online_splits_are_those_with_scikit_learns_kmeans(seed, monkeypatch):
    """The whole learning, with scikit-learn's KMeans(n_init=3) deciding the splits as before."""
    import knowledge.areas.online as online

    pts = np.vstack([split_sequence(seed), three_places(150, seed=seed) + [1.0, 0, 0]])
    ours = OnlineLocationAreas(seed=seed)
    events = feed(ours, pts)
    monkeypatch.setattr(online, "two_means", lambda res: _kmeans_labels(res, seed, n_init=3))
    theirs = OnlineLocationAreas(seed=seed)
    assert feed(theirs, pts) == events
    assert theirs.to_dict() == ours.to_dict()
    assert any(e.kind == "split" for e in events)
