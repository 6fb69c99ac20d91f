"""Tests of the HMM rotation classifier (paper Sec. II-C-1-b, Eq. 1)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hmmlearn.hmm import CategoricalHMM
from scipy.stats import qmc
from sklearn.base import clone
from sklearn.exceptions import NotFittedError as SklearnNotFittedError
from sklearn.utils.validation import check_is_fitted

from knowledge.errors import ConfigurationError, KnowledgeError, NotFittedError, TrajectoryError
from knowledge.features.orientation import gravity_tilt_features
from knowledge.rotation.classifier import RotationClassifier, halton_points
from knowledge.trajectories import quaternion as quat
from knowledge.trajectories.trajectory import Trajectory

RATE_HZ = 50.0


def _action(rng: np.random.Generator, rotation: bool) -> np.ndarray:
    """Tilt features of a synthetic 3-6 s action with ~2 deg orientation noise.

    Every action turns about the vertical by up to 180 deg; a rotating one also
    tilts by 40-100 deg and back.
    """
    duration = rng.uniform(3.0, 6.0)
    t = np.arange(0.0, duration, 1.0 / RATE_HZ)
    phase = t / duration
    q = quat.from_axis_angle([0.0, 0.0, 1.0], rng.uniform(-math.pi, math.pi) * phase)
    if rotation:
        axis = np.array([*rng.normal(size=2), 0.0])
        amplitude = math.radians(rng.uniform(40.0, 100.0))
        q = quat.multiply(q, quat.from_axis_angle(axis, amplitude * np.sin(math.pi * phase) ** 2))
    noise = quat.from_axis_angle(rng.normal(size=(len(t), 3)), np.radians(rng.normal(0, 2.0, len(t))))
    q = quat.multiply(q, noise)
    return gravity_tilt_features(Trajectory(t, np.zeros((len(t), 3)), q))


def _dataset(seed: int, n: int) -> tuple[list[np.ndarray], np.ndarray]:
    rng = np.random.default_rng(seed)
    y = np.arange(n) % 2 == 1
    return [_action(rng, bool(label)) for label in y], y


@pytest.fixture(scope="module")
def data():
    train = _dataset(1, 30)
    test = _dataset(2, 20)
    return train, test


@pytest.fixture(scope="module")
def fitted(data):
    (x, y), _ = data
    return RotationClassifier(n_restarts=2, n_iter=50, random_state=0).fit(x, y)


def _hmmlearn(params: dict) -> CategoricalHMM:
    s, k = params["emissionprob"].shape
    m = CategoricalHMM(n_components=s, n_features=k)
    m.startprob_ = params["startprob"]
    m.transmat_ = params["transmat"]
    m.emissionprob_ = params["emissionprob"]
    return m


# ------------------------------------------------------------------- learning
def test_held_out_actions_are_classified_correctly(data, fitted):
    _, (x_test, y_test) = data
    np.testing.assert_array_equal(fitted.predict(x_test), y_test)
    assert fitted.score(x_test, y_test) == 1.0


def test_learned_attributes_have_the_documented_shapes(data, fitted):
    (x, _), _ = data
    n = sum(len(s) for s in x)
    k = fitted.n_symbols_
    assert k == 64
    assert fitted.codebook_.shape == (k, 3)
    assert fitted.train_windows_.shape == (n, 3)
    assert fitted.train_symbols_.shape == (n,)
    assert fitted.n_features_in_ == 3
    for label in (False, True):
        p = fitted.models_[label]
        assert p["startprob"].shape == (10,)
        assert p["transmat"].shape == (10, 10)
        assert p["emissionprob"].shape == (10, k)
        np.testing.assert_allclose(p["transmat"].sum(axis=1), 1.0)
        np.testing.assert_allclose(p["emissionprob"].sum(axis=1), 1.0)
        assert p["emissionprob"].min() >= 1e-3 / k * (1 - 1e-9)  # the emission floor


def test_decision_function_predict_and_log_likelihoods_agree(data, fitted):
    _, (x_test, _) = data
    ll = fitted.log_likelihoods(x_test)
    assert ll.shape == (len(x_test), 2)
    dec = fitted.decision_function(x_test)
    np.testing.assert_allclose(dec, ll[:, 1] - ll[:, 0])
    np.testing.assert_array_equal(fitted.predict(x_test), ll[:, 1] > ll[:, 0])


def test_numpy_log_likelihood_equals_hmmlearn_score(data, fitted):
    _, (x_test, _) = data
    for x in x_test[:4]:
        symbols = fitted.assign_symbols(x).reshape(-1, 1)
        ll = fitted.log_likelihoods([x])[0]
        for column, label in enumerate((False, True)):
            want = _hmmlearn(fitted.models_[label]).score(symbols)
            assert abs(ll[column] - want) < 1e-8


@pytest.mark.parametrize("length", [1, 2, 3, 4, 5, 16, 17, 1000])
def test_forward_matches_hmmlearn_for_any_length(fitted, length):
    rng = np.random.default_rng(length)
    symbols = rng.integers(0, fitted.n_symbols_, length)
    ll = RotationClassifier._forward(fitted._start, fitted._emis, fitted._step, symbols)
    for column, label in enumerate((False, True)):
        want = _hmmlearn(fitted.models_[label]).score(symbols.reshape(-1, 1))
        assert abs(ll[column] - want) < 1e-8 * max(1.0, abs(want))


def test_forward_survives_tiny_and_zero_probabilities():
    start = np.array([[0.5, 0.5]])
    trans = np.array([[[0.9, 0.1], [0.2, 0.8]]])
    emis = np.array([[[1e-80, 1.0 - 1e-80, 0.0], [1e-80, 1.0 - 1e-80, 0.0]]])  # (1, S, K)
    step = RotationClassifier._step_matrices(trans, emis)
    # symbol 0 has probability 1e-80 in every state: log P = n log(1e-80), whatever the path
    ll = RotationClassifier._forward(start, emis, step, np.zeros(200, dtype=int))
    np.testing.assert_allclose(ll, 200 * math.log(1e-80), rtol=1e-12)
    # symbol 2 is impossible in every state
    ll = RotationClassifier._forward(start, emis, step, np.array([1, 1, 2, 1, 1]))
    assert ll[0] == -np.inf


def test_symbol_unseen_in_a_class_gives_a_finite_log_likelihood(data, fitted):
    (x, y), (x_test, y_test) = data
    bounds = np.cumsum([0] + [len(s) for s in x])
    seen_without_rotation = set(np.concatenate(
        [fitted.train_symbols_[bounds[i]:bounds[i + 1]] for i in np.flatnonzero(~y)]).tolist())
    rotating = x_test[int(np.flatnonzero(y_test)[0])]
    symbols = set(fitted.assign_symbols(rotating).tolist())
    assert symbols - seen_without_rotation  # precondition: some symbol never seen without rotation
    ll = fitted.log_likelihoods([rotating])[0]
    assert np.isfinite(ll).all()
    assert ll[1] > ll[0]


def test_knn_assignment_matches_a_plain_float64_vote(data, fitted):
    _, (x_test, _) = data
    w, labels = fitted.train_windows_, fitted.train_symbols_
    for x in x_test[:5]:
        d2 = ((x[:, None, :] - w[None, :, :]) ** 2).sum(axis=2)
        nn = labels[np.argsort(d2, axis=1, kind="stable")[:, :3]]
        want = [max(r, key=lambda s, r=r: (r.count(s), -r.index(s))) for r in nn.tolist()]
        np.testing.assert_array_equal(fitted.assign_symbols(x), want)


def _tiny_model(windows, symbols, n_neighbors=3) -> RotationClassifier:
    """A hand-made 1-D model: 2 states, K symbols, the given labelled windows."""
    k = max(symbols) + 1
    uniform = {"startprob": [0.5, 0.5], "transmat": [[0.5, 0.5], [0.5, 0.5]],
               "emissionprob": [[1.0 / k] * k] * 2}
    return RotationClassifier.from_dict({
        "format": "knowledge.rotation_classifier", "version": 1,
        "params": {"n_symbols": k, "n_neighbors": n_neighbors, "n_states": 2},
        "n_features_in": 1, "n_symbols": k,
        "codebook": [[float(i)] for i in range(k)],
        "train_windows": [[v] for v in windows], "train_symbols": list(symbols),
        "models": {"no_rotation": uniform, "rotation": uniform},
    })


def test_knn_majority_vote_and_tie_goes_to_the_nearest():
    model = _tiny_model([0.0, 1.0, 1.1, 5.0, 6.0, 7.0], [0, 1, 1, 2, 3, 4])
    # 0.4: neighbours 0.0 (0), 1.0 (1), 1.1 (1) -> majority 1 although 0 is nearest
    # 6.2: neighbours 6.0 (3), 7.0 (4), 5.0 (2) -> all differ -> nearest, 3
    np.testing.assert_array_equal(model.assign_symbols(np.array([[0.4], [6.2]])), [1, 3])
    five = _tiny_model([0.0, 1.0, 1.1, 2.0, 2.1], [0, 1, 2, 1, 2], n_neighbors=5)
    # votes 1: two, 2: two, 0: one -> tie between 1 and 2, 1 (at 1.0) is nearer to 0.9
    np.testing.assert_array_equal(five.assign_symbols(np.array([[0.9]])), [1])


@pytest.mark.parametrize("k", [1, 5, 9])
def test_knn_vote_for_other_k_matches_a_plain_vote(k):
    rng = np.random.default_rng(k)
    windows = np.round(rng.random(40), 6)
    symbols = rng.integers(0, 4, 40)
    symbols[:4] = np.arange(4)  # every symbol present
    model = _tiny_model(windows.tolist(), symbols.tolist(), n_neighbors=k)
    queries = rng.random(25)
    order = np.argsort(np.abs(queries[:, None] - windows[None, :]), axis=1, kind="stable")[:, :k]
    want = [max(r, key=lambda s, r=r: (r.count(s), -r.index(s))) for r in symbols[order].tolist()]
    np.testing.assert_array_equal(model.assign_symbols(queries[:, None]), want)


# -------------------------------------------------------------- construction
def test_fixed_initial_centres_are_the_halton_points():
    pts = halton_points(4, 2)
    np.testing.assert_allclose(pts, [[1 / 2, 1 / 3], [1 / 4, 2 / 3], [3 / 4, 1 / 9], [1 / 8, 4 / 9]])
    big = halton_points(64, 3)
    assert big.min() > 0 and big.max() < 1 and len(np.unique(big, axis=0)) == 64


@pytest.mark.parametrize(("n", "d"), [(1, 1), (4, 2), (64, 3), (65, 7), (200, 12)])
def test_halton_points_are_scipys_unscrambled_halton_without_the_origin(n, d):
    reference = qmc.Halton(d, scramble=False).random(n + 1)
    np.testing.assert_array_equal(reference[0], np.zeros(d))  # scipy starts at the origin ...
    np.testing.assert_allclose(halton_points(n, d), reference[1:], rtol=0, atol=1e-15)  # ... we skip it
    skipped = qmc.Halton(d, scramble=False)
    skipped.fast_forward(1)
    np.testing.assert_allclose(halton_points(n, d), skipped.random(n), rtol=0, atol=1e-15)


def test_same_random_state_gives_identical_models(data):
    (x, y), _ = data
    a = RotationClassifier(n_symbols=16, n_restarts=2, n_iter=20, random_state=5).fit(x, y)
    b = RotationClassifier(n_symbols=16, n_restarts=2, n_iter=20, random_state=5).fit(x, y)
    assert a.to_dict() == b.to_dict()


def test_codebook_shrinks_to_the_distinct_windows():
    x = [np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.0]]), np.array([[0.9, 0.9], [0.8, 0.9]])]
    clf = RotationClassifier(n_iter=5, n_restarts=1).fit(x, [False, True])
    assert clf.n_symbols_ == 4
    assert clf.codebook_.shape == (4, 2)
    assert clf.models_[True]["emissionprob"].shape == (10, 4)
    assert clf.n_symbols == 64  # the hyper-parameter stays untouched


def test_estimator_contract(data):
    (x, y), _ = data
    clf = RotationClassifier(n_symbols=8, n_states=3, n_restarts=1, n_iter=5)
    assert clf.get_params()["n_symbols"] == 8
    assert not hasattr(clf, "models_")
    assert clf.fit(x, y) is clf
    fresh = clone(clf)
    assert fresh.get_params() == clf.get_params() and not hasattr(fresh, "models_")


def test_a_class_without_training_sequences_is_a_configuration_error(data):
    (x, _), _ = data
    with pytest.raises(ConfigurationError, match="rotation=True"):
        RotationClassifier().fit(x[:4], [False] * 4)
    with pytest.raises(ConfigurationError, match="one label per sequence"):
        RotationClassifier().fit(x[:4], [False, True])


def test_bad_hyper_parameters_are_rejected_at_fit(data):
    (x, y), _ = data
    with pytest.raises(ConfigurationError, match="n_states"):
        RotationClassifier(n_states=0).fit(x, y)
    with pytest.raises(ConfigurationError, match="emission_floor"):
        RotationClassifier(emission_floor=1.5).fit(x, y)


def test_not_fitted_raises():
    clf = RotationClassifier()
    seq = [np.zeros((3, 3))]
    for call in (lambda: clf.predict(seq), lambda: clf.log_likelihoods(seq),
                 lambda: clf.decision_function(seq), clf.to_dict):
        with pytest.raises(NotFittedError):
            call()


def test_not_fitted_error_is_also_scikit_learns():
    mro = NotFittedError.__mro__
    for base in (KnowledgeError, SklearnNotFittedError, ValueError, AttributeError):
        assert base in mro
    assert mro.index(KnowledgeError) < mro.index(SklearnNotFittedError) < mro.index(ValueError)
    clf = RotationClassifier()
    for caught in (SklearnNotFittedError, KnowledgeError, ValueError, AttributeError):
        with pytest.raises(caught, match="not fitted"):
            clf.predict([np.zeros((3, 3))])
    assert not hasattr(clf, "models_")
    with pytest.raises(SklearnNotFittedError):
        check_is_fitted(clf)


def test_the_error_module_imports_scikit_learn_only_for_not_fitted_error():
    code = ("import sys; from knowledge.errors import KnowledgeError, ConfigurationError; "
            "assert 'sklearn' not in sys.modules; from knowledge import NotFittedError as a; "
            "from knowledge.errors import NotFittedError as b; import sklearn.exceptions as e; "
            "assert a is b and issubclass(a, e.NotFittedError); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_malformed_sequences_are_rejected_naming_the_sequence(fitted):
    with pytest.raises(TrajectoryError, match="sequence 1"):
        fitted.predict([np.zeros((4, 3)), np.zeros((4, 2))])
    with pytest.raises(TrajectoryError, match="window 2"):
        fitted.predict([np.array([[0, 0, 0], [0, 0, 0], [np.nan, 0, 0]])])
    with pytest.raises(TrajectoryError, match="list of feature sequences"):
        fitted.predict(np.zeros((4, 3)))


# ------------------------------------------------------------- serialisation
def test_json_round_trip_predicts_identically(data, fitted, tmp_path):
    _, (x_test, _) = data
    path = tmp_path / "rotation.json"
    fitted.save(path)
    loaded = RotationClassifier.load(path)
    np.testing.assert_array_equal(loaded.log_likelihoods(x_test), fitted.log_likelihoods(x_test))
    np.testing.assert_array_equal(loaded.predict(x_test), fitted.predict(x_test))
    assert loaded.to_dict() == fitted.to_dict()
    assert json.loads(path.read_text())["format"] == "knowledge.rotation_classifier"


def test_from_dict_rejects_a_wrong_shaped_matrix_naming_the_field(fitted):
    d = json.loads(json.dumps(fitted.to_dict()))
    d["models"]["rotation"]["transmat"] = [row[:-1] for row in d["models"]["rotation"]["transmat"]]
    with pytest.raises(ConfigurationError, match=r"models\.rotation\.transmat.*shape \(10, 10\)"):
        RotationClassifier.from_dict(d)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("version", 99, "version"),
        ("train_symbols", [0], "train_symbols"),
        ("codebook", [[0.0, 0.0]], "codebook"),
        ("params", {"n_symbols": 64, "colour": "red"}, "params.colour"),
    ],
)
def test_from_dict_rejects_bad_fields(fitted, field, value, match):
    d = json.loads(json.dumps(fitted.to_dict()))
    d[field] = value
    with pytest.raises(ConfigurationError, match=match):
        RotationClassifier.from_dict(d)


def test_from_dict_rejects_rows_that_are_not_distributions(fitted):
    d = json.loads(json.dumps(fitted.to_dict()))
    d["models"]["no_rotation"]["emissionprob"][0][0] += 0.5
    with pytest.raises(ConfigurationError, match=r"models\.no_rotation\.emissionprob"):
        RotationClassifier.from_dict(d)


def test_load_reports_missing_and_broken_files(tmp_path):
    with pytest.raises(ConfigurationError, match="not found"):
        RotationClassifier.load(tmp_path / "nope.json")
    broken = tmp_path / "broken.json"
    broken.write_text('{"format":\n  oops}')
    with pytest.raises(ConfigurationError, match="line 2"):
        RotationClassifier.load(broken)


def test_missing_packaged_model_names_the_regenerating_command():
    with pytest.raises(ConfigurationError, match="knowledge train-rotation"):
        RotationClassifier.load_packaged("no-such-model")
    with pytest.raises(ConfigurationError, match="name"):
        RotationClassifier.load_packaged("../secrets")
