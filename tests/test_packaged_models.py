"""The packaged rotation models are what `knowledge train-rotation` regenerates."""

import json
from importlib import resources

import numpy as np
import pytest

from integration.cli import main
from knowledge.rotation.classifier import RotationClassifier


@pytest.mark.parametrize("preset", ["default", "paper-vision"])
def test_packaged_model_is_regenerated_by_the_documented_command(tmp_path, preset, capsys):
    out = tmp_path / f"rotation_{preset}.json"
    assert main(["train-rotation", "--preset", preset, "-o", str(out), "--json"]) == 0
    capsys.readouterr()
    fresh = json.loads(out.read_text())
    shipped = json.loads(resources.files("knowledge").joinpath(f"data/rotation_{preset}.json").read_text())
    assert fresh["params"] == shipped["params"]
    for key in ("codebook", "train_windows", "train_symbols"):
        np.testing.assert_allclose(np.asarray(fresh[key], float), np.asarray(shipped[key], float),
                                   rtol=0, atol=1e-6, err_msg=key)
    model = RotationClassifier.load_packaged(preset)
    again = RotationClassifier.load(out)
    rng = np.random.default_rng(0)
    probe = [rng.uniform(0, 0.6, size=(int(n), model.n_features_in_)) for n in rng.integers(5, 60, 20)]
    np.testing.assert_array_equal(model.predict(probe), again.predict(probe))


@pytest.mark.parametrize("name", ["default", "paper-tracking", "paper-vision"])
def test_packaged_model_loads_unchanged(name):
    shipped = json.loads(resources.files("knowledge").joinpath(f"data/rotation_{name}.json").read_text())
    model = RotationClassifier.load_packaged(name)
    assert model.to_dict() == shipped  # every field read back exactly, none dropped or altered
    assert model.get_params() == shipped["params"]
    assert model.n_features_in_ == shipped["n_features_in"]
