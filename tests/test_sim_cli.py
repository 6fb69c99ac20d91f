"""``knowledge plan`` (issue 11, section 2) on the demo's memory, and the robot's traces analysed."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from integration.cli import main
from integration.cli.analysis_commands import write_protocol_recordings
from integration.demonstrations.protocols import TRACKING_PLACES
from integration.experiment import PROTOCOLS, protocol_scene
from integration.replay import replay
from integration.sim.measurement import filtered_peak_acceleration, write_trace
from knowledge.pipeline.presets import get_preset
from knowledge.records.action import ActionRecord
from knowledge.records.scene import Scene
from knowledge.rotation.classifier import RotationClassifier
from knowledge.trajectories.trajectory import Trajectory
from tests.test_sim_planner import SCENE, answer, run
from working_memory.store import ObservedAction, WorkingMemory

KEYS = ["scene", "object", "planner", "mode", "target_area", "max_acceleration_limit",
        "allow_rotation", "peak_acceleration", "max_tilt_deg", "contact_lost", "dropped",
        "final_position", "in_target", "success", "revision",
        "moved"]  # the contract, then this project's extension (docs/json.md)

SCENE_YAML = """scene: tracking-lab
surfaces:
  - {name: table, center: [0.0, 0.0, 0.75], normal: [0, 0, 1], size: [1.6, 1.0]}
  - {name: box, center: [-0.45, 0.15, 0.88], normal: [0, 0, 1], size: [0.3, 0.25]}
objects:
  cup: {class: cup, grasp: handle}
  plate: {class: plate, grasp: rim}
"""


@pytest.fixture(scope="module")
def demo_db(tmp_path_factory) -> str:
    """The tracking protocol (seed 0) replayed into a SQLite memory, as ``knowledge demo`` does."""
    out = tmp_path_factory.mktemp("plan_demo")
    protocol = PROTOCOLS["tracking"](0)
    paths = [str(p) for p in write_protocol_recordings(protocol, out)]
    url = f"sqlite:///{out / 'demo.db'}"
    with WorkingMemory(url) as memory:
        replay(paths, protocol_scene(protocol), get_preset("default"),
               RotationClassifier.load_packaged("default"), memory)
    return url


def plan(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(["plan", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_plan_prints_one_json_line_with_the_contract_keys(capsys, demo_db):
    rc, out, err = plan(capsys, "cup-handle", "--scene", "tracking-lab", "--db", demo_db, "--json")
    assert rc == 0, err
    lines = out.splitlines()
    assert len(lines) == 1 and err == ""
    d = json.loads(lines[0])
    assert list(d) == KEYS
    assert d["planner"] == "memory" and d["scene"] == "tracking-lab"
    with WorkingMemory(demo_db, create=False) as memory:
        head = memory.scene_info("tracking-lab")["revision"]
        a = memory.query("tracking-lab", "cup-handle", to_area=d["target_area"])
    assert d["revision"] == head
    assert d["target_area"] != "LA1"  # where the cup stands is no target
    assert d["peak_acceleration"] <= 1.1 * d["max_acceleration_limit"]
    assert d["success"] and d["in_target"] and a.mode == d["mode"] == "lift"


def test_plan_baseline_and_to_area_and_human_line(capsys, demo_db):
    rc, out, _ = plan(capsys, "cup-handle", "--scene", "tracking-lab", "--db", demo_db,
                      "--to", "LA3", "--baseline", "--json")
    d = json.loads(out)
    assert rc == 0 and d["planner"] == "baseline" and d["target_area"] == "LA3"
    assert d["mode"] == "lift" and d["max_tilt_deg"] > 5.0  # no orientation constraint
    rc, out, _ = plan(capsys, "cup-handle", "--scene", "tracking-lab", "--db", demo_db, "--to", "LA3")
    assert rc == 0 and len(out.splitlines()) == 1
    assert out.startswith("tracking-lab cup-handle [memory]: lift to LA3") and "success" in out


def test_plan_is_deterministic_under_a_seed(capsys, demo_db, tmp_path):
    base = ["cup-side", "--scene", "tracking-lab", "--db", demo_db, "--json"]
    runs = {}
    for name, seed in (("one", "3"), ("again", "3"), ("other", "4")):
        trace = tmp_path / f"{name}.csv"
        runs[name] = (plan(capsys, *base, "--seed", seed, "--trace", str(trace))[1],
                      trace.read_text())
    assert runs["again"] == runs["one"]
    # another seed starts the cup elsewhere (the drawn offset and yaw): its first sample differs
    first = {k: v[1].splitlines()[1].split(",")[2:9] for k, v in runs.items()}
    assert first["other"] != first["one"]


@pytest.mark.parametrize("argv, message", [
    (["nope", "--scene", "tracking-lab"], "no object 'nope' in scene 'tracking-lab'"),
    (["cup-handle", "--scene", "nope"], "no scene 'nope'"),
    (["cup-handle", "--scene", "tracking-lab", "--to", "LA9"], "no area 'LA9'"),
])
def test_plan_bad_input_is_one_line_exit_2(capsys, demo_db, argv, message):
    rc, out, err = plan(capsys, *argv, "--db", demo_db)
    assert rc == 2 and out == ""
    assert len(err.splitlines()) == 1 and message in err and err.startswith("knowledge plan: error:")


@pytest.mark.parametrize("display, why", [(None, "DISPLAY is not set"),
                                           (":97", "no X server on display :97")])
def test_gui_without_a_screen_is_one_line_exit_2_before_any_work(capsys, demo_db, tmp_path,
                                                                 monkeypatch, display, why):
    """PyBullet's window would end the process silently (exit 1): the command says why first."""
    if display is None:
        monkeypatch.delenv("DISPLAY", raising=False)
    else:
        monkeypatch.setenv("DISPLAY", display)
    monkeypatch.setattr("sys.platform", "linux")
    rc, out, err = plan(capsys, "cup-handle", "--scene", "tracking-lab", "--db", demo_db, "--gui")
    assert rc == 2 and out == "" and len(err.splitlines()) == 1
    assert why in err and "run without --gui" in err
    rc = main(["demo", "--gui", "--out", str(tmp_path / "demo"), "--db",
               f"sqlite:///{tmp_path / 'demo.db'}"])
    out, err = capsys.readouterr()
    assert rc == 2 and why in err and len(err.splitlines()) == 1
    assert not (tmp_path / "demo").exists() and not (tmp_path / "demo.db").exists()


def test_plan_unknown_database_is_one_line(capsys, tmp_path):
    rc, _, err = plan(capsys, "cup", "--scene", "s", "--db", f"sqlite:///{tmp_path / 'none.db'}")
    assert rc == 2 and len(err.splitlines()) == 1


def _analyze(capsys, tmp_path, trace) -> dict:
    scene = tmp_path / "scene.yaml"
    scene.write_text(SCENE_YAML)
    capsys.readouterr()
    assert main(["analyze", str(trace), "--scene", str(scene), "--json"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    actions = [x for x in lines if "mode" in x and "t_start" in x]
    assert len(actions) == 1, lines
    return actions[0]


def test_trace_of_an_upright_lift_is_analysed_as_lift_without_rotation(capsys, tmp_path):
    res = run("cup", answer("cup"))
    path = tmp_path / "cup.csv"
    write_trace(path, res.record, "cup", "handle")
    a = _analyze(capsys, tmp_path, path)
    assert (a["mode"], a["rotation"]) == ("lift", False)
    assert a["end_area"] is not None or a["end_position"][2] == pytest.approx(0.88, abs=0.01)
    # the pipeline's peak on the 60 Hz trace is the simulation's measured peak (240 Hz)
    assert a["max_acceleration"] == pytest.approx(res.measurement.peak_acceleration, rel=0.05)


def test_trace_of_a_push_is_analysed_as_push(capsys, tmp_path):
    res = run("plate", answer("plate", mode="push", approach=(0.0, 1.0, 0.0)), to="corner")
    path = tmp_path / "plate.csv"
    write_trace(path, res.record, "plate", "rim")
    a = _analyze(capsys, tmp_path, path)
    assert (a["mode"], a["rotation"]) == ("push", False)


def test_filtered_peak_is_the_extraction_filter():
    """A constant-acceleration segment measures near that acceleration; noise-free steps."""
    from knowledge.trajectories.trajectory import Trajectory

    t = np.arange(0, 2.0, 1 / 240)
    x = 0.5 * 1.2 * t ** 2
    pos = np.column_stack([x, np.zeros_like(t), np.zeros_like(t)])
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    assert filtered_peak_acceleration(Trajectory(t, pos, q)) == pytest.approx(1.2, rel=0.02)


def test_demo_db_is_not_changed_by_plan(capsys, demo_db, tmp_path):
    copy = tmp_path / "copy.db"
    shutil.copy(demo_db.removeprefix("sqlite:///"), copy)
    with WorkingMemory(f"sqlite:///{copy}", create=False) as memory:
        before = memory.scene_info("tracking-lab")["revision"]
    plan(capsys, "milk", "--scene", "tracking-lab", "--db", f"sqlite:///{copy}", "--json")
    with WorkingMemory(f"sqlite:///{copy}", create=False) as memory:
        assert memory.scene_info("tracking-lab")["revision"] == before


#: A small memory's cup: lifted upright between the table's start place and the box, ending
#: on the table (where ``plan`` starts it from).
CUP_TRIPS = [("table-start", "box"), ("box", "table-start")] * 3


def learn_small_lab(url: str, scene: Scene = SCENE) -> None:
    """The tracking lab's surfaces and its cup, six hand-made upright lifts learned into ``url``.

    ``scene`` is the tracking lab's (:data:`tests.test_sim_planner.SCENE`), or a variant of it
    (a robot base given).
    """
    actions = []
    for i, (a, b) in enumerate(CUP_TRIPS):
        rng = np.random.default_rng(i)
        s = TRACKING_PLACES[a] + rng.normal(0, 0.005, 3) * [1, 1, 0]
        e = TRACKING_PLACES[b] + rng.normal(0, 0.005, 3) * [1, 1, 0]
        rec = ActionRecord(object="cup", class_name="cup", t_start=10.0 * i, t_end=10.0 * i + 2.0,
                           mode="lift", path="constrained", rotation=False, max_acceleration=1.2,
                           pickup_speed=0.1, start_position=tuple(s), end_position=tuple(e),
                           grasp="handle")
        t = np.linspace(rec.t_start, rec.t_end, 20)
        actions.append((rec, Trajectory(t, np.linspace(s, e, 20), np.tile([0.0, 0.0, 0.0, 1.0],
                                                                           (20, 1)))))
    with WorkingMemory(url) as memory:
        memory.create_scene(scene)
        st = memory.add_recording(scene.name, "e" * 64, source="synthetic", format="synthetic",
                                  n_actions=len(actions))
        memory.learn(scene.name, [ObservedAction(st.id, i, rec, traj)
                                  for i, (rec, traj) in enumerate(actions)])


def test_plan_runs_on_a_small_memory_on_sqlite_and_postgresql(capsys, db_url, tmp_path):
    """The same memory learned on either database gives the same run, and it succeeds."""
    learn_small_lab(db_url)
    with WorkingMemory(db_url, create=False) as memory:
        head = memory.scene_info(SCENE.name)["revision"]
        G = memory.functionality_map(SCENE.name)
        box = next(str(n) for n, d in G.nodes(data=True)
                   if np.allclose(d["center"], TRACKING_PLACES["box"], atol=0.02))
        a = memory.query(SCENE.name, "cup")
    rc, out, err = plan(capsys, "cup", "--scene", SCENE.name, "--db", db_url, "--json")
    assert rc == 0 and err == "", err
    d = json.loads(out)
    assert list(d) == KEYS and d["revision"] == head and d["planner"] == "memory"
    # from the table the only other place is the box: lifted there as the memory answers
    assert d["target_area"] == box and d["mode"] == a.mode == "lift"
    assert d["max_acceleration_limit"] == pytest.approx(a.max_acceleration, abs=1e-4)
    assert d["allow_rotation"] == a.allow_rotation
    assert d["success"] and d["in_target"] and not d["dropped"]
    assert d["peak_acceleration"] <= 1.1 * d["max_acceleration_limit"]
    assert d["final_position"][2] == pytest.approx(TRACKING_PLACES["box"][2], abs=0.01)
    # the database is only where the memory is kept: a SQLite copy of it gives the same line
    reference = f"sqlite:///{tmp_path / 'reference.db'}"
    learn_small_lab(reference)
    assert plan(capsys, "cup", "--scene", SCENE.name, "--db", reference, "--json")[1] == out
