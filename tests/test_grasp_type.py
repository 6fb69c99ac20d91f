"""The grasp type can come from the recording (CSV ``grasp`` column) as well as the scene."""

import json

import numpy as np

from integration.cli import main
from integration.readers.csv_log import read_csv_log, write_csv_log
from knowledge.pipeline.extraction import extract_features
from knowledge.pipeline.presets import get_preset
from knowledge.records.scene import ObjectSpec, Scene
from knowledge.segmentation import segment_recording
from knowledge.trajectories.recording import Recording, TrackedBody
from tests.conftest import make_trajectory, min_jerk


def _recording(grasp_label: str) -> Recording:
    t = np.arange(500) / 50.0
    s = np.clip((t - 2.0) / 6.0, 0, 1)
    x = 0.5 * min_jerk(s)
    z = 0.8 + 0.08 * np.sin(np.pi * s)
    tr = make_trajectory(np.c_[x, 0 * x, z], name="cup")
    held = (t >= 1.5) & (t <= 8.5)
    types = np.where(held, grasp_label, "")
    return Recording("test", {"cup": TrackedBody("cup", tr, held, types)})


def test_csv_grasp_column_round_trips(tmp_path):
    path = tmp_path / "log.csv"
    write_csv_log(path, _recording("handle"))
    assert path.read_text().splitlines()[0].endswith(",grasped,grasp")
    body = read_csv_log(path).bodies["cup"]
    assert set(body.grasp_type.tolist()) == {"", "handle"}
    np.testing.assert_array_equal(body.grasp_type != "", body.grasped)


def test_recording_grasp_wins_over_the_scene():
    scene = Scene(name="s", objects={"cup": ObjectSpec("cup", "side")})
    preset = get_preset("default")
    segments = segment_recording(_recording("handle"), scene, preset.segmentation)
    assert [s.grasp for s in segments] == ["handle"]
    assert extract_features(segments[0], preset, scene).grasp == "handle"
    plain = Recording("test", {"cup": TrackedBody("cup", _recording("x").bodies["cup"].trajectory,
                                                  _recording("x").bodies["cup"].grasped)})
    seg = segment_recording(plain, scene, preset.segmentation)[0]
    assert seg.grasp is None
    assert extract_features(seg, preset, scene).grasp == "side"


def test_analyze_reports_the_recorded_grasp(tmp_path, capsys):
    path = tmp_path / "log.csv"
    write_csv_log(path, _recording("power"))
    assert main(["analyze", str(path), "--json"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [a["grasp"] for a in lines] == ["power"]
