"""``knowledge transfer`` and the automatic transfer of ``replay`` / ``monitor`` (issue 10).

On SQLite and PostgreSQL (``db_url``), through :func:`integration.cli.main`:
the transfer prints its match (text and ``--json``: one object for the match,
one per transferred area); a dissimilar layout and an existing target are
refused with one line and exit 2, the store byte for byte as before; the
first replay of a new similar scene seeds it (a JSON line / a stderr line),
``--no-transfer`` does not; the monitor seeds alike; ``show`` names where each
Object Container's evidence came from, ``revisions`` the transfer's cause.
"""

from __future__ import annotations

import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from integration.cli import main
from integration.demonstrations import continuous_log, continuous_log_scene
from integration.demonstrations.layouts import (
    LayoutChange,
    dissimilar_scene,
    moved_recording,
    moved_scene,
    renamed_objects,
)
from integration.readers.csv_log import write_csv_log
from integration.scene_file import scene_to_dict
from knowledge.records.scene import Scene
from tests.test_replay import _dump
from working_memory.store import WorkingMemory

N_OBJECTS = 3
#: The similar kitchen: turned 40 degrees the other way, 20 % smaller, shifted.
CHANGE = LayoutChange(np.deg2rad(-40.0), 0.8, np.array([-1.0, 2.0, -0.05]))


def _write_scene(path: Path, scene: Scene) -> str:
    path.write_text(yaml.safe_dump(scene_to_dict(scene), sort_keys=False), encoding="utf-8")
    return str(path)


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict:
    """Scene files and logs: a source kitchen, the same layout moved and renamed, another kitchen."""
    out = tmp_path_factory.mktemp("transfer_cli")
    scene = replace(continuous_log_scene(N_OBJECTS), name="home")
    rec, _ = continuous_log(21, N_OBJECTS, 150.0)
    write_csv_log(out / "home.csv", rec)
    rename = renamed_objects(scene)
    target = moved_scene(scene, CHANGE, name="flat", rename=rename)
    other, _ = continuous_log(22, N_OBJECTS, 90.0)
    write_csv_log(out / "flat.csv", moved_recording(other, CHANGE, rename))
    return {
        "home": _write_scene(out / "home.yaml", scene), "home_log": str(out / "home.csv"),
        "flat": _write_scene(out / "flat.yaml", target), "flat_log": str(out / "flat.csv"),
        "flat2": _write_scene(out / "flat2.yaml", replace(target, name="flat-2")),
        "odd": _write_scene(out / "odd.yaml", dissimilar_scene(scene, name="odd", seed=5,
                                                               rename=rename)),
        "target": target}


def run(argv: list[str], capsys) -> tuple[int, list[dict], str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    lines = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    return code, lines, out, err


def learned_home(db_url: str, files: dict, capsys) -> None:
    code, _, _, err = run(["replay", files["home_log"], "--scene", files["home"], "--db", db_url],
                          capsys)
    assert code == 0, err


def test_transfer_prints_the_match_and_the_areas(db_url, files, capsys):
    learned_home(db_url, files, capsys)
    code, lines, _, err = run(["transfer", "home", "--to", files["flat"], "--db", db_url, "--json"],
                              capsys)
    assert code == 0, err
    match, *areas = lines
    assert match["source"] == "home" and match["scene"] == "flat" and match["revision"] == 1
    with WorkingMemory(db_url) as memory:
        assert match["source_revision"] == memory.scene_info("home")["revision"]
        assert memory.scene_info("flat")["areas"] == len(areas) == match["areas"] > 0
        [rev] = memory.revisions("flat")
        assert rev["kind"] == "transferred"
    m = match["match"]
    assert {(p["source"], p["target"]) for p in m["pairs"]} == {("table", "table"),
                                                                 ("shelf", "shelf")}
    assert all(p["score"] > 0.5 for p in m["pairs"])
    assert m["transform"]["scale"] == pytest.approx(CHANGE.scale, rel=0.05)
    assert np.rad2deg(m["transform"]["yaw_rad"]) == pytest.approx(-40.0, abs=3.0)
    assert match["edges"] > 0 and match["areas_left_behind"] == []
    for a in areas:
        assert set(a) >= {"scene", "source_area", "area", "center", "radius", "surface"}
        assert a["surface"] in {"table", "shelf"}

    # text: the pairs with their scores, the transform, what came along and stayed behind
    code, _, out, err = run(["transfer", "home", "--to", files["flat2"], "--db", db_url], capsys)
    assert code == 0, err
    assert "surfaces matched: 2 pairs" in out and "table" in out and "shelf" in out
    assert "transform: scale 0.8" in out and "-40." in out
    assert f"came along: {len(areas)} Location Area" in out
    assert "stayed behind: 0 Location Areas" in out
    code, _, out, _ = run(["revisions", "flat", "--db", db_url], capsys)
    assert "transfer from home (revision" in out


def test_refused_transfers_exit_2_with_one_line_and_write_nothing(db_url, files, capsys):
    learned_home(db_url, files, capsys)
    before = _dump(db_url)
    code, lines, out, err = run(["transfer", "home", "--to", files["odd"], "--db", db_url, "--json"],
                                capsys)
    assert code == 2 and out == "" and lines == []
    assert err.count("\n") == 1 and "odd.yaml" in err and "below the threshold" in err
    assert _dump(db_url) == before
    code, _, _, err = run(["transfer", "home", "--to", files["home"], "--db", db_url], capsys)
    assert code == 2 and err.count("\n") == 1 and "'home' is already in the Working Memory" in err
    assert _dump(db_url) == before
    code, _, _, err = run(["transfer", "nowhere", "--to", files["flat"], "--db", db_url], capsys)
    assert code == 2 and "no scene 'nowhere'" in err
    assert _dump(db_url) == before


def test_first_replay_of_a_new_similar_scene_seeds_it(db_url, files, capsys):
    learned_home(db_url, files, capsys)
    code, lines, _, err = run(["replay", files["flat_log"], "--scene", files["flat"], "--db", db_url,
                               "--json"], capsys)
    assert code == 0, err
    first = lines[0]["transfer"]
    assert first["source"] == "home" and first["transferred"] is True
    assert first["score"] >= first["threshold"]
    assert all("transfer" not in line for line in lines[1:])
    with WorkingMemory(db_url) as memory:
        revs = memory.revisions("flat")
        assert revs[0]["kind"] == "transferred"
        seeded = {a for a in memory.functionality_map("flat", revision=1).nodes}
    # the first action's start is predicted from the transferred map: a known area
    assert lines[1]["start_area"] in seeded
    # text mode: one line on stderr
    code, _, out, err = run(["replay", files["flat_log"], "--scene", files["flat2"], "--db", db_url],
                            capsys)
    assert code == 0
    assert "knowledge replay: scene flat-2 is new: seeded from" in err
    assert "seeded" not in out


def test_no_transfer_starts_from_the_atlas(db_url, files, capsys):
    learned_home(db_url, files, capsys)
    code, lines, _, err = run(["replay", files["flat_log"], "--scene", files["flat"], "--db", db_url,
                               "--json", "--no-transfer"], capsys)
    assert code == 0, err
    assert all("transfer" not in line for line in lines)
    with WorkingMemory(db_url) as memory:
        kinds = [r["kind"] for r in memory.revisions("flat")]
    assert "transferred" not in kinds and kinds[0] == "object_registered"


def test_a_dissimilar_new_scene_is_not_seeded(db_url, files, capsys):
    learned_home(db_url, files, capsys)
    code, lines, _, err = run(["replay", files["flat_log"], "--scene", files["odd"], "--db", db_url,
                               "--json"], capsys)
    assert code == 0, err
    assert lines[0]["transfer"]["transferred"] is False
    assert lines[0]["transfer"]["score"] < lines[0]["transfer"]["threshold"]
    with WorkingMemory(db_url) as memory:
        assert "transferred" not in [r["kind"] for r in memory.revisions("odd")]


def test_monitor_of_a_new_similar_scene_seeds_it_as_replay_does(db_url, files, capsys,
                                                                 monkeypatch, tmp_path):
    learned_home(db_url, files, capsys)
    monkeypatch.setattr("sys.stdin", io.TextIOWrapper(io.BytesIO(
        Path(files["flat_log"]).read_bytes()), encoding="utf-8"))
    code, lines, _, err = run(["monitor", "-", "--scene", files["flat"], "--db", db_url, "--json"],
                              capsys)
    assert code == 0, err
    assert lines[0]["transfer"]["transferred"] is True
    with WorkingMemory(db_url) as memory:
        monitored = memory.functionality_map("flat")
        assert memory.revisions("flat")[0]["kind"] == "transferred"
    # replay of the same log into another memory of the same source: the same seed, the same map
    other = f"sqlite:///{tmp_path / 'other.db'}"
    learned_home(other, files, capsys)
    code, lines, _, err = run(["replay", files["flat_log"], "--scene", files["flat"], "--db",
                               other, "--json"], capsys)
    assert code == 0, err
    assert lines[0]["transfer"]["transferred"] is True
    with WorkingMemory(other) as memory:
        replayed = memory.functionality_map("flat")
    assert monitored.graph["actions"] == replayed.graph["actions"] > 0
    assert sorted(monitored.nodes) == sorted(replayed.nodes)
    for n in monitored.nodes:
        assert monitored.nodes[n]["center"] == pytest.approx(replayed.nodes[n]["center"], abs=1e-6)
    assert {(u, v, k): d["count"] for u, v, k, d in monitored.edges(keys=True, data=True)} == \
        {(u, v, k): d["count"] for u, v, k, d in replayed.edges(keys=True, data=True)}


def test_show_names_where_each_containers_evidence_came_from(db_url, files, capsys):
    learned_home(db_url, files, capsys)
    code, _, _, err = run(["replay", files["flat_log"], "--scene", files["flat"], "--db", db_url],
                          capsys)
    assert code == 0, err
    code, _, out, _ = run(["show", "flat", "--db", db_url], capsys)
    assert "evidence from" in out
    assert "transferred + " in out and "observed here" in out
    code, _, out, _ = run(["show", "flat", "--db", db_url, "--revision", "1"], capsys)
    assert code == 0
    code, lines, _, _ = run(["show", "flat", "--db", db_url, "--json"], capsys)
    objects = lines[0]["graph"]["objects"]
    assert {d["provenance"] for d in objects.values()} == {"transferred"}
    assert all(0 < d["transferred_actions"] < d["n_actions"] for d in objects.values())
    code, _, out, _ = run(["show", "home", "--db", db_url], capsys)
    assert "Atlas + " in out
