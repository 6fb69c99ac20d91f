"""``knowledge replay`` / ``knowledge show`` against the Working Memory, on SQLite and PostgreSQL.

The recordings are the paper's tracking protocol written as CSV logs (one per
object). Each test checks what the store holds against what the recordings
contain (numbers of actions, objects, places), not against figures computed by
the code under test.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from integration.cli import main
from integration.cli.analysis_commands import write_protocol_recordings
from integration.experiment import PROTOCOLS, protocol_scene
from integration.scene_file import scene_to_dict
from knowledge.errors import ConfigurationError
from working_memory import models
from working_memory.store import ObservedAction, WorkingMemory

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tracking_logs(tmp_path_factory):
    """The tracking protocol (seed 0) as 5 CSV logs plus its scene file, and its ground truth."""
    out = tmp_path_factory.mktemp("logs")
    protocol = PROTOCOLS["tracking"](0)
    scene = protocol_scene(protocol)
    paths = [str(p) for p in write_protocol_recordings(protocol, out)]
    scene_file = out / "scene.yaml"
    scene_file.write_text(yaml.safe_dump(scene_to_dict(scene), sort_keys=False), encoding="utf-8")
    per_object: dict[str, int] = {}
    for d in protocol.demonstrations:
        per_object[d.object] = per_object.get(d.object, 0) + 1
    places = {d.start_place for d in protocol.demonstrations} | {d.end_place for d in protocol.demonstrations}
    return {"paths": paths, "scene": str(scene_file), "scene_name": scene.name,
            "per_object": per_object, "n": len(protocol.demonstrations), "places": len(places)}


def run(argv, capsys) -> tuple[int, list[dict], str]:
    code = main(argv)
    out, err = capsys.readouterr()
    lines = [json.loads(line) for line in out.splitlines() if line.strip()]
    return code, lines, err


def show_json(url: str, scene: str, capsys, *extra) -> dict:
    code, lines, err = run(["show", scene, "--db", url, "--format", "json", *extra], capsys)
    assert code == 0, err
    assert len(lines) == 1
    return lines[0]


def consistency(url: str, scene: str) -> dict:
    """Invariants that hold after every committed transaction; returns the counts."""
    memory = WorkingMemory(url)
    try:
        engine = memory.engine
        with Session(engine) as s:
            row = s.execute(select(models.Scene).where(models.Scene.name == scene)).scalar_one()
            n_actions = s.scalar(select(func.count()).select_from(models.Action)
                                 .where(models.Action.scene_id == row.id))
            done = s.scalar(select(func.coalesce(func.sum(models.Recording.actions_done), 0))
                            .where(models.Recording.scene_id == row.id))
            numbers = list(s.execute(select(models.Revision.number)
                                     .where(models.Revision.scene_id == row.id)
                                     .order_by(models.Revision.number)).scalars())
            action_revisions = s.scalar(select(func.count()).select_from(models.Revision)
                                        .where(models.Revision.scene_id == row.id,
                                               models.Revision.kind == "action"))
            edge_total = s.scalar(select(func.coalesce(func.sum(models.EdgeRow.count), 0))
                                  .where(models.EdgeRow.scene_id == row.id))
            per_object = dict(s.execute(select(models.SceneObject.name, models.SceneObject.n_actions)
                                        .where(models.SceneObject.scene_id == row.id)).all())
            assert row.n_actions == n_actions == done == action_revisions
            assert numbers == list(range(1, row.revision + 1))  # contiguous, none lost
            unassigned = int(row.state.get("unassigned_actions", 0)) if row.state else 0
            assert edge_total + unassigned == n_actions
            assert sum(per_object.values()) == n_actions
            return {"actions": n_actions, "revision": row.revision, "per_object": per_object}
    finally:
        memory.close()


@pytest.fixture(scope="module")
def reference(tracking_logs, tmp_path_factory):
    """One clean replay into SQLite: its show JSON."""
    url = f"sqlite:///{tmp_path_factory.mktemp('ref') / 'ref.db'}"
    assert main(["replay", *tracking_logs["paths"], "--scene", tracking_logs["scene"], "--db", url,
                 "--json"]) == 0
    from integration.cli.map_output import write_map

    memory = WorkingMemory(url)
    G = memory.functionality_map(tracking_logs["scene_name"])
    memory.close()
    from knowledge.maps.export import to_node_link
    del write_map
    return {"url": url, "map": to_node_link(G)}


def _comparable(data: dict) -> dict:
    """The contract's content of a show JSON, for comparing two memories."""
    nodes = {n["id"]: [round(v, 9) for v in n["center"]] for n in data["nodes"]}
    edges = {(e["source"], e["target"], e["object"], e["grasp"]):
             (e["count"], e["mode"], e["path"], e["rotation"]) for e in data["edges"]}
    objects = {k: (v["class"], v["state"], v["max_acceleration"], v["allow_rotation"],
                   v["acceleration_classes"]) for k, v in data["graph"]["objects"].items()}
    return {"nodes": nodes, "edges": edges, "objects": objects, "actions": data["graph"]["actions"]}


def test_replay_builds_memory_and_replaying_again_adds_nothing(db_url, tracking_logs, capsys):
    logs = tracking_logs
    code, lines, err = run(["replay", *logs["paths"], "--scene", logs["scene"], "--db", db_url,
                            "--json"], capsys)
    assert code == 0, err
    assert len(lines) == logs["n"]
    revisions = [line["revision"] for line in lines]
    assert revisions == sorted(revisions) and len(set(revisions)) == len(revisions)
    # the protocol's sequences change how objects are handled: what surprised is stored
    printed = [(line["object"], s["kind"], s["hypothesis"]) for line in lines
               for s in line["surprises"]]
    assert printed
    memory = WorkingMemory(db_url)
    try:
        stored = memory.surprises(logs["scene_name"])
    finally:
        memory.close()
    assert [(s["object"], s["kind"], s["hypothesis"]) for s in stored] == printed
    order = [(line["t_end"], line["object"]) for line in lines]  # the learning order
    assert order == sorted(order)
    for line in lines:
        assert line["start_area"] is not None and line["end_area"] is not None
        assert line["acceleration_class"] in (1, 2, 3)
    counts = consistency(db_url, logs["scene_name"])
    assert counts["per_object"] == logs["per_object"]

    data = show_json(db_url, logs["scene_name"], capsys)
    g = data["graph"]
    assert g["scene"] == logs["scene_name"] and g["revision"] == counts["revision"]
    assert g["actions"] == logs["n"]
    assert len(data["nodes"]) == logs["places"]  # one Location Area per place of the protocol
    assert all(len(n["center"]) == 3 for n in data["nodes"])
    for e in data["edges"]:
        assert e["count"] == sum(e["mode"].values()) == sum(e["path"].values()) \
            == sum(e["rotation"].values())
    for o in g["objects"].values():
        assert {"class", "state", "max_acceleration", "allow_rotation",
                "acceleration_classes"} <= set(o)
        assert o["class"] is not None
    # An object's container counts the actions of its current state; a confirmed state
    # change (the protocol empties the cups) starts a new container, the old one is kept.
    memory = WorkingMemory(db_url)
    try:
        k = memory.knowledge(logs["scene_name"])
        confirmed = {h["object"] for h in memory.hypotheses(logs["scene_name"])
                     if h["status"] == "confirmed" and h["kind"] == "state_change"}
    finally:
        memory.close()
    assert confirmed  # the protocol's tilted sequences empty at least one object
    for name, o in g["objects"].items():
        assert k.actions_of(name) == logs["per_object"][name]
        if name in confirmed:
            assert 0 < o["n_actions"] < logs["per_object"][name]
        else:
            assert o["n_actions"] == logs["per_object"][name]

    # Again: recognised by content, nothing added, one line per recording skipped.
    code, lines, err = run(["replay", *logs["paths"], "--scene", logs["scene"], "--db", db_url,
                            "--json"], capsys)
    assert code == 0, err
    assert lines == [{"recording": p, "status": "already_in_memory", "actions_added": 0}
                     for p in logs["paths"]]
    assert consistency(db_url, logs["scene_name"]) == counts
    assert show_json(db_url, logs["scene_name"], capsys) == data


def test_same_content_under_another_name_is_recognised(tracking_logs, tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'm.db'}"
    first = tracking_logs["paths"][0]
    copy = tmp_path / "renamed.csv"
    copy.write_bytes(Path(first).read_bytes())
    code, lines, _ = run(["replay", first, "--scene", tracking_logs["scene"], "--db", url, "--json"],
                         capsys)
    assert code == 0 and lines
    code, lines2, _ = run(["replay", str(copy), "--scene", tracking_logs["scene"], "--db", url,
                           "--json"], capsys)
    assert code == 0 and lines2 == [{"recording": str(copy), "status": "already_in_memory",
                                     "actions_added": 0}]


def test_memory_matches_clean_replay_and_revision_history(db_url, tracking_logs, reference, capsys):
    """Another database, the same replay: the same knowledge; every past revision is viewable."""
    logs = tracking_logs
    assert main(["replay", *logs["paths"], "--scene", logs["scene"], "--db", db_url, "--json"]) == 0
    capsys.readouterr()
    live = show_json(db_url, logs["scene_name"], capsys)
    assert _comparable(live) == _comparable(reference["map"])
    head = live["graph"]["revision"]
    as_of_head = show_json(db_url, logs["scene_name"], capsys, "--revision", str(head))
    assert _comparable(as_of_head) == _comparable(live)
    # Part-way: as many actions as action revisions up to there.
    memory = WorkingMemory(db_url)
    revs = memory.revisions(logs["scene_name"])
    memory.close()
    assert [r["number"] for r in revs] == list(range(1, head + 1))
    mid = revs[len(revs) // 2]["number"]
    n_mid = sum(1 for r in revs if r["number"] <= mid and r["kind"] == "action")
    as_of_mid = show_json(db_url, logs["scene_name"], capsys, "--revision", str(mid))
    assert as_of_mid["graph"]["revision"] == mid
    assert as_of_mid["graph"]["actions"] == n_mid
    assert sum(e["count"] for e in as_of_mid["edges"]) <= n_mid < logs["n"]
    kinds = {r["kind"] for r in revs}
    assert {"object_registered", "area_created", "action"} <= kinds
    assert as_of_mid != as_of_head
    code, _, err = run(["show", logs["scene_name"], "--db", db_url, "--revision", str(head + 1)],
                       capsys)
    assert code == 2 and "revision" in err


def test_show_exports_every_format(tracking_logs, reference, tmp_path, capsys):
    url, scene = reference["url"], tracking_logs["scene_name"]
    for fmt in ("json", "graphml", "dot", "png"):
        out = tmp_path / f"map.{fmt}"
        code = main(["show", scene, "--db", url, "--format", fmt, "-o", str(out)])
        assert code == 0
        assert out.stat().st_size > 100
    capsys.readouterr()
    import networkx as nx

    G = nx.read_graphml(tmp_path / "map.graphml")
    assert G.number_of_nodes() == len(reference["map"]["nodes"])
    assert (tmp_path / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "digraph" in (tmp_path / "map.dot").read_text()
    code = main(["show", scene, "--db", url])  # tables
    out = capsys.readouterr().out
    assert code == 0 and "Object Containers" in out and "LA1" in out
    for fmt in ("dot", "graphml"):  # --json: the text comes wrapped in one JSON object
        code, lines, err = run(["show", scene, "--db", url, "--format", fmt, "--json"], capsys)
        assert code == 0 and len(lines) == 1, err
        assert lines[0]["format"] == fmt and lines[0]["scene"] == scene
        assert lines[0]["content"] == (tmp_path / f"map.{fmt}").read_text(encoding="utf-8")
    code, _, err = run(["show", "no-such-scene", "--db", url], capsys)
    assert code == 2 and "no scene 'no-such-scene'" in err and scene in err
    code, _, err = run(["show", scene, "--db", url, "--format", "png"], capsys)
    assert code == 2 and "-o" in err


def _dump(url: str) -> dict:
    """Every table's rows as plain tuples (for 'the store is exactly as before')."""
    from sqlalchemy import create_engine, inspect, text

    engine = create_engine(url)
    try:
        with engine.connect() as c:
            out = {}
            for table in sorted(inspect(c).get_table_names()):
                rows = c.execute(text(f'SELECT * FROM "{table}"')).all()
                out[table] = sorted(repr(tuple(r)) for r in rows)
            return out
    finally:
        engine.dispose()


def test_a_failing_action_leaves_the_store_as_it_was(db_url, tracking_logs):
    from integration.replay import plan_recordings
    from integration.scene_file import load_scene as _load_scene
    from knowledge.pipeline.presets import get_preset
    from knowledge.rotation.classifier import RotationClassifier

    scene = _load_scene(tracking_logs["scene"])
    preset = get_preset("default")
    memory = WorkingMemory(db_url)
    try:
        planned, _ = plan_recordings(tracking_logs["paths"][:1], scene, preset,
                                     RotationClassifier.load_packaged("default"), memory)
        pr = planned[0]
        memory.create_scene(scene)
        status = memory.add_recording(scene.name, pr.digest, source=pr.source, format="csv",
                                      n_actions=len(pr.actions))
        acts = [ObservedAction(status.id, a.index, a.record, a.trajectory) for a in pr.actions]
        memory.learn(scene.name, acts[:3])
        before = _dump(db_url)
        bad = replace(acts[4], record=replace(acts[4].record, mode="throw"))
        with pytest.raises(ConfigurationError, match="mode"):
            memory.learn(scene.name, [acts[3], bad])  # one transaction: the good one is undone too
        assert _dump(db_url) == before
        # The process's cached knowledge was discarded with the transaction: learning goes on
        # exactly as in a fresh process.
        out = memory.learn(scene.name, [acts[3]])
        fresh = WorkingMemory(db_url)
        try:
            assert fresh.knowledge(scene.name).functionality_map().graph["actions"] == 4
        finally:
            fresh.close()
        assert out[0].record.revision == consistency(db_url, scene.name)["revision"]
    finally:
        memory.close()


def test_bad_recording_or_scene_class_leaves_the_store_untouched(tracking_logs, tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'm.db'}"
    assert main(["replay", tracking_logs["paths"][0], "--scene", tracking_logs["scene"],
                 "--db", url]) == 0
    capsys.readouterr()
    before = _dump(url)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,object,x,y,z,qx,qy,qz,qw\nnot,a,number,,,,,,\n", encoding="utf-8")
    code, _, err = run(["replay", tracking_logs["paths"][1], str(bad), "--scene",
                        tracking_logs["scene"], "--db", url], capsys)
    assert code == 2 and str(bad) in err and len(err.strip().splitlines()) == 1
    assert _dump(url) == before

    scene = yaml.safe_load(Path(tracking_logs["scene"]).read_text())
    first = next(iter(scene["objects"]))
    scene["objects"][first]["class"] = "cupp"
    bad_scene = tmp_path / "scene.yaml"
    bad_scene.write_text(yaml.safe_dump(scene), encoding="utf-8")
    code, _, err = run(["replay", tracking_logs["paths"][1], "--scene", str(bad_scene), "--db", url],
                       capsys)
    assert code == 2 and f"objects.{first}.class" in err and "cup" in err and str(bad_scene) in err
    assert _dump(url) == before


def test_interrupted_replay_resumes(tracking_logs, reference, tmp_path, capsys):
    """Half of the actions learned (by the Python API), then the CLI finishes the job."""
    from integration.replay import plan_recordings
    from integration.scene_file import load_scene as _load_scene
    from knowledge.pipeline.learning import learning_order
    from knowledge.pipeline.presets import get_preset
    from knowledge.rotation.classifier import RotationClassifier

    url = f"sqlite:///{tmp_path / 'm.db'}"
    scene = _load_scene(tracking_logs["scene"])
    memory = WorkingMemory(url)
    planned, _ = plan_recordings(tracking_logs["paths"], scene, get_preset("default"),
                                 RotationClassifier.load_packaged("default"), memory)
    memory.create_scene(scene)
    todo = []
    for pr in planned:
        st = memory.add_recording(scene.name, pr.digest, source=pr.source, format="csv",
                                  n_actions=len(pr.actions))
        todo += [ObservedAction(st.id, a.index, a.record, a.trajectory) for a in pr.actions]
    todo.sort(key=lambda a: learning_order(a.record, a.recording_id, a.index))
    k = len(todo) // 2
    memory.learn(scene.name, todo[:k])
    memory.close()
    code, lines, err = run(["replay", *tracking_logs["paths"], "--scene", tracking_logs["scene"],
                            "--db", url, "--json"], capsys)
    assert code == 0, err
    assert len(lines) == tracking_logs["n"] - k
    assert _comparable(show_json(url, scene.name, capsys)) == _comparable(reference["map"])


KILLER = textwrap.dedent("""
    import os, signal, sys
    from sqlalchemy import event
    from sqlalchemy.engine import Engine

    kill_at = int(sys.argv[1])
    commits = [0]

    @event.listens_for(Engine, "commit")
    def _kill_before_commit(conn):
        commits[0] += 1
        if commits[0] == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)

    from integration.cli import main
    sys.exit(main(sys.argv[2:]))
""")


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("KNOWLEDGE_DB", None)
    return env


@pytest.mark.slow
def test_kill_mid_replay_loses_nothing_and_resumes(db_url, tracking_logs, reference, tmp_path, capsys):
    """SIGKILL inside a transaction (before its commit): the store is as after the previous one."""
    script = tmp_path / "killer.py"
    script.write_text(KILLER, encoding="utf-8")
    argv = ["replay", *tracking_logs["paths"], "--scene", tracking_logs["scene"], "--db", db_url,
            "--json"]
    proc = subprocess.run([sys.executable, str(script), "25", *argv], env=_env(), cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == -9, proc.stderr
    printed = [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]
    counts = consistency(db_url, tracking_logs["scene_name"])
    assert 0 < counts["actions"] < tracking_logs["n"]
    assert counts["actions"] == len(printed)  # every printed action was committed, no other
    code, lines, err = run(argv, capsys)
    assert code == 0, err
    assert len(lines) == tracking_logs["n"] - counts["actions"]
    assert _comparable(show_json(db_url, tracking_logs["scene_name"], capsys)) \
        == _comparable(reference["map"])


@pytest.mark.slow
def test_concurrent_replays_into_one_scene_lose_no_update(db_url, tracking_logs, tmp_path):
    """Three processes at once (one replays a file another also replays): counts add up."""
    paths = tracking_logs["paths"]
    groups = [paths[0:2], paths[2:4], [paths[4], paths[0]]]
    procs = [subprocess.Popen([sys.executable, "-m", "integration.cli", "replay", *g, "--scene",
                               tracking_logs["scene"], "--db", db_url, "--json"], env=_env(),
                              cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for g in groups]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err
    lines = [json.loads(line) for out, _ in outs for line in out.splitlines() if line.strip()]
    # a file that one process finished before another reached it is one status line there
    status = [line for line in lines if "status" in line]
    assert all(line["status"] == "already_in_memory" and line["actions_added"] == 0
               for line in status)
    printed = len(lines) - len(status)
    counts = consistency(db_url, tracking_logs["scene_name"])
    assert counts["actions"] == tracking_logs["n"] == printed
    assert counts["per_object"] == tracking_logs["per_object"]
    memory = WorkingMemory(db_url)
    try:
        with Session(memory.engine) as s:
            assert all(s.execute(select(models.Recording.complete)).scalars())
            assert s.scalar(select(func.count()).select_from(models.Recording)) == len(paths)
    finally:
        memory.close()


def test_replay_of_ros_bags_and_again(tmp_path, capsys):
    """A ROS 1 bag and a ROS 2 bag folder, each one action of a cup: both learned, once."""
    from integration.demonstrations import continuous_log
    from tests.test_cli import _write_pose_bag

    rec, truth = continuous_log(1, 1, 60.0, with_grasp_flag=False)
    (body,) = rec.bodies.values()
    tr = body.trajectory
    paths = []
    for i, flavour in enumerate(("ros1", "ros2")):
        gt = truth[i]
        lo = truth[i - 1].t_end if i else tr.t[0]
        t0 = max(lo, gt.t_start - 3.0)
        t1 = min(gt.t_end + 3.0, 0.5 * (gt.t_end + truth[i + 1].t_start))
        keep = (tr.t >= t0) & (tr.t <= t1)
        path = tmp_path / ("take.bag" if flavour == "ros1" else "take_ros2")
        _write_pose_bag(path, flavour, "/cup/pose", tr.t[keep], tr.position[keep], tr.orientation[keep])
        paths.append(str(path))
    scene = tmp_path / "scene.yaml"
    scene.write_text("scene: bags\nobjects:\n  cup: {class: cup, grasp: handle}\n", encoding="utf-8")
    url = f"sqlite:///{tmp_path / 'm.db'}"
    code, lines, err = run(["replay", *paths, "--scene", str(scene), "--db", url, "--json"], capsys)
    assert code == 0, err
    assert len(lines) == 2
    for line, gt in zip(lines, truth):
        assert line["object"] == "cup" and line["class"] == "cup"
        assert line["mode"] == gt.mode and line["path"] == gt.path
        assert gt.t_start - 0.25 <= line["t_start"] < line["t_end"] <= gt.t_end + 0.25
    code, again, err = run(["replay", *paths, "--scene", str(scene), "--db", url, "--json"], capsys)
    assert code == 0, err
    assert again == [{"recording": p, "status": "already_in_memory", "actions_added": 0} for p in paths]
    data = show_json(url, "bags", capsys)
    assert data["graph"]["actions"] == 2
    assert data["graph"]["objects"]["cup"]["n_actions"] == 2


def test_stored_trajectories_are_the_segments(tracking_logs, reference):
    """The actions keep their trajectories (for re-learning): as segmented, at float32 precision."""
    from integration.readers import read_recording
    from integration.scene_file import load_scene as _load_scene
    from knowledge.pipeline.presets import get_preset
    from knowledge.segmentation import segment_recording

    scene = _load_scene(tracking_logs["scene"])
    path = tracking_logs["paths"][0]
    segments = segment_recording(read_recording(path), scene, get_preset("default").segmentation)
    memory = WorkingMemory(reference["url"])
    try:
        stored = [a for a in memory.iter_actions(scene.name, trajectories=True)
                  if a["recording"] == path]
    finally:
        memory.close()
    assert len(stored) == len(segments)
    for a, seg in zip(sorted(stored, key=lambda a: a["index"]), segments):
        tr, ref = a["trajectory"], seg.trajectory
        assert a["n_samples"] == len(ref.t)
        np.testing.assert_array_equal(tr.t, ref.t)
        np.testing.assert_allclose(tr.position, ref.position, atol=1e-6)
        np.testing.assert_allclose(tr.orientation, ref.orientation, atol=1e-6)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_on_a_terminal_only_without_json(tracking_logs, tmp_path, monkeypatch, capsys):
    argv = ["replay", tracking_logs["paths"][0], "--scene", tracking_logs["scene"]]
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    assert main([*argv, "--db", f"sqlite:///{tmp_path / 'a.db'}"]) == 0
    assert "replaying into" in term.getvalue() and "#" in term.getvalue()
    assert f"/{tracking_logs['per_object'][next(iter(tracking_logs['per_object']))]}" in term.getvalue()
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    assert main([*argv, "--db", f"sqlite:///{tmp_path / 'b.db'}", "--json"]) == 0
    assert "replaying into" not in term.getvalue()
    capsys.readouterr()


def test_a_scene_keeps_its_preset(tracking_logs, reference, tmp_path, capsys):
    import shutil

    db = tmp_path / "m.db"
    shutil.copy(reference["url"][len("sqlite:///"):], db)
    url = f"sqlite:///{db}"
    before = _dump(url)
    code, lines, err = run(["replay", tracking_logs["paths"][0], "--scene", tracking_logs["scene"],
                            "--db", url, "--preset", "paper-tracking", "--json"], capsys)
    assert code == 2 and lines == []
    assert "preset 'default'" in err and "--preset default" in err
    assert _dump(url) == before


def test_an_existing_scene_goes_on_with_its_own_preset(tracking_logs, tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'm.db'}"
    first, second = tracking_logs["paths"][:2]
    code, lines, err = run(["replay", first, "--scene", tracking_logs["scene"], "--db", url,
                            "--preset", "paper-tracking", "--json"], capsys)
    assert code == 0 and lines, err
    code, lines, err = run(["replay", second, "--scene", tracking_logs["scene"], "--db", url,
                            "--json"], capsys)  # no --preset: the scene's own
    assert code == 0 and lines, err
    memory = WorkingMemory(url)
    try:
        assert memory.scene_info(tracking_logs["scene_name"])["preset"] == "paper-tracking"
    finally:
        memory.close()
