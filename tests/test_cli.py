"""End-to-end tests of the ``knowledge`` command line (``interfaces.md``, "Command line").

Most commands run in-process through :func:`integration.cli.main` (stdout and
stderr captured with ``capsys``); a few run the installed console script in a
subprocess to prove the entry point. Inputs are generated logs written to
files the way a user would have them: CSV logs, ROS 1 / ROS 2 bags, a scene
file, a labels file. Expected values come from the generator's ground truth or
from the paper, never from the code under test.
"""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from integration.cli import main
from integration.demonstrations import continuous_log, continuous_log_scene, tracking_protocol
from integration.readers.csv_log import write_csv_log
from knowledge.pipeline.presets import get_preset
from knowledge.surprise.events import SURPRISE_KINDS
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory

SEED = 0
N_OBJECTS = 3
DURATION_S = 60.0
SCENE_NAME = "kitchen-test"

#: The fields of interfaces.md "One action" and the JSON types each may take.
ACTION_FIELDS: dict[str, tuple[type, ...]] = {
    "object": (str,),
    "class": (str, type(None)),
    "t_start": (float, int),
    "t_end": (float, int),
    "start_area": (str, type(None)),
    "end_area": (str, type(None)),
    "mode": (str,),
    "path": (str,),
    "rotation": (bool,),
    "max_acceleration": (float, int),
    "acceleration_class": (int, type(None)),
    "pickup_speed": (float, int),
    "grasp": (str, type(None)),
    "surprises": (list,),
    "revision": (int, type(None)),
}

#: Table II of the paper, vision rows: property -> (accuracy, TPR, TNR); and the
#: Location Area assignment rate of Section III-B-2 (77 of 80).
PAPER_VISION = {
    "rotation": (0.775, 0.938, 0.667),
    "pushed": (0.950, 0.875, 0.969),
    "arbitrary": (0.806, 1.000, 0.786),
    "location_area": (0.963, None, None),
}

CONSOLE_SCRIPT = Path(sys.executable).with_name("knowledge")


# --------------------------------------------------------------------------- helpers
def run(capsys, *argv) -> tuple[int, str, str]:
    """Run ``knowledge ARGV`` in-process; (exit status, stdout, stderr)."""
    capsys.readouterr()  # drop anything earlier
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def json_lines(out: str) -> list[dict]:
    """Every stdout line as a JSON object (fails on anything else on stdout)."""
    lines = out.splitlines()
    objs = [json.loads(line) for line in lines]
    assert all(isinstance(o, dict) for o in objs)
    return objs


def check_action_fields(action: dict) -> None:
    for name, types in ACTION_FIELDS.items():
        assert name in action, f"field {name!r} missing from {action}"
        value = action[name]
        assert isinstance(value, types), f"{name}={value!r} is not {types}"
        if float in types and value is not None:
            assert not isinstance(value, bool) and np.isfinite(value)
    assert action["mode"] in ("lift", "push")
    assert action["path"] in ("constrained", "arbitrary")
    assert action["t_end"] > action["t_start"]
    assert action["max_acceleration"] >= 0 and action["pickup_speed"] >= 0
    assert action["acceleration_class"] is None or action["acceleration_class"] in (1, 2, 3)
    for area in (action["start_area"], action["end_area"]):
        assert area is None or area.startswith("LA")


def scene_yaml(n_objects: int, hands: bool = False) -> str:
    """A scene file as a user writes it, with the generator's object classes and grasps."""
    spec = continuous_log_scene(n_objects, with_hands=hands)
    lines = [f"scene: {SCENE_NAME}", "gravity: [0, 0, -1]", "surfaces:"]
    for s in spec.surfaces:
        lines.append(f"  - {{name: {s.name}, center: {list(map(float, s.center))}, "
                     f"normal: {list(map(float, s.normal))}, size: {list(map(float, s.size))}}}")
    lines.append("objects:")
    for name, o in spec.objects.items():
        lines.append(f"  {name}: {{class: {o.class_name}, grasp: {o.grasp}}}")
    if hands:
        lines.append(f"hands: [{', '.join(spec.hands)}]")
    return "\n".join(lines) + "\n"


def match(actions: list[dict], truth, *, by_motion: bool) -> None:
    """Every true action is found exactly once, and nothing else is found.

    With the grasp flag, grasp and release times agree within 0.1 s. Segmented
    by motion, an action starts when the object starts moving (after the grasp)
    and ends when it stops (before the release): the found action must lie
    within the true one (0.25 s slack) and cover at least half of it.
    """
    assert len(actions) == len(truth)
    for gt in truth:
        same = [a for a in actions if a["object"] == gt.object
                and a["t_start"] < gt.t_end and a["t_end"] > gt.t_start]
        assert len(same) == 1, f"{gt} found {len(same)} times"
        a = same[0]
        if by_motion:
            assert a["t_start"] >= gt.t_start - 0.25 and a["t_end"] <= gt.t_end + 0.25
            covered = min(a["t_end"], gt.t_end) - max(a["t_start"], gt.t_start)
            assert covered >= 0.5 * (gt.t_end - gt.t_start)
        else:
            assert a["t_start"] == pytest.approx(gt.t_start, abs=0.1)
            assert a["t_end"] == pytest.approx(gt.t_end, abs=0.1)


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A generated 3-object, 60 s log as CSV with and without ``grasped``, and its scene file."""
    d = tmp_path_factory.mktemp("cli")
    rec, truth = continuous_log(SEED, N_OBJECTS, DURATION_S, with_grasp_flag=True)
    rec_no, truth_no = continuous_log(SEED, N_OBJECTS, DURATION_S, with_grasp_flag=False)
    assert truth == truth_no  # the flag does not change the motions
    write_csv_log(d / "log.csv", rec)
    write_csv_log(d / "log_nograsp.csv", rec_no)
    (d / "scene.yaml").write_text(scene_yaml(N_OBJECTS), encoding="utf-8")
    classes = {name: o for name, o in continuous_log_scene(N_OBJECTS).objects.items()}
    return {"dir": d, "csv": d / "log.csv", "csv_nograsp": d / "log_nograsp.csv",
            "scene": d / "scene.yaml", "truth": truth, "objects": classes}


# --------------------------------------------------------------------------- analyze
@pytest.mark.parametrize("grasped", [True, False], ids=["grasped", "motion"])
def test_analyze_json_finds_the_true_actions(capsys, data, grasped):
    path = data["csv"] if grasped else data["csv_nograsp"]
    header = path.read_text(encoding="utf-8").splitlines()[0]
    assert ("grasped" in header) == grasped
    rc, out, err = run(capsys, "analyze", path, "--scene", data["scene"], "--json")
    assert rc == 0, err
    actions = json_lines(out)
    for a in actions:
        check_action_fields(a)
        spec = data["objects"][a["object"]]
        assert a["class"] == spec.class_name
        assert a["grasp"] == spec.grasp
        assert a["revision"] is None  # analyze keeps nothing: no revision
        for s in a["surprises"]:  # ...but it learns in process, and is surprised alike
            assert s["kind"] in SURPRISE_KINDS
            assert s["score"] >= get_preset("default").surprise.threshold(s["kind"]) - 1e-3
    order = [(a["t_end"], a["object"]) for a in actions]  # the learning order: by release
    assert order == sorted(order)
    match(actions, data["truth"], by_motion=not grasped)
    # the generator's log holds pushes and lifts; both must show up
    assert {a["mode"] for a in actions} == {gt.mode for gt in data["truth"]}
    assert all(a["start_area"] is not None and a["end_area"] is not None for a in actions)


def test_analyze_without_scene_has_no_classes(capsys, data):
    rc, out, err = run(capsys, "analyze", data["csv"], "--json")
    assert rc == 0, err
    actions = json_lines(out)
    assert len(actions) == len(data["truth"])
    assert all(a["class"] is None and a["grasp"] is None for a in actions)


@pytest.mark.parametrize("preset", ["paper-tracking", "paper-vision"])
def test_analyze_paper_presets(capsys, data, preset):
    rc, out, err = run(capsys, "analyze", data["csv"], "--scene", data["scene"], "--preset",
                       preset, "--json")
    assert rc == 0, err
    actions = json_lines(out)
    for a in actions:
        check_action_fields(a)
    match(actions, data["truth"], by_motion=False)


def test_analyze_text_table(capsys, data):
    rc, out, err = run(capsys, "analyze", data["csv"], "--scene", data["scene"])
    assert rc == 0, err
    assert f"{len(data['truth'])} actions, preset default" in out
    for name in data["objects"]:
        assert name in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out.splitlines()[0])


def test_analyze_two_recordings_at_once(capsys, data):
    rc, out, err = run(capsys, "analyze", data["csv"], data["csv_nograsp"], "--json")
    assert rc == 0, err
    assert len(json_lines(out)) == 2 * len(data["truth"])


def test_export_writes_json_graphml_dot_png(capsys, data, tmp_path):
    out_dir = tmp_path / "maps" / "new"  # created on demand, parents too
    rc, out, err = run(capsys, "analyze", data["csv"], "--scene", data["scene"], "--json",
                       "--export", out_dir)
    assert rc == 0, err
    actions = json_lines(out)  # the export writes nothing to stdout
    assert len(actions) == len(data["truth"])
    files = {p.suffix: p for p in out_dir.iterdir()}
    assert set(files) == {".json", ".graphml", ".dot", ".png"}
    assert all(p.stem == SCENE_NAME for p in files.values())

    doc = json.loads(files[".json"].read_text(encoding="utf-8"))
    assert "edges" in doc and "links" not in doc
    assert doc["graph"]["scene"] == SCENE_NAME
    areas = {a for act in actions for a in (act["start_area"], act["end_area"])}
    node_ids = {n["id"] for n in doc["nodes"]}
    assert areas <= node_ids
    for n in doc["nodes"]:
        assert len(n["center"]) == 3
    for e in doc["edges"]:
        assert {"source", "target", "object", "grasp", "count", "mode", "path", "rotation"} <= set(e)
        assert e["source"] in node_ids and e["target"] in node_ids
    both = [a for a in actions if a["start_area"] and a["end_area"]]
    assert sum(e["count"] for e in doc["edges"]) == len(both)
    for e in doc["edges"]:  # each edge counts exactly the actions on its connection
        n = sum(1 for a in both if (a["object"], a["start_area"], a["end_area"])
                == (e["object"], e["source"], e["target"]))
        assert e["count"] == n
        assert sum(e["mode"].values()) == n

    g = nx.read_graphml(files[".graphml"])
    assert set(g.nodes) == node_ids
    assert g.number_of_edges() == len(doc["edges"])
    dot = files[".dot"].read_text(encoding="utf-8")
    assert "digraph" in dot
    assert all(n in dot for n in node_ids)
    png = files[".png"].read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 2000


def test_csv_with_some_bad_rows_warns_and_succeeds(capsys, data, tmp_path):
    lines = data["csv"].read_text(encoding="utf-8").splitlines()
    fields = lines[40].split(",")
    fields[2] = ""  # empty x on line 41
    lines[40] = ",".join(fields)
    fields = lines[77].split(",")
    fields[6] = "abc"  # qx not a number on line 78
    lines[77] = ",".join(fields)
    path = tmp_path / "some_bad.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    rc, out, err = run(capsys, "analyze", path, "--scene", data["scene"], "--json")
    assert rc == 0, err
    match(json_lines(out), data["truth"], by_motion=False)
    assert "Traceback" not in err
    warning = [line for line in err.splitlines() if "warning" in line]
    assert len(warning) == 1
    assert "some_bad.csv" in warning[0] and "2 bad rows" in warning[0] and "line 41" in warning[0]
    # --strict refuses the same file, naming the first bad line
    rc, out, err = run(capsys, "analyze", path, "--strict", "--json")
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "some_bad.csv, line 41" in err


def test_recording_without_actions_prints_nothing(capsys, tmp_path):
    path = tmp_path / "still.csv"
    rows = ["t,object,x,y,z,qx,qy,qz,qw"] + [f"{0.02 * i:.2f},cup,0.1,0.2,0.75,0,0,0,1"
                                              for i in range(300)]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    rc, out, err = run(capsys, "analyze", path, "--json")
    assert rc == 0
    assert out == ""
    assert "no actions" in err


# --------------------------------------------------------------------------- ROS bags
def _write_pose_bag(path: Path, flavour: str, topic: str, t, pos, quat) -> None:
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    ros1 = flavour == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.LATEST)
    types = ts.types
    typename = "geometry_msgs/msg/PoseStamped"
    writer = Writer1(path) if ros1 else Writer2(path, version=9)
    writer.open()
    try:
        conn = writer.add_connection(topic, typename, typestore=ts)
        for i in range(len(t)):
            sec = int(np.floor(t[i]))
            stamp = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t[i] - sec) * 1e9)))
            extra = {"seq": i} if ros1 else {}
            header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="world", **extra)
            p, q = pos[i], quat[i]
            pose = types["geometry_msgs/msg/Pose"](
                position=types["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
            msg = types[typename](header=header, pose=pose)
            raw = ts.serialize_ros1(msg, typename) if ros1 else ts.serialize_cdr(msg, typename)
            # the bag's own record time differs from the stamp: the reader must use the stamp
            writer.write(conn, int(round((t[i] + 1000.0) * 1e9)), raw)
    finally:
        writer.close()


@pytest.fixture(scope="module")
def one_action():
    """One object's poses around its first true action, with rest before and after."""
    rec, truth = continuous_log(1, 1, 40.0, with_grasp_flag=False)
    (body,) = rec.bodies.values()
    tr = body.trajectory
    gt, nxt = truth[0], truth[1]
    t0 = max(tr.t[0], gt.t_start - 3.0)
    t1 = min(gt.t_end + 3.0, 0.5 * (gt.t_end + nxt.t_start))
    keep = (tr.t >= t0) & (tr.t <= t1)
    return gt, tr.t[keep], tr.position[keep], tr.orientation[keep]


@pytest.mark.parametrize("flavour", ["ros2", "ros1"])
def test_analyze_rosbag_finds_the_action(capsys, tmp_path, one_action, flavour):
    gt, t, pos, quat = one_action
    path = tmp_path / ("take.bag" if flavour == "ros1" else "take_ros2")
    _write_pose_bag(path, flavour, "/cup/pose", t, pos, quat)
    rc, out, err = run(capsys, "analyze", path, "--json")
    assert rc == 0, err
    actions = json_lines(out)
    assert len(actions) == 1
    a = actions[0]
    check_action_fields(a)
    assert a["object"] == "cup"
    assert a["mode"] == gt.mode and a["path"] == gt.path
    assert gt.t_start - 0.25 <= a["t_start"] < a["t_end"] <= gt.t_end + 0.25
    assert min(a["t_end"], gt.t_end) - max(a["t_start"], gt.t_start) >= 0.5 * (gt.t_end - gt.t_start)


# --------------------------------------------------------------------------- bad input
def _csv(tmp, name, text):
    p = tmp / name
    p.write_text(text, encoding="utf-8")
    return p


def _bytes(tmp, name, content):
    p = tmp / name
    p.write_bytes(content)
    return p


def _one_bad_row(tmp, data):
    lines = data["csv"].read_text(encoding="utf-8").splitlines()
    fields = lines[56].split(",")
    fields[4] = "nan"  # z non-finite on line 57
    lines[56] = ",".join(fields)
    return _csv(tmp, "one_bad.csv", "\n".join(lines) + "\n")


def _labels(tmp, name, text):
    return _csv(tmp, name, text)


LABEL_HEADER = "object,t_start,t_end,rotation\n"
WRONG_MODEL = '{"format": "something-else", "version": 1}'

# (id, build(tmp, data) -> argv, fragments the one-line message must contain)
BAD_INPUT = [
    ("missing-file", lambda tmp, d: ["analyze", tmp / "nope.csv"], ["nope.csv"]),
    ("empty-csv", lambda tmp, d: ["analyze", _csv(tmp, "empty.csv", "")], ["empty.csv", "empty"]),
    ("bad-header", lambda tmp, d: ["analyze", _csv(tmp, "hdr.csv", "time,name,x\n1,a,2\n")],
     ["hdr.csv", "line 1", "'t'"]),
    ("all-rows-bad", lambda tmp, d: ["analyze", _csv(
        tmp, "allbad.csv", "t,object,x,y,z,qx,qy,qz,qw\n0,a,x,0,0,0,0,0,1\n"
                           "0.1,a,0,0,0,0,0,0,0\n0.2,a,0,0,,0,0,0,1\n")],
     ["allbad.csv", "line 2"]),
    ("garbage-bag", lambda tmp, d: ["analyze", _bytes(tmp, "garbage.bag", b"\x00\xf9junk" * 50)],
     ["garbage.bag"]),
    ("garbage-mcap", lambda tmp, d: ["analyze", _bytes(tmp, "garbage.mcap", b"not mcap" * 50)],
     ["garbage.mcap"]),
    ("bad-bag-folder", lambda tmp, d: ["analyze", (tmp / "bagdir").mkdir() or _csv(
        tmp, "bagdir/metadata.yaml", "rosbag2_bagfile_information: [\n").parent],
     ["bagdir"]),
    ("unknown-suffix", lambda tmp, d: ["analyze", _csv(tmp, "take.txt", "hello\n")],
     ["take.txt", ".txt"]),
    ("scene-bad-key", lambda tmp, d: ["analyze", d["csv"], "--scene", _csv(
        tmp, "s.yaml", "scene: s\ncolour: red\n")], ["s.yaml", "line 2", "colour"]),
    ("scene-bad-yaml", lambda tmp, d: ["analyze", d["csv"], "--scene", _csv(
        tmp, "s.yaml", "scene: s\nsurfaces: [\n  {name: t\n")], ["s.yaml", "line", "YAML"]),
    ("scene-bad-value", lambda tmp, d: ["analyze", d["csv"], "--scene", _csv(
        tmp, "s.yaml", "scene: s\nsurfaces:\n  - {name: t, center: [0, 0]}\n")],
     ["s.yaml", "line 3", "center"]),
    ("scene-missing", lambda tmp, d: ["analyze", d["csv"], "--scene", tmp / "none.yaml"],
     ["none.yaml"]),
    ("scene-not-utf8", lambda tmp, d: ["analyze", d["csv"], "--scene", _bytes(
        tmp, "latin.yaml", "scene: küche\n".encode("latin-1"))], ["latin.yaml", "UTF-8"]),
    ("unknown-preset", lambda tmp, d: ["analyze", d["csv"], "--preset", "fastest"],
     ["fastest", "default"]),
    ("strict-one-bad-row", lambda tmp, d: ["analyze", _one_bad_row(tmp, d), "--strict"],
     ["one_bad.csv", "line 57"]),
    ("rotation-model-missing", lambda tmp, d: ["analyze", d["csv"], "--rotation-model",
                                               tmp / "model.json"], ["model.json"]),
    ("rotation-model-not-json", lambda tmp, d: ["analyze", d["csv"], "--rotation-model", _csv(
        tmp, "model.json", '{"format":\n  oops}\n')], ["model.json", "line 2"]),
    ("rotation-model-wrong-format", lambda tmp, d: ["analyze", d["csv"], "--rotation-model", _csv(
        tmp, "model.json", WRONG_MODEL)], ["model.json", "format"]),
    ("rotation-model-not-utf8", lambda tmp, d: ["analyze", d["csv"], "--rotation-model", _bytes(
        tmp, "model.json", b"\xff\xfe{\x00}")], ["model.json", "UTF-8"]),
    ("export-onto-a-file", lambda tmp, d: ["analyze", d["csv"], "--export", _csv(tmp, "f", "x")],
     ["f", "not a directory"]),
    ("train-no-labels", lambda tmp, d: ["train-rotation", d["csv"], "-o", tmp / "m.json"],
     ["--labels"]),
    ("labels-without-recordings", lambda tmp, d: ["train-rotation", "--labels", _labels(
        tmp, "l.csv", LABEL_HEADER), "-o", tmp / "m.json"], ["RECORDING"]),
    ("labels-missing", lambda tmp, d: ["train-rotation", d["csv"], "--labels", tmp / "l.csv",
                                       "-o", tmp / "m.json"], ["l.csv"]),
    ("labels-bad-header", lambda tmp, d: ["train-rotation", d["csv"], "--labels", _labels(
        tmp, "l.csv", "object,start,end\ncup-1,1,2\n"), "-o", tmp / "m.json"],
     ["l.csv", "line 1", "t_start"]),
    ("labels-bad-rotation", lambda tmp, d: ["train-rotation", d["csv"], "--labels", _labels(
        tmp, "l.csv", LABEL_HEADER + "cup-1,1,2,0\ncup-1,3,4,maybe\n"), "-o", tmp / "m.json"],
     ["l.csv", "line 3", "maybe"]),
    ("labels-bad-time", lambda tmp, d: ["train-rotation", d["csv"], "--labels", _labels(
        tmp, "l.csv", LABEL_HEADER + "cup-1,soon,2,0\n"), "-o", tmp / "m.json"],
     ["l.csv", "line 2", "t_start"]),
    ("labels-end-before-start", lambda tmp, d: ["train-rotation", d["csv"], "--labels", _labels(
        tmp, "l.csv", LABEL_HEADER + "cup-1,5,2,0\n"), "-o", tmp / "m.json"],
     ["l.csv", "line 2", "t_end"]),
    ("labels-not-utf8", lambda tmp, d: ["train-rotation", d["csv"], "--labels", _bytes(
        tmp, "l.csv", LABEL_HEADER.encode() + "tasse-ü,1,2,0\n".encode("latin-1")),
        "-o", tmp / "m.json"], ["l.csv", "UTF-8"]),
    ("labels-match-nothing", lambda tmp, d: ["train-rotation", d["csv"], "--labels", _labels(
        tmp, "l.csv", LABEL_HEADER + "nobody,1,2,1\nnobody,3,4,0\n"), "-o", tmp / "m.json"],
     ["l.csv", "overlaps"]),
    ("model-output-dir-missing", lambda tmp, d: ["train-rotation", d["csv"], "--labels", _labels(
        tmp, "l.csv", LABEL_HEADER + "cup-1,1,2,1\n"), "-o", tmp / "no" / "m.json"],
     ["m.json", "does not exist"]),
    ("unknown-option", lambda tmp, d: ["analyze", d["csv"], "--colour"], ["--colour"]),
    ("no-recording", lambda tmp, d: ["analyze"], ["RECORDING"]),
]


@pytest.mark.parametrize("build, fragments", [pytest.param(b, f, id=i) for i, b, f in BAD_INPUT])
def test_bad_input_is_one_line_and_status_2(capsys, tmp_path, data, build, fragments):
    argv = [str(a) for a in build(tmp_path, data)]
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert out == ""
    assert "Traceback" not in err
    assert err.endswith("\n") and err.count("\n") == 1, err
    command = argv[0] if argv[0] in ("analyze", "train-rotation") else None
    prefix = f"knowledge {command}: error: " if command else "knowledge: error: "
    assert err.startswith(prefix) or err.startswith("knowledge: error: "), err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


# --------------------------------------------------------------------------- demo
@pytest.fixture(scope="module")
def demo_objects():
    return {d.object for d in tracking_protocol(0).demonstrations}


def test_demo_json(capsys, tmp_path, demo_objects):
    db = f"sqlite:///{tmp_path / 'memory.db'}"
    rc, out, err = run(capsys, "demo", "--out", tmp_path, "--json", "--db", db)
    assert rc == 0, err
    lines = json_lines(out)
    story = [o for o in lines if "story" in o]
    actions = [o for o in lines if "object_container" not in o and "story" not in o]
    containers = [o for o in lines if "object_container" in o]
    assert len(demo_objects) == 5
    assert len(actions) == 90  # Table I: 18 sequences x 5 objects
    for a in actions:
        check_action_fields(a)
    assert {a["object"] for a in actions} == demo_objects
    assert {c["object_container"] for c in containers} == demo_objects
    for suffix in ("png", "json", "graphml", "dot"):
        (picture,) = tmp_path.glob(f"functionality-map-*.{suffix}")
        assert picture.stat().st_size > 0
    recordings = sorted((tmp_path / "recordings").glob("*.csv"))
    assert len(recordings) == 5
    assert (tmp_path / "recordings" / "scene.yaml").is_file()
    # the demo's recordings are ordinary inputs of analyze
    rc, out, err = run(capsys, "analyze", *recordings, "--scene",
                       tmp_path / "recordings" / "scene.yaml", "--json")
    assert rc == 0, err
    assert len(json_lines(out)) == 90
    # the demo learned into the Working Memory; running it again adds nothing
    assert all(isinstance(a["revision"], int) for a in actions)
    rc, out, err = run(capsys, "demo", "--out", tmp_path, "--json", "--db", db)
    assert rc == 0, err
    again = json_lines(out)
    assert [o for o in again if "object_container" not in o and "story" not in o] == []
    # the second run's containers: as the first run left them, the cup with its 4 floor actions
    later = {o["object_container"]: o for o in again if "object_container" in o}
    for c in containers:
        if c["object_container"] != "cup-handle":
            assert later[c["object_container"]] == c
        else:
            assert later["cup-handle"]["n_actions"] == c["n_actions"] + 4
    check_demo_story(story, tmp_path, first=True)
    check_demo_story([o for o in again if "story" in o], tmp_path, first=False)
    # the demo seeded the second lab (the same layout moved, turned and scaled): a transfer
    # to it again is refused, and the demo's second run said it was there
    rc, out, err = run(capsys, "transfer", "tracking-lab", "--to",
                       tmp_path / "recordings" / "second-lab.yaml", "--db", db, "--json")
    assert rc == 2 and "second-lab" in err


def check_demo_story(story, folder, *, first):
    """The demo's story lines (``"story"`` kinds of docs/json.md) of a first or a second run."""
    kinds = {o["story"] for o in story}
    assert {"surprise", "hypothesis", "injected", "revision", "diff", "revert", "transfer", "plan",
            "picture"} <= kinds, kinds
    # the cup tilted: a rotation_change and its filled -> empty, confirmed
    tilt = [o for o in story if o["story"] == "surprise" and o["kind"] == "rotation_change"]
    assert tilt and tilt[0]["object"] == "cup-handle" and tilt[0]["hypothesis"]
    (h,) = [o for o in story if o["story"] == "hypothesis" and o["id"] == tilt[0]["hypothesis"]]
    assert (h["kind"], h["from"], h["to"], h["status"]) == ("state_change", "filled", "empty",
                                                            "confirmed")
    # the cup on the floor: unknown_area at the very action that made the new area
    (inj,) = [o for o in story if o["story"] == "injected"]
    assert inj["actions"] == 4 and inj["learned"] == (4 if first else 0)
    assert inj["already_in_memory"] is (not first)
    assert inj["center"][2] < 0.4 and inj["area"] not in ("LA1", "LA2", "LA3")
    unknown = [o for o in story if o["story"] == "surprise" and o["kind"] == "unknown_area"]
    assert len(unknown) == 1 and unknown[0]["object"] == "cup-handle"
    assert inj["first_revision"] <= unknown[0]["revision"] <= inj["first_revision"] + 1
    # a diff across a state change, a revert to before the floor (its area gone) and back
    (diff,) = [o for o in story if o["story"] == "diff"]
    (changed,) = [o for o in diff["objects"] if o["object"] == diff["object"]]
    assert changed["state"]["before"] != changed["state"]["after"]
    back, forth = [o for o in story if o["story"] == "revert"]
    assert back["reverted_to"] == inj["first_revision"] - 1
    assert forth["revision"] == back["revision"] + 1 and inj["area"] in forth["areas"]
    if first:
        assert inj["area"] not in back["areas"] and back["repeated"] and forth["repeated"]
    else:
        assert not forth["repeated"]  # shown, not repeated
    # the transfer: every place matched, the layout's turn and scale
    (tr,) = [o for o in story if o["story"] == "transfer"]
    assert tr["scene"] == "second-lab" and tr["already_in_memory"] is (not first)
    if first:
        assert tr["match"]["score"] >= 0.9 and tr["areas"] >= 3
        assert abs(tr["match"]["transform"]["scale"] - 1.15) < 0.01
        assert abs(tr["match"]["transform"]["yaw_deg"] - 30.0) < 0.5
    # the planner: memory and baseline per task; the upright-only one succeeds with the memory
    plans = [o for o in story if o["story"] == "plan"]
    assert len(plans) >= 2 and {p["planner"] for p in plans} == {"memory", "baseline"}
    upright = [p for p in plans if not p["allow_rotation"]]
    assert {p["planner"] for p in upright} == {"memory", "baseline"}
    for p in upright:
        if p["planner"] == "memory":
            assert p["success"] and p["max_tilt_deg"] <= 5.0, p
            assert p["peak_acceleration"] <= 1.1 * p["max_acceleration_limit"]
        else:
            assert not p["success"], p  # the baseline breaks the learned handling
    (pic,) = [o for o in story if o["story"] == "picture"]
    path = Path(pic["path"])
    assert path.parent == Path(folder) and 20_000 < path.stat().st_size < 2_000_000


def test_demo_text(capsys, tmp_path, demo_objects, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the embedded default memory: ./knowledge.db
    monkeypatch.delenv("KNOWLEDGE_DB", raising=False)
    rc, out, err = run(capsys, "demo", "--out", tmp_path)
    assert rc == 0, err
    assert (tmp_path / "knowledge.db").is_file()
    assert "Object Containers" in out
    assert "Functionality Map" in out and "Location Areas" in out and "connections" in out
    containers = out[out.index("Object Containers"):out.index("Functionality Map")]
    for name in demo_objects:
        assert name in containers
    assert "LA1" in out
    assert list(tmp_path.glob("functionality-map-*.png"))
    # the story's sections, in order
    titles = [line for line in out.splitlines() if line.startswith("== ")]
    assert [t.split(".")[0] for t in titles] == [f"== {i}" for i in range(1, 7)], titles
    for word, title in zip(("Observe", "Learn", "surprised", "Revisions", "Transfer", "Plan"),
                           titles):
        assert word in title
    surprised = out[out.index("== 3."):out.index("== 4.")]
    assert "rotation_change" in surprised and "filled -> empty" in surprised
    assert "unknown_area" in surprised and "new Location Area" in surprised
    revisions = out[out.index("== 4."):out.index("== 5.")]
    assert "knowledge diff tracking-lab" in revisions and "knowledge revert tracking-lab" in revisions
    assert "match score" in out[out.index("== 5."):out.index("== 6.")]
    planner = out[out.index("== 6."):]
    assert " memory " in planner and " baseline " in planner and "planner-runs-" in planner


# --------------------------------------------------------------------------- train-rotation
@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    """A 120 s 3-object log (with some rotations) and its labels file from the ground truth."""
    d = tmp_path_factory.mktemp("train")
    rec, truth = continuous_log(SEED, N_OBJECTS, 120.0)
    n_rot = sum(gt.rotation for gt in truth)
    assert 0 < n_rot < len(truth)
    write_csv_log(d / "train.csv", rec)
    for name, flip in (("labels.csv", False), ("flipped.csv", True)):
        with open(d / name, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["object", "t_start", "t_end", "rotation"])
            for gt in truth:
                w.writerow([gt.object, f"{gt.t_start:.3f}", f"{gt.t_end:.3f}",
                            int(gt.rotation != flip)])
    return d, truth


def _rotation_agreement(actions, truth) -> float:
    agree = 0
    for gt in truth:
        (a,) = [a for a in actions if a["object"] == gt.object
                and a["t_start"] < gt.t_end and a["t_end"] > gt.t_start]
        agree += a["rotation"] == gt.rotation
    return agree / len(truth)


def test_train_rotation_on_labelled_recordings(capsys, labelled):
    d, truth = labelled
    model = d / "model.json"
    rc, out, err = run(capsys, "train-rotation", d / "train.csv", "--labels", d / "labels.csv",
                       "-o", model, "--json")
    assert rc == 0, err
    (summary,) = json_lines(out)
    assert summary["actions"] == len(truth)
    assert summary["with_rotation"] == sum(gt.rotation for gt in truth)
    doc = json.loads(model.read_text(encoding="utf-8"))
    assert {"format", "version", "params", "codebook", "models"} <= set(doc)
    assert set(doc["models"]) == {"rotation", "no_rotation"}
    from knowledge.rotation.classifier import RotationClassifier

    RotationClassifier.load(model)  # a valid model file

    rc, out, err = run(capsys, "analyze", d / "train.csv", "--rotation-model", model, "--json")
    assert rc == 0, err
    actions = json_lines(out)
    assert len(actions) == len(truth)
    assert _rotation_agreement(actions, truth) >= 0.9

    # a model trained on the inverted labels inverts the predictions: the file is what is used
    flipped = d / "flipped.json"
    rc, out, err = run(capsys, "train-rotation", d / "train.csv", "--labels", d / "flipped.csv",
                       "-o", flipped, "--json")
    assert rc == 0, err
    rc, out, err = run(capsys, "analyze", d / "train.csv", "--rotation-model", flipped, "--json")
    assert rc == 0, err
    assert _rotation_agreement(json_lines(out), truth) <= 0.1


def test_train_rotation_on_generated_protocols(capsys, data, tmp_path):
    model = tmp_path / "generated.json"
    rc, out, err = run(capsys, "train-rotation", "-o", model, "--json")
    assert rc == 0, err
    (summary,) = json_lines(out)
    # Table I: 5 objects x 18 sequences, 9 of them tilted; Table IV: 4 objects x 10 rows, 4 tilted
    assert summary["actions"] == 90 + 40
    assert summary["with_rotation"] == 5 * 9 + 4 * 4
    rc, out, err = run(capsys, "analyze", data["csv"], "--rotation-model", model, "--json")
    assert rc == 0, err
    assert _rotation_agreement(json_lines(out), data["truth"]) >= 0.9


# --------------------------------------------------------------------------- evaluate
def test_evaluate_vision_json(capsys):  # ~7-10 s: the 40-fold leave-one-out of the vision protocol
    rc, out, err = run(capsys, "evaluate", "--protocol", "vision", "--preset", "default", "--json")
    assert rc == 0, err
    rows = json_lines(out)
    assert [r["property"] for r in rows] == ["rotation", "pushed", "arbitrary", "location_area"]
    for r in rows:
        assert {"protocol", "preset", "property", "accuracy", "tpr", "tnr", "n",
                "paper_accuracy", "paper_tpr", "paper_tnr"} <= set(r)
        assert r["protocol"] == "vision" and r["preset"] == "default"
        assert 0.0 <= r["accuracy"] <= 1.0
        paper = PAPER_VISION[r["property"]]
        assert (r["paper_accuracy"], r["paper_tpr"], r["paper_tnr"]) == pytest.approx(paper)
        assert r["n"] == (80 if r["property"] == "location_area" else 40)  # Table IV: 4 x 10
        if r["property"] != "location_area":
            assert 0.0 <= r["tpr"] <= 1.0 and 0.0 <= r["tnr"] <= 1.0


# --------------------------------------------------------------------------- console script
def _script(*argv, cwd):
    if not CONSOLE_SCRIPT.exists():
        pytest.skip(f"console script not installed at {CONSOLE_SCRIPT}")
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([str(CONSOLE_SCRIPT), *map(str, argv)], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=120)


def test_console_script_analyze(data, tmp_path):
    proc = _script("analyze", data["csv"], "--scene", data["scene"], "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    actions = json_lines(proc.stdout)
    match(actions, data["truth"], by_motion=False)


def test_console_script_bad_input(tmp_path):
    proc = _script("analyze", "missing.csv", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1
    assert proc.stderr.startswith("knowledge analyze: error: ") and "missing.csv" in proc.stderr


def test_console_script_help(tmp_path):
    proc = _script("--help", cwd=tmp_path)
    assert proc.returncode == 0
    for command in ("analyze", "evaluate", "demo", "train-rotation", "replay", "show", "atlas", "db"):
        assert command in proc.stdout


def test_in_memory_recording_round_trip(tmp_path, capsys):
    """A hand-made 50 Hz log of one lift with rest around it, found by motion."""
    t = np.arange(0.0, 12.0, 0.02)
    s = np.clip((t - 3.0) / 4.0, 0.0, 1.0)
    ramp = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
    bump = np.sin(np.pi * s) * 0.1
    pos = np.stack([0.5 * ramp, np.zeros_like(t), 0.75 + bump], axis=1)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    rec = Recording("hand-made", {"box": TrackedBody("box", Trajectory(t, pos, quat, name="box"))})
    write_csv_log(tmp_path / "box.csv", rec)
    rc, out, err = run(capsys, "analyze", tmp_path / "box.csv", "--json")
    assert rc == 0, err
    (a,) = json_lines(out)
    assert a["object"] == "box" and a["mode"] == "lift" and a["path"] == "constrained"
    assert 2.5 <= a["t_start"] <= 4.0 and 6.0 <= a["t_end"] <= 7.5
    assert a["rotation"] is False


def test_internal_error_is_one_line_and_verbose_shows_it(capsys, monkeypatch, data):
    from integration import cli

    def broken(args):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setitem(cli.COMMANDS, "analyze", broken)
    rc, out, err = run(capsys, "analyze", data["csv"])
    assert rc == 1 and out == ""
    assert err.count("\n") == 1
    assert err.startswith("knowledge analyze: internal error: RuntimeError: boom second line")
    with pytest.raises(RuntimeError, match="boom"):
        main(["analyze", str(data["csv"]), "-v"])


def test_help_and_usage_return_instead_of_exiting(capsys):
    rc, out, err = run(capsys, "--help")
    assert rc == 0 and "analyze" in out and err == ""
    rc, out, err = run(capsys, "evaluate", "--protocol", "juggling")
    assert rc == 2 and out == "" and err.count("\n") == 1 and "juggling" in err


# --------------------------------------------------------------------------- new-user fixes
SCENE_NAME_RULE = ("is not a valid scene name (up to 100 letters, digits, '.', '_', '-', the first "
                   "a letter or digit; no '/')")


@pytest.mark.parametrize("name", ["../../escaped", "ABS/elsewhere/evil", "kitchen/1", "..", ".hidden",
                                  "k" * 101, "kitchen 1"])
def test_a_scene_name_that_is_no_file_name_is_refused_before_anything_is_written(
        capsys, tmp_path, data, name):
    name = name.replace("ABS", str(tmp_path))  # an absolute path, inside tmp_path
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    scene = work / "that.yaml"
    scene.write_text(f"scene: {name}\n", encoding="utf-8")
    out_dir = work / "out"
    before = sorted(tmp_path.rglob("*"))
    for argv in (["analyze", data["csv"], "--scene", scene, "--export", out_dir],
                 ["replay", data["csv"], "--scene", scene, "--db", f"sqlite:///{work / 'm.db'}"]):
        rc, out, err = run(capsys, *argv)
        assert (rc, out) == (2, "")
        assert err == f"knowledge {argv[0]}: error: {scene}, line 1: scene: {name!r} {SCENE_NAME_RULE}\n"
    assert sorted(tmp_path.rglob("*")) == before  # no export, no database, nothing escaped


def test_export_refuses_a_file_outside_its_directory(tmp_path):
    from integration.cli.map_output import export_map
    from integration.cli.output import CommandError

    G = nx.MultiDiGraph(scene="s", revision=0, actions=0, objects={})
    out_dir = tmp_path / "out"
    for stem in ("../escaped", f"{tmp_path}/abs", "sub/x"):
        with pytest.raises(CommandError, match="refusing to write outside the output directory"):
            export_map(G, out_dir, stem)
    (out_dir / "linked.json").symlink_to(tmp_path / "elsewhere.json")  # a link out of out/
    with pytest.raises(CommandError, match="linked.json: refusing to write outside"):
        export_map(G, out_dir, "linked")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["linked.json", "out"]
    paths = export_map(G, out_dir, "fine", formats=("json", "dot"))
    assert paths == [out_dir / "fine.json", out_dir / "fine.dot"]
    assert json.loads(paths[0].read_text(encoding="utf-8"))["graph"]["scene"] == "s"


def test_version(capsys):
    from importlib.metadata import version

    rc, out, err = run(capsys, "--version")
    assert (rc, out, err) == (0, f"knowledge {version('manipulation-knowledge')}\n", "")


def test_plural():
    from knowledge.formatting import plural

    assert [plural(n, "recording") for n in (0, 1, 2)] == ["0 recordings", "1 recording",
                                                           "2 recordings"]
    assert plural(1, "class", "classes") == "1 class" and plural(3, "class", "classes") == "3 classes"


def test_counts_are_said_in_the_right_number(capsys, tmp_path):
    path = tmp_path / "still.csv"
    rows = ["t,object,x,y,z,qx,qy,qz,qw"] + [f"{0.02 * i:.2f},cup,0.1,0.2,0.75,0,0,0,1"
                                              for i in range(300)]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    rc, out, err = run(capsys, "analyze", path)
    assert rc == 0
    assert "knowledge analyze: warning: no actions found in 1 recording\n" in err
    assert out.startswith("0 actions, preset default\n")


def test_analyze_warns_and_replay_refuses_a_class_the_atlas_does_not_know(capsys, tmp_path, data):
    text = data["scene"].read_text(encoding="utf-8")
    first = next(iter(data["objects"]))
    known = data["objects"][first].class_name
    scene = tmp_path / "typo.yaml"
    scene.write_text(text.replace(f"{first}: {{class: {known},", f"{first}: {{class: {known}x,"),
                     encoding="utf-8")
    reason = (f"{scene}: objects.{first}.class: '{known}x' is no Atlas class "
              f"(did you mean {known}")
    rc, out, err = run(capsys, "analyze", data["csv"], "--scene", scene, "--json")
    assert rc == 0
    match(json_lines(out), data["truth"], by_motion=False)
    lines = err.splitlines()  # the Atlas may add its own "no priors" warning
    assert lines[0].startswith(f"knowledge analyze: warning: {reason}"), err
    assert all(line.startswith("knowledge analyze: warning: ") for line in lines), err
    db = tmp_path / "m.db"
    rc, out, err = run(capsys, "replay", data["csv"], "--scene", scene, "--db", f"sqlite:///{db}")
    assert (rc, out) == (2, "")
    assert err.startswith(f"knowledge replay: error: {reason}") and err.count("\n") == 1, err
    assert not db.exists()


def _acceleration_bounds(out: str) -> list[float]:
    """The boundaries of the ``acceleration classes: 1 <= a m/s² < 2 <= b m/s² < 3`` line."""
    (line,) = [x for x in out.splitlines() if x.startswith("acceleration classes: ")]
    found = re.fullmatch(r"acceleration classes: 1 <= (\d+\.\d\d) m/s² < 2 <= (\d+\.\d\d) m/s² < 3"
                         r"( \(now, at revision \d+\))?", line)
    assert found, line
    return [float(found.group(1)), float(found.group(2))]


def _class_of(acc: float, bounds: list[float]) -> int:
    """Class of a maximal acceleration: a value equal to a boundary is in the lower class."""
    return 1 + sum(acc > b for b in bounds)


def test_tables_show_units_and_the_acceleration_class_boundaries(capsys, tmp_path, data):
    rc, out, err = run(capsys, "analyze", data["csv"], "--scene", data["scene"])
    assert rc == 0, err
    header = out.splitlines()[1]
    for column in ("t_start [s]", "t_end [s]", "max_acc [m/s²]", "pickup_speed [m/s]"):
        assert column in header
    bounds = _acceleration_bounds(out)
    rc, out, err = run(capsys, "analyze", data["csv"], "--scene", data["scene"], "--json")
    actions = json_lines(out)
    accs = [a["max_acceleration"] for a in actions]
    assert min(accs) - 0.005 <= bounds[0] < bounds[1] <= max(accs) + 0.005
    last = actions[-1]  # learned last: classified with the final boundaries
    if all(abs(last["max_acceleration"] - b) > 0.01 for b in bounds):
        assert last["acceleration_class"] == _class_of(last["max_acceleration"], bounds)

    url = f"sqlite:///{tmp_path / 'm.db'}"
    rc, out, err = run(capsys, "replay", data["csv"], "--scene", data["scene"], "--db", url)
    assert rc == 0, err
    assert f"learned {len(actions)} actions" in out and ", 1 recording, revision" in out
    for column in ("t_start [s]", "max_acc [m/s²]"):
        assert column in out.splitlines()[1]
    replay_bounds = _acceleration_bounds(out)
    rc, out, err = run(capsys, "show", SCENE_NAME, "--db", url)
    assert rc == 0, err
    for column in ("max_acc [m/s²]", "limit [m/s²]", "center x,y,z [m]", "radius [m]"):
        assert column in out
    assert _acceleration_bounds(out) == replay_bounds
    from working_memory.store import WorkingMemory

    with WorkingMemory(url, create=False) as memory:
        held = memory.knowledge(SCENE_NAME).acceleration.boundaries_
    assert replay_bounds == pytest.approx(held, abs=0.005)
    rc, out, err = run(capsys, "show", SCENE_NAME, "--db", url, "--revision", "2")
    assert rc == 0, err
    assert out.splitlines()[0].startswith("scene kitchen-test, revision 2, ")
    assert "(now, at revision" in out and _acceleration_bounds(out) == replay_bounds


def test_replay_json_says_which_recordings_were_already_in_memory(capsys, tmp_path, data):
    url = f"sqlite:///{tmp_path / 'm.db'}"
    rc, out, err = run(capsys, "replay", data["csv"], "--scene", data["scene"], "--db", url, "--json")
    assert rc == 0, err
    assert len(json_lines(out)) == len(data["truth"])
    rc, out, err = run(capsys, "replay", data["csv"], data["csv_nograsp"], "--scene", data["scene"],
                       "--db", url, "--json")
    assert rc == 0, err
    lines = json_lines(out)
    assert len(lines) == len(data["truth"]) + 1  # the new recording's actions, then the known one
    assert all("object" in a for a in lines[:-1])
    assert lines[-1] == {"recording": str(data["csv"]), "status": "already_in_memory",
                         "actions_added": 0}
    rc, out, err = run(capsys, "replay", data["csv"], "--scene", data["scene"], "--db", url)
    assert rc == 0, err
    assert out.startswith(f"{data['csv']}: already in memory, nothing added\n")
    assert ", 2 recordings, revision" in out


@pytest.fixture(scope="module")
def small_memory(data, tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('memory') / 'm.db'}"
    assert main(["replay", str(data["csv"]), "--scene", str(data["scene"]), "--db", url,
                 "--json"]) == 0
    return url


@pytest.mark.parametrize("argv, message", [
    (["--format", "png", "-o", "map.jpg"], "map.jpg: --format png writes .png files; got .jpg"),
    (["--format", "dot", "-o", "map.json"], "map.json: --format dot writes .dot or .gv files; got .json"),
    (["--format", "svg", "-o", "map.pdf"], "map.pdf: --format svg writes .svg files; got .pdf"),
    (["-o", "map.bmp"], "map.bmp: cannot tell the export format from the extension .bmp; name the "
                        "file .json, .graphml, .dot, .gv, .png, .jpg, .jpeg, .svg, .pdf, or give "
                        "--format json|graphml|dot|png|jpg|svg|pdf"),
    (["--format", "svg"], "--format svg needs -o FILE"),
])
def test_show_refuses_an_extension_its_format_does_not_write(capsys, tmp_path, small_memory, argv,
                                                              message, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run(capsys, "show", SCENE_NAME, "--db", small_memory, *argv)
    assert (rc, out, err) == (2, "", f"knowledge show: error: {message}\n")
    assert list(tmp_path.iterdir()) == []


def test_show_takes_the_format_from_the_extension(capsys, tmp_path, small_memory):
    files = {ext: tmp_path / f"map{ext}" for ext in (".json", ".graphml", ".dot", ".gv", ".png",
                                                     ".jpg", ".JPEG", ".svg", ".pdf")}
    for path in files.values():
        rc, out, err = run(capsys, "show", SCENE_NAME, "--db", small_memory, "-o", path)
        assert (rc, out) == (0, f"wrote {path}\n"), err
    assert json.loads(files[".json"].read_text(encoding="utf-8"))["graph"]["scene"] == SCENE_NAME
    assert nx.read_graphml(files[".graphml"]).number_of_nodes() > 0
    assert files[".dot"].read_text(encoding="utf-8").startswith("digraph")
    assert files[".gv"].read_text(encoding="utf-8") == files[".dot"].read_text(encoding="utf-8")
    assert files[".png"].read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    for ext in (".jpg", ".JPEG"):  # pictures in the format their name asks for
        assert files[ext].read_bytes().startswith(b"\xff\xd8\xff")
    assert b"<svg" in files[".svg"].read_bytes()[:1000]
    assert files[".pdf"].read_bytes().startswith(b"%PDF-")
    rc, out, err = run(capsys, "show", SCENE_NAME, "--db", small_memory, "-o", tmp_path / "map",
                       "--json")  # no extension: JSON, as before
    assert rc == 0, err
    assert json_lines(out)[0]["format"] == "json"
    assert json.loads((tmp_path / "map").read_text(encoding="utf-8"))["graph"]["scene"] == SCENE_NAME


def test_scene_file_messages_show_numbers_plainly(capsys, tmp_path, data):
    scene = tmp_path / "s.yaml"
    scene.write_text("scene: s\ngravity: [0, 0.0, 0]\n", encoding="utf-8")
    rc, out, err = run(capsys, "analyze", data["csv"], "--scene", scene)
    assert (rc, out) == (2, "")
    assert err == (f"knowledge analyze: error: {scene}, line 2: gravity: expected 3 numbers, not "
                   f"all zero; got [0, 0.0, 0]\n")


def test_analyze_learns_what_replay_learns_into_a_new_scene(capsys, tmp_path, data):
    argv = [data["csv"], data["csv_nograsp"], "--scene", data["scene"]]
    rc, out, err = run(capsys, "analyze", *argv, "--json")
    assert rc == 0, err
    analyzed = json_lines(out)
    url = f"sqlite:///{tmp_path / 'm.db'}"
    rc, out, err = run(capsys, "replay", *argv, "--db", url, "--json")
    assert rc == 0, err
    replayed = json_lines(out)
    assert len(analyzed) == 2 * len(data["truth"])
    def unnumbered(a: dict) -> dict:  # what only a store has: revisions
        return {**a, "revision": None,
                "hypotheses": [{**h, "revision": None} for h in a["hypotheses"]]}

    assert [unnumbered(a) for a in replayed] == [unnumbered(a) for a in analyzed]  # areas too
    rc, out, err = run(capsys, "analyze", *argv)
    assert rc == 0, err
    rc, shown, err = run(capsys, "show", SCENE_NAME, "--db", url)
    assert rc == 0, err
    assert _acceleration_bounds(out) == _acceleration_bounds(shown)
