"""Commands import what they use (issue 7), and the estimators keep scikit-learn's contract.

The inference path -- read, segment, extract, classify with a packaged rotation
model, learn online Location Areas and acceleration classes -- imports neither
scikit-learn, scipy nor hmmlearn; training does, where it runs. The package's
estimators derive from :class:`knowledge.estimator.Estimator` instead of
``sklearn.base.BaseEstimator``; here each is held against ``BaseEstimator``.
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml
from sklearn.base import BaseEstimator, clone, is_classifier
from sklearn.base import ClassifierMixin as SklearnClassifierMixin
from sklearn.base import ClusterMixin as SklearnClusterMixin
from sklearn.exceptions import NotFittedError as SklearnNotFittedError
from sklearn.utils.validation import check_is_fitted

import knowledge
from integration.demonstrations import continuous_log, continuous_log_scene
from integration.readers.csv_log import write_csv_log
from integration.scene_file import scene_to_dict
from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.acceleration_classes.streaming import StreamingAccelerationClasses
from knowledge.areas.batch import LocationAreaModel
from knowledge.areas.online import OnlineLocationAreas
from knowledge.errors import ConfigurationError, NotFittedError
from knowledge.estimator import Estimator
from knowledge.features.orientation import PerObjectAngleScale
from knowledge.rotation.classifier import RotationClassifier

#: What the inference path must not import.
HEAVY = ("sklearn", "scipy", "hmmlearn")
#: The modules of the commands that analyse and replay (the brief of issue 7).
INFERENCE_MODULES = ("integration.cli.analysis_commands", "integration.replay", "working_memory.store",
                     "knowledge.pipeline.analysis", "knowledge.rotation.classifier",
                     "knowledge.areas.online", "knowledge.acceleration_classes")


def _run(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one JSON object as its last line."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                         text=True, check=False, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


HEAVY_LOADED = f"sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))"


@pytest.fixture(scope="module")
def small_log(tmp_path_factory):
    """A generated 90 s log of two objects, and its scene file."""
    folder = tmp_path_factory.mktemp("import-cost")
    rec, truth = continuous_log(3, 2, 90.0, with_grasp_flag=True)
    log, scene = folder / "log.csv", folder / "scene.yaml"
    write_csv_log(log, rec)
    scene.write_text(yaml.safe_dump(scene_to_dict(continuous_log_scene(2)), sort_keys=False))
    assert truth, "the generated log must hold actions"
    return log, scene, len(truth)


# ------------------------------------------------------------------ imports
def test_classifying_and_learning_online_imports_neither_scikit_learn_scipy_nor_hmmlearn(small_log):
    log, scene, n_truth = small_log
    got = _run(f"""
        import json, sys
        import {", ".join(INFERENCE_MODULES)}
        after_imports = {HEAVY_LOADED}
        from integration.readers import read_recording
        from integration.scene_file import load_scene
        from knowledge.maps.scene_knowledge import SceneKnowledge
        from knowledge.pipeline.analysis import analyze_segments
        from knowledge.pipeline.presets import get_preset
        from knowledge.rotation.classifier import RotationClassifier
        from knowledge.segmentation import segment_recording
        preset, scene = get_preset("default"), load_scene({str(scene)!r})
        model = RotationClassifier.load_packaged("default")
        analysis = analyze_segments(segment_recording(read_recording({str(log)!r}), scene,
                                                      preset.segmentation), preset, model, scene)
        k = analysis.knowledge
        print(json.dumps({{"after_imports": after_imports, "heavy": {HEAVY_LOADED},
                          "pandas": "pandas" in sys.modules,
                          "knowledge": isinstance(k, SceneKnowledge),
                          "actions": len(analysis.records),
                          "learned": sum(k.actions_of(name) for name in k.containers),
                          "areas": len(k.areas.areas_), "seen": k.acceleration.n_seen,
                          "classes": [r.acceleration_class for r in analysis.records]}}))
    """)
    assert got["after_imports"] == [] and got["heavy"] == []
    assert got["pandas"]  # the CSV reader's C parser: allowed, and it brings no scipy
    assert got["knowledge"] and got["actions"] == n_truth
    assert got["learned"] == got["actions"] == got["seen"]
    assert got["areas"] >= 2 and all(c in (1, 2, 3) for c in got["classes"])


def test_knowledge_analyze_imports_neither_scikit_learn_scipy_nor_hmmlearn(small_log):
    log, scene, n_truth = small_log
    got = _run(f"""
        import contextlib, io, json, sys
        from integration.cli import main
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            rc = main(["analyze", {str(log)!r}, "--scene", {str(scene)!r}, "--json"])
        print(json.dumps({{"rc": rc, "lines": len(out.getvalue().splitlines()), "heavy": {HEAVY_LOADED},
                          "store": "sqlalchemy" in sys.modules}}))
    """)
    # analyze stores nothing: the Working Memory's SQLAlchemy is not imported either.
    assert got == {"rc": 0, "lines": n_truth, "heavy": [], "store": False}


def test_training_imports_what_it_runs():
    """Not vacuous: fitting does load the libraries (so the tests above could fail)."""
    got = _run(f"""
        import json, sys
        import numpy as np
        from knowledge.areas.batch import LocationAreaModel
        from knowledge.rotation.classifier import RotationClassifier
        before = {HEAVY_LOADED}
        LocationAreaModel().fit(np.array([[0.0, 0, 0], [0.01, 0, 0], [1.0, 0, 0]]))
        areas = {HEAVY_LOADED}
        rng = np.random.default_rng(0)
        seqs = [rng.uniform(0, 1, (12, 3)) for _ in range(6)]
        RotationClassifier(n_symbols=4, n_states=2, n_restarts=1, n_iter=3).fit(seqs, [0, 1] * 3)
        print(json.dumps({{"before": before, "areas": areas, "rotation": {HEAVY_LOADED}}}))
    """)
    assert got["before"] == []
    assert "sklearn" in got["areas"]
    assert {"sklearn", "hmmlearn"} <= set(got["rotation"])


def test_not_fitted_error_is_made_when_raised():
    got = _run(f"""
        import json, sys
        from knowledge.acceleration_classes.streaming import StreamingAccelerationClasses
        import knowledge.errors
        before = {HEAVY_LOADED}
        try:
            StreamingAccelerationClasses().predict(1.0)
        except Exception as exc:
            caught = exc
        import sklearn.exceptions
        print(json.dumps({{"before": before, "after": {HEAVY_LOADED},
                          "ours": type(caught) is knowledge.errors.NotFittedError,
                          "sklearn": isinstance(caught, sklearn.exceptions.NotFittedError)}}))
    """)
    assert got["before"] == [] and "sklearn" in got["after"]
    assert got["ours"] and got["sklearn"]


# ------------------------------------------------------- estimator contract
def _values(n: int = 40) -> np.ndarray:
    return np.random.default_rng(0).lognormal(0.0, 0.5, n)


def _points() -> np.ndarray:
    rng = np.random.default_rng(1)
    return np.array([[0, 0, 0.8], [0.5, 0, 0.8]])[np.arange(40) % 2] + rng.normal(0, 0.01, (40, 3))


def _sequences() -> tuple[list[np.ndarray], list[bool]]:
    rng = np.random.default_rng(2)
    y = [bool(i % 2) for i in range(8)]
    return [rng.uniform(0, 0.5 + 0.5 * r, (int(rng.integers(6, 15)), 3)) for r in y], y


#: Every estimator of the package: (an instance with hyper-parameters off their defaults,
#: other values to set, fit).
CASES = {
    AccelerationClasses: (lambda: AccelerationClasses(n_classes=4), {"n_classes": 2},
                          lambda m: m.fit(_values())),
    StreamingAccelerationClasses: (
        lambda: StreamingAccelerationClasses(5, 0.02, exact_capacity=8),
        {"n_classes": 2, "exact_capacity": 0}, lambda m: m.fit(_values())),
    OnlineLocationAreas: (lambda: OnlineLocationAreas(split_window_size=8, metric="euclidean", seed=3),
                          {"n_sigma": 2.0, "seed": 0}, lambda m: m.fit(_points())),
    LocationAreaModel: (lambda: LocationAreaModel(cluster_distance_m=0.2, min_count=2),
                        {"fuse_distance_m": 0.05}, lambda m: m.fit(_points())),
    RotationClassifier: (lambda: RotationClassifier(n_symbols=8, n_states=3, n_restarts=1, n_iter=5),
                         {"n_neighbors": 1, "random_state": None}, lambda m: m.fit(*_sequences())),
    PerObjectAngleScale: (PerObjectAngleScale, {},
                          lambda m: m.fit(_sequences()[0], ["cup", "vase"] * 4)),
}


def _all_estimators() -> set[type]:
    for info in pkgutil.walk_packages(knowledge.__path__, "knowledge."):
        importlib.import_module(info.name)
    found, todo = set(), [Estimator]
    while todo:
        for sub in todo.pop().__subclasses__():
            if sub.__module__.startswith("knowledge.") and sub not in found:
                found.add(sub)
                todo.append(sub)
    return found


def _reference(cls: type) -> type:
    """A scikit-learn estimator with ``cls``'s constructor and estimator type."""
    mixin = {"classifier": (SklearnClassifierMixin,), "clusterer": (SklearnClusterMixin,)}.get(
        cls._estimator_type, ())
    return type(cls.__name__, (*mixin, BaseEstimator), {"__init__": cls.__init__})


def test_every_estimator_of_the_package_is_held_against_scikit_learn():
    assert _all_estimators() == set(CASES)
    for cls in CASES:
        assert not issubclass(cls, BaseEstimator)


@pytest.mark.parametrize("cls", list(CASES), ids=lambda c: c.__name__)
def test_params_clone_and_fitted_state_as_base_estimator(cls):
    make, other, fit = CASES[cls]
    m = make()
    # BaseEstimator.get_params(m) asks m for its parameter names: scikit-learn's own names too
    assert cls._get_param_names() == BaseEstimator._get_param_names.__func__(cls)
    for deep in (True, False):
        assert m.get_params(deep=deep) == BaseEstimator.get_params(m, deep=deep)
    assert m.get_params() == _reference(cls)(**m.get_params()).get_params()
    with pytest.raises(SklearnNotFittedError):
        check_is_fitted(m)
    assert fit(m) is m
    check_is_fitted(m)
    fresh = clone(m)
    assert type(fresh) is cls and fresh is not m
    assert fresh.get_params() == m.get_params()
    with pytest.raises(SklearnNotFittedError):
        check_is_fitted(fresh)
    # set_params round-trips, and refuses an unknown name as BaseEstimator does
    before = m.get_params()
    assert m.set_params(**other) is m
    assert m.get_params() == {**before, **other}
    m.set_params(**before)
    assert m.get_params() == before
    with pytest.raises(ValueError, match="Invalid parameter 'bogus'") as ours:
        m.set_params(bogus=1)
    assert isinstance(ours.value, ConfigurationError)
    with pytest.raises(ValueError, match="Invalid parameter 'bogus'"):
        BaseEstimator.set_params(m, bogus=1)


@pytest.mark.parametrize("cls", list(CASES), ids=lambda c: c.__name__)
def test_repr_and_tags_as_base_estimator(cls):
    get_tags = pytest.importorskip("sklearn.utils").__dict__.get("get_tags")  # scikit-learn >= 1.6
    m = CASES[cls][0]()
    ref = _reference(cls)(**m.get_params())
    if type(m).__repr__ is Estimator.__repr__:
        assert repr(m) == repr(ref)
        assert repr(cls()) == repr(_reference(cls)()) == f"{cls.__name__}()"
    if get_tags is not None:
        assert get_tags(m) == get_tags(ref)
    assert is_classifier(m) == (cls is RotationClassifier)


def test_classifier_score_and_clusterer_fit_predict():
    seqs, y = _sequences()
    clf = CASES[RotationClassifier][0]().fit(seqs, y)
    assert clf.score(seqs, y) == pytest.approx(np.mean(clf.predict(seqs) == np.asarray(y)))
    pts = _points()
    labels = LocationAreaModel().fit_predict(pts)
    np.testing.assert_array_equal(labels, LocationAreaModel().fit(pts).labels_)
    assert sorted(set(labels.tolist())) == [0, 1]


class _Inner(Estimator):
    def __init__(self, a=1, b="x"):
        self.a = a
        self.b = b


class _Outer(Estimator):
    def __init__(self, inner=None, k=float("nan"), *, flag=False):
        self.inner = inner
        self.k = k
        self.flag = flag


def test_nested_parameters_and_constructor_rules_as_base_estimator():
    o = _Outer(_Inner(a=2), k=0.5)
    assert o.get_params() == BaseEstimator.get_params(o)
    assert set(o.get_params()) == {"inner", "inner__a", "inner__b", "k", "flag"}
    assert o.set_params(inner__b="y", flag=True) is o and o.inner.b == "y" and o.flag
    ref = _reference(_Outer)
    assert repr(_Outer(k=float("nan"))) == repr(ref(k=float("nan"))) == "_Outer()"  # nan is its default
    assert repr(o) == repr(ref(**o.get_params(deep=False))) == "_Outer(flag=True, inner=_Inner(a=2, b='y'), k=0.5)"

    class _Varargs(Estimator):
        def __init__(self, *args):
            self.args = args

    with pytest.raises(RuntimeError, match="no \\*args"):
        _Varargs().get_params()
    with pytest.raises(RuntimeError, match="varargs"):
        BaseEstimator._get_param_names.__func__(_Varargs)


def test_not_fitted_error_of_every_estimator_is_also_scikit_learns():
    calls = [lambda: AccelerationClasses().predict([1.0]),
             lambda: StreamingAccelerationClasses().predict(1.0),
             lambda: LocationAreaModel().predict([[0, 0, 0]]),
             lambda: RotationClassifier().predict([np.zeros((3, 3))]),
             lambda: PerObjectAngleScale().scale_for("cup")]
    for call in calls:
        with pytest.raises(NotFittedError) as info:
            call()
        assert isinstance(info.value, SklearnNotFittedError)
