"""Bounded quantile sketch and streaming acceleration classes (Working Memory, learned online)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError as SklearnNotFittedError
from sklearn.utils.validation import check_is_fitted

from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.acceleration_classes.streaming import LogHistogram, StreamingAccelerationClasses
from knowledge.errors import ConfigurationError, NotFittedError


@pytest.fixture(scope="module")
def lognormal():
    return np.random.default_rng(7).lognormal(mean=0.5, sigma=0.8, size=10_000)


def test_quantiles_within_relative_error(lognormal):
    h = LogHistogram().add_many(lognormal)
    assert h.count == 10_000
    assert h.min == lognormal.min() and h.max == lognormal.max()
    assert h.sum == pytest.approx(lognormal.sum())
    for q in (0.0, 0.01, 0.1, 0.25, 1 / 3, 0.5, 2 / 3, 0.9, 0.99, 1.0):
        assert h.quantile(q) == pytest.approx(np.quantile(lognormal, q), rel=0.01), q
    assert h.quantile(0.0) == lognormal.min() and h.quantile(1.0) == lognormal.max()
    assert h.cdf(np.median(lognormal)) == pytest.approx(0.5, abs=0.01)
    inside = int(((lognormal >= 1.0) & (lognormal <= 2.0)).sum())
    assert h.count_between(1.0, 2.0) == pytest.approx(inside, rel=0.03)
    assert h.count_between(2.0, 1.0) == 0


def test_empty_zero_and_out_of_range_values():
    h = LogHistogram()
    assert h.quantile(0.5) is None and h.cdf(1.0) == 0.0 and h.count_between(0, 1) == 0
    h.add(0.0).add(5e3).add(1.0)
    d = h.to_dict()
    assert d["bins"][0] == -1 and d["bins"][-1] == h.n_bins  # underflow and overflow
    assert h.quantile(0.0) == 0.0 and h.quantile(1.0) == 5e3
    assert h.cdf(0.0) == pytest.approx(1 / 3)


def test_exact_values_up_to_capacity():
    xs = [0.5, 2.0, 1.0, 4.0, 3.0]
    h = LogHistogram(exact_capacity=5).add_many(xs)
    assert h.quantile(0.5) == 2.0
    assert h.quantile(0.9) == pytest.approx(np.quantile(xs, 0.9), rel=1e-12)
    assert h.count_between(1.0, 3.0) == 3
    h.add(10.0)  # beyond the capacity: the bins take over
    assert h.to_dict()["values"] is None
    assert h.quantile(0.5) == pytest.approx(np.quantile(xs + [10.0], 0.5), rel=0.01)


def test_state_is_bounded_whatever_the_count():
    rng = np.random.default_rng(1)
    h = LogHistogram()
    s = StreamingAccelerationClasses()
    xs = 10.0 ** rng.uniform(-4, 4, size=200_000)  # every bin, both out-of-range bins
    h.add_many(xs)
    for x in xs[:20_000]:
        s.partial_fit(x)
    assert len(h.to_dict()["bins"]) == h.n_bins + 2
    assert len(json.dumps(h.to_dict())) < 40_000
    assert len(json.dumps(s.to_dict())) < 40_000


def test_round_trip_continues_identically(lognormal):
    h = LogHistogram().add_many(lognormal[:5000])
    d = json.loads(json.dumps(h.to_dict()))
    back = LogHistogram.from_dict(d)
    assert back.to_dict() == d
    h.add_many(lognormal[5000:])
    back.add_many(lognormal[5000:])
    assert back.to_dict() == h.to_dict()
    small = LogHistogram(exact_capacity=8).add_many([1.0, 2.0])
    assert LogHistogram.from_dict(json.loads(json.dumps(small.to_dict()))).to_dict() == small.to_dict()


def test_merge_equals_sketch_of_the_union(lognormal):
    a = LogHistogram().add_many(lognormal[:3000])
    b = LogHistogram().add_many(lognormal[3000:])
    union = LogHistogram().add_many(lognormal)
    merged = a.merge(b).to_dict()
    expected = union.to_dict()
    assert merged.pop("sum") == pytest.approx(expected.pop("sum"))
    assert merged == expected
    ea = LogHistogram(exact_capacity=4).add_many([1.0, 2.0])
    ea.merge(LogHistogram(exact_capacity=4).add_many([3.0]))
    assert ea.to_dict()["values"] == [1.0, 2.0, 3.0]
    with pytest.raises(ConfigurationError, match="relative_error"):
        LogHistogram().merge(LogHistogram(relative_error=0.02))


def test_bad_values_and_records_are_rejected():
    h = LogHistogram()
    for bad in (-1.0, float("nan"), float("inf"), "3"):
        with pytest.raises(ConfigurationError):
            h.add(bad)
    with pytest.raises(ConfigurationError, match="index 1"):
        h.add_many([1.0, -2.0])
    assert h.count == 0
    with pytest.raises(ConfigurationError, match="relative_error"):
        LogHistogram(relative_error=0.0)
    with pytest.raises(ConfigurationError, match="q must be"):
        h.quantile(1.5)
    d = LogHistogram().add_many([1.0, 2.0, 3.0]).to_dict()
    for field, value in (("bins", [0, 0, 9999]), ("counts", [1, 1, 0]), ("count", 7),
                         ("min", None), ("relative_error", 2.0)):
        with pytest.raises(ConfigurationError, match=field):
            LogHistogram.from_dict(dict(d, **{field: value}))
    with pytest.raises(ConfigurationError, match="counts"):
        LogHistogram.from_dict({k: v for k, v in d.items() if k != "counts"})


def test_streaming_classes_match_batch(lognormal):
    s = StreamingAccelerationClasses(n_classes=3)
    for x in lognormal:
        s.partial_fit(x)
    batch = AccelerationClasses(3).fit(lognormal)
    assert s.boundaries_.shape == (2,)
    np.testing.assert_allclose(s.boundaries_, np.quantile(lognormal, [1 / 3, 2 / 3]), rtol=0.01)
    agree = np.mean(s.predict(lognormal) == batch.predict(lognormal))
    assert agree >= 0.98
    counts = np.bincount(s.predict(lognormal), minlength=4)[1:]
    np.testing.assert_allclose(counts / len(lognormal), 1 / 3, atol=0.02)
    # a value equal to a boundary goes to the lower class, as in the batch classes
    b = s.boundaries_
    assert s.predict(b[0]) == 1 and s.predict(b[1]) == 2
    assert s.predict(np.nextafter(b[1], np.inf)) == 3
    assert isinstance(s.predict(1.0), int)


def test_streaming_classes_one_value_and_before_data():
    s = StreamingAccelerationClasses()
    assert s.boundaries_.shape == (0,)
    with pytest.raises(NotFittedError):
        s.predict(1.0)
    s.partial_fit(2.5)
    np.testing.assert_array_equal(s.boundaries_, [2.5, 2.5])
    assert s.predict(2.5) == 1 and s.predict(1.0) == 1 and s.predict(3.0) == 3
    exact = StreamingAccelerationClasses(exact_capacity=16)
    xs = [0.5, 1.5, 0.7, 4.0, 2.2, 1.1]
    for x in xs:
        exact.partial_fit(x)
    np.testing.assert_allclose(exact.boundaries_, AccelerationClasses(3).fit(xs).boundaries_, rtol=1e-12)
    with pytest.raises(ConfigurationError, match="n_classes"):
        StreamingAccelerationClasses(n_classes=0).partial_fit(1.0)


def test_streaming_classes_round_trip_and_merge(lognormal):
    a = StreamingAccelerationClasses()
    for x in lognormal[:4000]:
        a.partial_fit(x)
    d = json.loads(json.dumps(a.to_dict()))
    back = StreamingAccelerationClasses.from_dict(d)
    assert back.to_dict() == d
    np.testing.assert_array_equal(back.boundaries_, a.boundaries_)
    b = StreamingAccelerationClasses()
    for x in lognormal[4000:]:
        b.partial_fit(x)
    union = StreamingAccelerationClasses()
    for x in lognormal:
        union.partial_fit(x)
    np.testing.assert_array_equal(a.merge(b).boundaries_, union.boundaries_)
    with pytest.raises(ConfigurationError, match="sketch"):
        StreamingAccelerationClasses.from_dict({"n_classes": 3})


# ------------------------------------------------------- scikit-learn contract
def test_batch_classes_are_a_clonable_estimator(lognormal):
    a = AccelerationClasses(n_classes=4)
    assert a.get_params() == {"n_classes": 4}
    assert not hasattr(a, "boundaries_")
    a.fit(lognormal)
    fresh = clone(a)
    assert fresh.get_params() == {"n_classes": 4} and not hasattr(fresh, "boundaries_")
    np.testing.assert_array_equal(fresh.fit(lognormal).boundaries_, a.boundaries_)
    assert a.set_params(n_classes=2).fit(lognormal).boundaries_.shape == (1,)
    with pytest.raises(NotFittedError):
        clone(a).predict([1.0])
    with pytest.raises(SklearnNotFittedError):
        check_is_fitted(AccelerationClasses())
    check_is_fitted(a)


def test_streaming_classes_are_a_clonable_estimator(lognormal):
    s = StreamingAccelerationClasses(5, relative_error=0.02, exact_capacity=8)
    assert s.get_params() == {"n_classes": 5, "relative_error": 0.02, "exact_capacity": 8}
    for x in lognormal[:100]:
        s.partial_fit(x)
    fresh = clone(s)
    assert fresh.get_params() == s.get_params() and fresh.n_seen == 0
    with pytest.raises(SklearnNotFittedError):
        check_is_fitted(fresh)
    # reading an unlearned estimator creates no state
    assert fresh.boundaries_.shape == (0,) and fresh.to_dict()["sketch"]["count"] == 0
    assert not hasattr(fresh, "sketch_")
    # fit == partial_fit over the same values; fit starts over
    assert fresh.fit(lognormal[:100]) is fresh
    assert fresh.to_dict() == s.to_dict()
    assert fresh.fit(lognormal[:10]).n_seen == 10
    both = StreamingAccelerationClasses(5, relative_error=0.02, exact_capacity=8)
    assert both.partial_fit(lognormal[:60]).partial_fit(lognormal[60:100]).to_dict() == s.to_dict()


def test_streaming_classes_reject_a_bad_value_without_learning_anything():
    s = StreamingAccelerationClasses()
    with pytest.raises(ConfigurationError, match="index 1"):
        s.partial_fit([1.0, -2.0])
    assert not hasattr(s, "sketch_")
    s.partial_fit([1.0, 2.0])
    with pytest.raises(ConfigurationError):
        s.fit([3.0, float("nan")])
    assert s.n_seen == 2  # fit checks before forgetting
    empty = StreamingAccelerationClasses()
    assert StreamingAccelerationClasses().merge(empty).n_seen == 0 and not hasattr(empty, "sketch_")
