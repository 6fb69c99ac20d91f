import numpy as np
import pytest

from integration.scene_file import load_scene, scene_to_dict
from knowledge.errors import RecordingError

GOOD = """\
scene: kitchen-1
gravity: [0, 0, -1]
surfaces:
  - {name: table, center: [0, 0, 0.75], normal: [0, 0, 1], size: [1.6, 1.0]}
objects:
  cup-7: {class: cup, grasp: handle}
  spoon: {class: spoon}
hands: [HandLeft, HandRight]
"""


def test_reads_every_field(tmp_path):
    f = tmp_path / "scene.yaml"
    f.write_text(GOOD)
    s = load_scene(f)
    assert s.name == "kitchen-1"
    assert s.surfaces[0].name == "table"
    np.testing.assert_allclose(s.surfaces[0].size, [1.6, 1.0])
    assert s.objects["cup-7"].grasp == "handle"
    assert s.objects["spoon"].class_name == "spoon"
    assert s.hands == ("HandLeft", "HandRight")
    assert not s.is_object("HandLeft") and s.is_object("cup-7") and not s.is_object("stranger")


@pytest.mark.parametrize(
    "text, fragment, line",
    [
        ("gravity: [0, 0, -1]\n", "scene", None),
        ("scene: k\nsurfaces:\n  - {name: t, center: [0, 0], normal: [0, 0, 1]}\n", "surfaces[0].center", 3),
        ("scene: k\nsurfaces:\n  - name: t\n    center: [0, 0, 1]\n    size: [1, -2]\n", "surfaces[0].size", 5),
        ("scene: k\ngravity: [0, 0, 0]\n", "gravity", 2),
        ("scene: k\nobjects:\n  cup: {klass: cup}\n", "objects.cup.klass", 3),
        ("scene: k\nfloor: 3\n", "floor", 2),
        ("scene: k\nsurfaces: [\n", "invalid YAML", None),
        ("scene: k\nrobot: {base: [0, 0], yaw_deg: 0}\n", "robot.base: expected 3 finite numbers", 2),
        ("scene: k\nrobot:\n  base: [0, 0, 0, 1]\n", "robot.base: expected 3 finite numbers", 3),
        ("scene: k\nrobot:\n  base: [0, x, 0.7]\n", "got [0, 'x', 0.7]", 3),
        ("scene: k\nrobot:\n  base: [0, .nan, 0.7]\n", "robot.base", 3),
        ("scene: k\nrobot:\n  base: [0, 0, 0.7]\n  yaw_deg: ninety\n",
         "robot.yaw_deg: expected a finite number of degrees, got 'ninety'", 4),
        ("scene: k\nrobot:\n  base: [0, 0, 0.7]\n  yaw_deg: true\n", "robot.yaw_deg", 4),
        ("scene: k\nrobot:\n  base: [0, 0, 0.7]\n  yaw: 90\n",
         "robot.yaw: unknown key; expected base, yaw_deg", 4),
        ("scene: k\nrobot:\n  yaw_deg: 90\n", "robot: required: base", 3),
        ("scene: k\nrobot: [0, 0, 0.7]\n", "robot: expected a mapping", 2),
    ],
)
def test_bad_scene_names_file_line_and_key(tmp_path, text, fragment, line):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(RecordingError) as err:
        load_scene(f)
    msg = str(err.value)
    assert "bad.yaml" in msg and fragment in msg
    if line is not None:
        assert f"line {line}" in msg


def test_round_trip_through_dict(tmp_path):
    import yaml

    f = tmp_path / "scene.yaml"
    f.write_text(GOOD)
    s = load_scene(f)
    g = tmp_path / "again.yaml"
    g.write_text(yaml.safe_dump(scene_to_dict(s)))
    s2 = load_scene(g)
    assert s2.objects == s.objects and s2.hands == s.hands
    np.testing.assert_allclose(s2.surfaces[0].center, s.surfaces[0].center)


def test_robot_base_is_read_in_metres_and_degrees(tmp_path):
    import math

    f = tmp_path / "scene.yaml"
    f.write_text(GOOD + "robot: {base: [0.1, -0.62, 0.75], yaw_deg: 90}\n")
    r = load_scene(f).robot_base
    np.testing.assert_allclose(r.position, [0.1, -0.62, 0.75])
    assert r.yaw_rad == pytest.approx(math.pi / 2) and r.yaw_deg == pytest.approx(90.0)
    f.write_text("scene: k\nrobot:\n  base: [1, 2, 0]\n")  # yaw optional: facing +x
    assert load_scene(f).robot_base.yaw_rad == 0.0
    f.write_text(GOOD)  # no robot: the simulation's default placement
    assert load_scene(f).robot_base is None
    assert "robot" not in scene_to_dict(load_scene(f))


def test_robot_base_round_trips_through_dict(tmp_path):
    import yaml

    f = tmp_path / "scene.yaml"
    f.write_text(GOOD + "robot: {base: [0.1, -0.62, 0.75], yaw_deg: -37.5}\n")
    s = load_scene(f)
    d = scene_to_dict(s)
    assert d["robot"] == {"base": [0.1, -0.62, 0.75], "yaw_deg": pytest.approx(-37.5)}
    g = tmp_path / "again.yaml"
    g.write_text(yaml.safe_dump(d, sort_keys=False))
    s2 = load_scene(g)
    np.testing.assert_allclose(s2.robot_base.position, s.robot_base.position)
    assert s2.robot_base.yaw_rad == pytest.approx(s.robot_base.yaw_rad, abs=1e-12)
    again = scene_to_dict(s2)
    assert again["robot"]["base"] == d["robot"]["base"]
    assert again["robot"]["yaw_deg"] == pytest.approx(d["robot"]["yaw_deg"], abs=1e-9)
    assert {k: v for k, v in again.items() if k != "robot"} == \
        {k: v for k, v in d.items() if k != "robot"}


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(RecordingError, match="nope.yaml"):
        load_scene(tmp_path / "nope.yaml")


@pytest.mark.parametrize("name", ["kitchen-1", "1", "a.b_c-d", "K" * 100, "lab.2024-05"])
def test_scene_names_that_are_file_names_are_read(tmp_path, name):
    f = tmp_path / "scene.yaml"
    f.write_text(f"# a comment\nscene: {name}\n")
    assert load_scene(f).name == name


@pytest.mark.parametrize("name", ["kitchen/1", "../../escaped", "/tmp/elsewhere/evil", "..", ".",
                                  "-rf", "_x", "K" * 101, "küche", "a b", "a\\b"])
def test_a_scene_name_that_is_no_file_name_names_its_line(tmp_path, name):
    f = tmp_path / "scene.yaml"
    f.write_text(f"# a comment\nscene: '{name}'\n")
    with pytest.raises(RecordingError) as err:
        load_scene(f)
    assert str(err.value) == (
        f"{f}, line 2: scene: {name!r} is not a valid scene name (up to 100 letters, digits, '.', "
        "'_', '-', the first a letter or digit; no '/')")


def test_values_in_messages_are_shown_plainly(tmp_path):
    f = tmp_path / "scene.yaml"
    f.write_text("scene: k\nsurfaces:\n  - {name: t, center: [0.5, 2020-01-01, 1.0e+3], size: [1, 2]}\n")
    with pytest.raises(RecordingError, match=r"got \[0\.5, '2020-01-01', 1000\.0\]$"):
        load_scene(f)
