"""The packaged rotation models are what `knowledge train-rotation` regenerates."""

import json
from importlib import resources

import numpy as np
import pytest

from integration.cli import main
from knowledge.rotation.classifier import RotationClassifier


@pytest.mark.parametrize("preset", ["default", "paper-vision"])
def test_packaged_model_is_regenerated_by_the_documented_command(tmp_path, preset, capsys):
    """The shipped model is what ``train-rotation`` makes of the generated demonstrations.

    The training windows (the features) come out bit for bit on any machine.
    The default codebook clusters the distinct window shapes at its resolution
    and comes out to 1e-6. The paper's (resolution 0) runs K-means over 1,095
    distinct windows for 64 centres, and the last bits of the distance sums
    differ with the CPU's vector width (scikit-learn's BLAS kernels): on
    another CPU Lloyd's iterations can settle in a neighbouring optimum. So
    for it the regenerated model must decide as the shipped one does: every
    probe sequence the same, and 90 % of sequences cut from its own training
    windows (96 % seen between the machine that made it and an AVX2 one).
    """
    out = tmp_path / f"rotation_{preset}.json"
    assert main(["train-rotation", "--preset", preset, "-o", str(out), "--json"]) == 0
    capsys.readouterr()
    fresh = json.loads(out.read_text())
    shipped = json.loads(resources.files("knowledge").joinpath(f"data/rotation_{preset}.json").read_text())
    assert fresh["params"] == shipped["params"]
    exact = ("codebook", "train_windows", "train_symbols") if preset == "default" else ("train_windows",)
    for key in exact:
        np.testing.assert_allclose(np.asarray(fresh[key], float), np.asarray(shipped[key], float),
                                   rtol=0, atol=1e-6, err_msg=key)
    model = RotationClassifier.load_packaged(preset)
    again = RotationClassifier.load(out)
    assert again.codebook_.shape == model.codebook_.shape
    rng = np.random.default_rng(0)
    probe = [rng.uniform(0, 0.6, size=(int(n), model.n_features_in_)) for n in rng.integers(5, 60, 20)]
    np.testing.assert_array_equal(model.predict(probe), again.predict(probe))
    windows = np.asarray(model.train_windows_)
    own = [windows[i:i + 20] for i in range(0, len(windows) - 20, 20)]
    assert np.mean(model.predict(own) == again.predict(own)) >= (1.0 if preset == "default" else 0.9)


@pytest.mark.parametrize("name", ["default", "paper-tracking", "paper-vision"])
def test_packaged_model_loads_unchanged(name):
    shipped = json.loads(resources.files("knowledge").joinpath(f"data/rotation_{name}.json").read_text())
    model = RotationClassifier.load_packaged(name)
    assert model.to_dict() == shipped  # every field read back exactly, none dropped or altered
    assert model.get_params() == shipped["params"]
    assert model.n_features_in_ == shipped["n_features_in"]
