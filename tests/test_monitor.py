"""The live monitor learns from a stream what ``replay`` learns from the finished file.

Generated multi-object logs (grasp flag, tracked hands, motion only) go
through the monitor from a stream -- an in-memory text stream, a pipe into a
subprocess, a file appended to while it is followed -- into one SQLite memory,
and through ``replay`` into another; the action lines, Object Containers and
Functionality Maps are compared. Scripted logs put a short action of one
object inside a long action of another and let actions of different objects
overlap: both learn by release, and the monitor learns the short one while
the long one goes on. Also: a stream cut mid-action, bad lines, a refused
batch preset, Ctrl-C and a killed monitor.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

import integration.monitor as monitor_module
from atlas import default_atlas
from integration.cli import monitor_command
from integration.cli.errors import run_command
from integration.cli.parser import build_parser
from integration.demonstrations import continuous_log, continuous_log_scene
from integration.demonstrations.continuous import CONTINUOUS_PLACES
from integration.demonstrations.rig import KITCHEN_RIG
from integration.monitor import (
    Monitor,
    MonitorParams,
    StreamReader,
    _early_hands_horizon,
    follow_chunks,
    read_chunks,
    release_horizon,
    run_monitor,
)
from integration.readers.csv_log import read_csv_log, write_csv_log
from integration.replay import replay
from integration.scene_file import scene_to_dict
from knowledge.errors import RecordingError
from knowledge.pipeline.presets import get_preset
from knowledge.rotation.classifier import RotationClassifier
from knowledge.segmentation import segment_recording
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory
from working_memory.store import WorkingMemory

REPO = Path(__file__).resolve().parents[1]
PRESET = get_preset("default")


@pytest.fixture(scope="module")
def model():
    return RotationClassifier.load_packaged("default")


def _log(tmp: Path, how: str, seed: int = 4, duration_s: float = 90.0):
    """A 3-object continuous log segmented by ``how``, its CSV file and its scene."""
    rec, truth = continuous_log(seed, 3, duration_s, with_grasp_flag=how == "grasped",
                                with_hands=how == "hands")
    path = tmp / f"log-{how}-{seed}.csv"
    write_csv_log(path, rec)
    return path, continuous_log_scene(3, with_hands=how == "hands"), truth


#: A scripted log's actions: (object, hand, grasp, release, from place, to place), s. Each
#: object once holds a long action (8 s) with a short one (1.6 s) of another object inside it
#: and a third overlapping its end; the last two are released at the same time.
SCRIPT = (
    ("cup-1", "HandLeft", 2.0, 10.0, "table-left", "table-center"),
    ("milk-2", "HandRight", 4.0, 5.6, "table-front", "table-right"),
    ("spoon-3", "HandRight", 8.0, 12.0, "shelf", "table-front"),
    ("milk-2", "HandLeft", 15.0, 23.0, "table-right", "table-left"),
    ("spoon-3", "HandRight", 17.0, 18.6, "table-front", "shelf"),
    ("cup-1", "HandRight", 21.0, 25.0, "table-center", "table-right"),
    ("spoon-3", "HandLeft", 28.0, 36.0, "shelf", "table-center"),
    ("cup-1", "HandRight", 30.0, 31.6, "table-right", "table-front"),
    ("milk-2", "HandRight", 34.0, 38.0, "table-left", "table-right"),
    ("milk-2", "HandRight", 41.0, 44.0, "table-right", "table-front"),
    ("cup-1", "HandLeft", 41.5, 44.0, "table-front", "shelf"),
)


def _min_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)


def _scripted_log(path: Path, how: str, rate_hz: float = 50.0, duration_s: float = 48.0,
                  script: tuple = SCRIPT, held_on_s: dict[int, float] | None = None):
    """The actions of ``script`` (:data:`SCRIPT`) as a log segmented by ``how``, and its scene.

    ``held_on_s``: per index into ``script``, seconds the hand keeps holding
    the object, at rest, after the scripted release before it withdraws.

    Each object is carried (a min-jerk transport lifted 12 cm, from 0.3 s
    after the grasp to 0.3 s before the release) by a hand that reaches for it
    in 0.8 s, holds it at a fixed offset and withdraws in 0.8 s; 0.5 mm
    tracker noise, frame times with 1 ms jitter (a tracker's clock: window
    edges do not fall exactly on sample times, see docs/monitor.md).
    ``grasped``: the flag is set from grasp to release; ``hands``: the hands
    are tracked; ``motion``: neither.
    """
    rng = np.random.default_rng(11)
    t = np.arange(round(duration_s * rate_hz)) / rate_hz
    n = len(t)
    jitter = np.clip(rng.normal(0.0, 1e-3, n), -3e-3, 3e-3)
    slot = {"cup-1": (0.02, 0.0, 0.05), "milk-2": (0.0, 0.03, 0.05), "spoon-3": (-0.02, -0.02, 0.05)}
    pos = {name: np.tile(CONTINUOUS_PLACES[next((a[4] for a in script if a[0] == name), "shelf")]
                         + slot[name], (n, 1)) for name in slot}
    held = {name: np.zeros(n, dtype=bool) for name in slot}
    rest = {"HandLeft": np.array([-0.3, -0.6, 0.9]), "HandRight": np.array([0.3, -0.6, 0.9])}
    hands = {h: np.tile(p, (n, 1)) for h, p in rest.items()}
    grip = np.array([0.0, -0.12, 0.06])
    for i, (name, hand, grasp, release, a, b) in enumerate(script):
        p0, p1 = CONTINUOUS_PLACES[a] + slot[name], CONTINUOUS_PLACES[b] + slot[name]
        u = _min_jerk((t - grasp - 0.3) / (release - grasp - 0.6))
        moving = t >= grasp + 0.3
        pos[name][moving] = (p0 + u[:, None] * (p1 - p0))[moving]
        pos[name][moving, 2] += 0.12 * np.sin(np.pi * u[moving])
        release += (held_on_s or {}).get(i, 0.0)
        during = (t >= grasp) & (t <= release)
        held[name] |= during
        reach = (t >= grasp - 0.8) & (t < grasp)
        hands[hand][reach] = rest[hand] + _min_jerk((t[reach] - grasp + 0.8) / 0.8)[:, None] \
            * (p0 + grip - rest[hand])
        hands[hand][during] = pos[name][during] + grip
        back = (t > release) & (t <= release + 0.8)
        hands[hand][back] = p1 + grip + _min_jerk((t[back] - release) / 0.8)[:, None] \
            * (rest[hand] - p1 - grip)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    t = t + jitter
    bodies = {name: TrackedBody(name, Trajectory(t, p + rng.normal(0.0, 5e-4, (n, 3)), q, name=name),
                                held[name] if how == "grasped" else None)
              for name, p in pos.items()}
    if how == "hands":
        bodies.update({h: TrackedBody(h, Trajectory(t, p + rng.normal(0.0, 5e-4, (n, 3)), q, name=h))
                       for h, p in hands.items()})
    write_csv_log(path, Recording(str(path), bodies))
    return path, continuous_log_scene(3, with_hands=how == "hands")


#: A let-go log's transports of cup-1: (hand, grasp, release, from place, to place), s.
LET_GO = (
    ("HandLeft", 2.0, 4.5, "table-left", "table-center"),
    ("HandRight", 7.0, 9.5, "table-center", "table-right"),
    ("HandRight", 12.0, 14.0, "table-right", "table-front"),
    ("HandLeft", 17.0, 19.5, "table-front", "table-left"),
    ("HandLeft", 22.0, 24.0, "table-left", "table-center"),
)


def _let_go_log(path: Path, *, regrip_after_s: float | None = None, rate_hz: float = 50.0,
                duration_s: float = 28.0):
    """Transports of one object (:data:`LET_GO`) whose hand lets go as the object arrives.

    The object moves (min-jerk, lifted 10 cm) from 0.3 s after the grasp to
    the release; the hand holds it at a fixed offset, and at the release
    withdraws in 0.4 s to a rest 0.6 m or more from every place. With
    ``regrip_after_s`` the other hand, waiting half a metre from the object,
    takes it that long after the first let go of it at the end of the second
    transport, and makes the third transport from there: with less than
    ``max_flag_gap_s`` between the two holds the segmentation bridges them,
    one action. 0.5 mm tracker noise, 1 ms clock jitter.
    """
    rng = np.random.default_rng(5)
    t = np.arange(round(duration_s * rate_hz)) / rate_hz
    n = len(t)
    slot = np.array([0.02, 0.0, 0.05])
    plan = [list(a) for a in LET_GO]
    if regrip_after_s is not None:
        plan[2][0] = "HandLeft"
        plan[2][1] = plan[1][2] + regrip_after_s
    pos = np.tile(CONTINUOUS_PLACES[plan[0][3]] + slot, (n, 1))
    rest = {"HandLeft": np.array([-0.7, -0.9, 1.2]), "HandRight": np.array([0.7, -0.9, 1.2])}
    hands = {h: np.tile(p, (n, 1)) for h, p in rest.items()}
    grip = np.array([0.0, -0.15, 0.05])
    for _hand, grasp, release, a, b in plan:
        p0, p1 = CONTINUOUS_PLACES[a] + slot, CONTINUOUS_PLACES[b] + slot
        u = _min_jerk((t - grasp - 0.3) / (release - grasp - 0.3))
        moving = t >= grasp + 0.3
        pos[moving] = (p0 + u[:, None] * (p1 - p0))[moving]
        pos[moving, 2] += 0.10 * np.sin(np.pi * u[moving])
    for k, (hand, grasp, release, a, b) in enumerate(plan):
        p0, p1 = CONTINUOUS_PLACES[a] + slot, CONTINUOUS_PLACES[b] + slot
        reach_s = 0.8 if regrip_after_s is None or k != 2 else 0.0
        reach = (t >= grasp - reach_s) & (t < grasp)
        hands[hand][reach] = rest[hand] + _min_jerk((t[reach] - grasp + reach_s) / reach_s)[:, None] \
            * (p0 + grip - rest[hand])
        during = (t >= grasp) & (t <= release)
        hands[hand][during] = pos[during] + grip
        back = (t > release) & (t <= release + 0.4)
        hands[hand][back] = p1 + grip + _min_jerk((t[back] - release) / 0.4)[:, None] \
            * (rest[hand] - p1 - grip)
        if regrip_after_s is not None and k == 1:  # the other hand comes to wait nearby
            other = plan[2][0]
            near = (t >= release - 1.2) & (t < plan[2][1])
            side = p1 + np.array([0.0, -0.35, 0.35])
            hands[other][near] = rest[other] + _min_jerk((t[near] - release + 1.2) / 0.8)[:, None] \
                * (side - rest[other])
            take = (t >= release) & (t < plan[2][1])
            hands[other][take] = side + _min_jerk((t[take] - release) / regrip_after_s)[:, None] \
                * (p1 + grip - side)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    t = t + np.clip(rng.normal(0.0, 1e-3, n), -3e-3, 3e-3)
    bodies = {"cup-1": TrackedBody("cup-1", Trajectory(t, pos + rng.normal(0.0, 5e-4, (n, 3)), q,
                                                       name="cup-1"))}
    bodies.update({h: TrackedBody(h, Trajectory(t, p + rng.normal(0.0, 5e-4, (n, 3)), q, name=h))
                   for h, p in hands.items()})
    write_csv_log(path, Recording(str(path), bodies))
    return path, continuous_log_scene(3, with_hands=True)


def _replayed(path: Path, scene, model, url: str):
    with WorkingMemory(url, atlas=default_atlas()) as memory:
        summary = replay([str(path)], scene, PRESET, model, memory)
        return [a.record.to_json_dict() for a in summary.learned], memory.functionality_map(scene.name)


def _monitored(chunks, scene, model, url: str, *, complete: dict | None = None, **kw):
    """Monitor ``chunks``; ``complete`` receives (object, t_end) -> the stream time it was complete."""
    lines, stream_times = [], []
    with WorkingMemory(url, atlas=default_atlas()) as memory:
        mon = Monitor(scene, PRESET, model, memory, **kw)
        if complete is not None:
            measure = mon._measure

            def measured(segments):
                complete.update({(g.object, round(g.t_end, 6)): mon.stream_time for g in segments})
                measure(segments)

            mon._measure = measured

        def learned(a):
            lines.append(a.record.to_json_dict())
            stream_times.append(mon.stream_time)

        mon.on_learned = learned
        summary = run_monitor(chunks, mon)
        status = memory.recording(scene.name, mon._digest)
        return lines, memory.functionality_map(scene.name), summary, status, stream_times


def _close(a, b, path="") -> None:
    """``a == b``, floats to 1e-12 relative (see docs/monitor.md: the last bit of a sum)."""
    if isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15), f"{path}: {a} != {b}"
    elif isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        assert len(a) == len(b), f"{path}: {len(a)} != {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def _same_knowledge(G_replay, G_monitor) -> None:
    _close(G_replay.graph["objects"], G_monitor.graph["objects"], "objects")
    assert list(G_replay.nodes) == list(G_monitor.nodes)
    _close(dict(G_replay.nodes(data=True)), dict(G_monitor.nodes(data=True)), "nodes")
    _close({(u, v, k): d for u, v, k, d in G_replay.edges(keys=True, data=True)},
           {(u, v, k): d for u, v, k, d in G_monitor.edges(keys=True, data=True)}, "edges")
    assert G_replay.graph["actions"] == G_monitor.graph["actions"]


def _chunks(data: bytes, seed: int):
    """``data`` in pieces of 1..8000 bytes (seeded), cutting lines and ``\\r\\n`` anywhere."""
    rng = np.random.default_rng(seed)
    i = 0
    while i < len(data):
        n = int(rng.integers(1, 8000))
        yield data[i:i + n]
        i += n


@pytest.mark.parametrize("how", ["grasped", "hands", "motion"])
def test_monitor_learns_what_replay_learns(tmp_path, model, how):
    path, scene, truth = _log(tmp_path, how)
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    text = io.StringIO(path.read_text(encoding="utf-8"))
    got, G_monitor, summary, status, stream_times = _monitored(
        read_chunks(text), scene, model, f"sqlite:///{tmp_path / 'm.db'}", source=str(path))
    assert len(expected) >= 0.7 * len(truth)  # the log is not trivial: most true actions found
    assert got == expected  # every field, revisions too: same order, one transaction per action
    _same_knowledge(G_replay, G_monitor)
    assert summary.finished and summary.diverged == 0 and summary.learned == len(expected)
    assert status.complete and status.n_actions == status.actions_done == len(expected)
    # learned while the stream went on, not all at its end
    assert sum(t < stream_times[-1] for t in stream_times) >= len(got) // 2


def test_motion_actions_held_still_in_mid_air_are_learned_whole_as_replay_learns_them(tmp_path, model):
    """Tool rests (the object held still in mid-air up to 3 s, longer than the release horizon).

    The segmentation joins the two motions of each (nobody lets go in mid-air); the monitor
    must not learn the first as complete while the object hangs there.
    """
    rig = replace(KITCHEN_RIG, handover_fraction=0.0, relay_fraction=0.0, steady_fraction=0.0,
                  tool_rest_fraction=0.6, tool_rest_s=(2.2, 3.0), dropout_rate_hz=0.0,
                  duplicate_fraction=0.0)
    rec, truth = continuous_log(2, 3, 120.0, with_grasp_flag=False, with_hands=False, rig=rig)
    path = tmp_path / "tool-rests.csv"
    write_csv_log(path, rec)
    scene = continuous_log_scene(3)
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    rests = [a for a in truth if "tool-rest" in a.events]
    assert len(rests) >= 5
    assert 2.2 > release_horizon("motion", PRESET)
    whole = [a for a in rests if sum(d["object"] == a.object and d["t_start"] < a.t_end
                                     and d["t_end"] > a.t_start for d in expected) == 1]
    assert len(whole) >= 0.8 * len(rests)  # one learned action each
    got, G_monitor, summary, *_ = _monitored(read_chunks(io.StringIO(path.read_text(encoding="utf-8"))),
                                             scene, model, f"sqlite:///{tmp_path / 'm.db'}",
                                             source=str(path))
    assert got == expected
    _same_knowledge(G_replay, G_monitor)
    assert summary.diverged == 0


def test_hands_tool_rests_stay_whole_and_put_downs_end_actions_as_replay_has_them(tmp_path, model):
    """The kitchen rig's hands log with many tool rests (held still in mid-air 2.2-3 s).

    With the scene's surfaces a put-down ends a hands action whatever the hand
    does; a tool held still above the table is no put-down, so each tool rest
    stays one action, and the monitor learns exactly what replay learns (no
    action learned as complete and then extended).
    """
    rig = replace(KITCHEN_RIG, tool_rest_fraction=0.6, tool_rest_s=(2.2, 3.0))
    rec, truth = continuous_log(3, 3, 120.0, with_grasp_flag=False, with_hands=True, rig=rig)
    path = tmp_path / "tool-rests-hands.csv"
    write_csv_log(path, rec)
    scene = continuous_log_scene(3, with_hands=True)
    assert scene.surfaces
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    rests = [a for a in truth if "tool-rest" in a.events]
    assert len(rests) >= 5
    whole = [a for a in rests if sum(d["object"] == a.object and d["t_start"] < a.t_end
                                     and d["t_end"] > a.t_start for d in expected) == 1]
    assert len(whole) >= 0.8 * len(rests)
    got, G_monitor, summary, *_ = _monitored(iter(path.read_bytes().splitlines(keepends=True)),
                                             scene, model, f"sqlite:///{tmp_path / 'm.db'}",
                                             source=str(path))
    assert got == expected
    _same_knowledge(G_replay, G_monitor)
    assert summary.diverged == summary.out_of_order == 0


@pytest.mark.parametrize("how", ["grasped", "hands", "motion"])
def test_overlapping_and_nested_actions_are_learned_by_release(tmp_path, model, how):
    path, scene = _scripted_log(tmp_path / f"nested-{how}.csv", how)
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    assert len(expected) == len(SCRIPT)  # every scripted action found, none merged
    # replay learns by release (then object): the short action inside a long one first
    order = [(d["t_end"], d["object"]) for d in expected]
    assert order == sorted(order)
    if how == "grasped":  # the flag's times: the two last releases tie, the name decides
        assert [d["object"] for d in expected[-2:]] == ["cup-1", "milk-2"]
        assert expected[-1]["t_end"] == expected[-2]["t_end"]
    lines = iter(path.read_bytes().splitlines(keepends=True))  # as a live bridge writes them
    complete: dict = {}
    got, G_monitor, summary, status, stream_times = _monitored(
        lines, scene, model, f"sqlite:///{tmp_path / 'm.db'}", source=str(path), complete=complete)
    assert got == expected
    _same_knowledge(G_replay, G_monitor)
    assert summary.diverged == summary.out_of_order == 0
    assert status.complete and status.actions_done == len(expected)
    # a short action inside a long one of another object is complete while the long one goes
    # on: within the wait for its own release, not after the long one ends
    wait = release_horizon(how, PRESET) + 2 * MonitorParams().round_s
    nested = [(i, b) for i, a in enumerate(got) for b in got
              if b["object"] != a["object"] and b["t_start"] < a["t_start"]
              and a["t_end"] + wait < b["t_end"]]
    assert len(nested) >= 3
    for i, long in nested:
        done = complete[(got[i]["object"], round(got[i]["t_end"], 6))]
        assert done <= got[i]["t_end"] + wait < long["t_end"], (got[i], long)
        # and printed then (hands: the long one's proved order bound, the last moving sample
        # its hand's chain of rigid evaluations holds, follows its motion)
        assert stream_times[i] <= got[i]["t_end"] + wait, (got[i], long)


#: cup-1 comes to rest 0.3 s before its scripted release (6.0 s) and the hand holds it on
#: (``held_on_s``) while milk-2 is carried and let go at 7.0 s.
HELD_ON = (
    ("cup-1", "HandLeft", 2.0, 6.0, "table-left", "table-center"),
    ("milk-2", "HandRight", 5.0, 7.0, "table-front", "table-right"),
)


def test_an_action_held_on_at_rest_holds_back_a_later_release_of_another_object(
        tmp_path, model, monkeypatch):
    """The proved order bound of a hands action in progress must not pass its trimmed release.

    The hand keeps holding cup-1 at rest for 2.5 s after it stopped: the
    segmentation trims the action to ``max_idle_hold_s`` after the last
    motion, so it is released before milk-2, whose hand lets go at once and
    which is complete first. In a scene without surfaces (no put-down is
    seen: the hands' own data is all there is) milk-2 may be printed only
    once cup-1's action is (the learning order by release): the monitor's
    bound, the last moving sample the chain of rigid evaluations holds, stays
    before cup-1's release. A bound that took the hold going on for the
    release (half a hold window before the newest sample: too tight) prints
    milk-2 first.
    """
    path, scene = _scripted_log(tmp_path / "held-on.csv", "hands", duration_s=12.0,
                                script=HELD_ON, held_on_s={0: 2.5})
    scene = replace(scene, surfaces=())
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    assert [d["object"] for d in expected] == ["cup-1", "milk-2"]
    cup, milk = expected
    assert cup["t_end"] + 2.0 < HELD_ON[0][3] + 2.5 and cup["t_end"] < milk["t_end"]

    def monitored(name):
        complete: dict = {}
        got, G_monitor, summary, _, stream_times = _monitored(
            iter(path.read_bytes().splitlines(keepends=True)), scene, model,
            f"sqlite:///{tmp_path / name}", source=str(path), complete=complete)
        return got, G_monitor, summary, stream_times, complete

    got, G_monitor, summary, stream_times, complete = monitored("m.db")
    assert got == expected
    _same_knowledge(G_replay, G_monitor)
    assert summary.diverged == summary.out_of_order == 0
    key = {d["object"]: (d["object"], round(d["t_end"], 6)) for d in expected}
    # milk-2 was complete first and waited for cup-1's proof
    assert complete[key["milk-2"]] + 0.5 < complete[key["cup-1"]] <= stream_times[1]

    def too_tight(h, rr, so, q, p):
        return float(h.t[-1]) - 0.5 * p.hold_window_s

    monkeypatch.setattr(monitor_module, "_proved_release", too_tight)
    got, _, summary, *_ = monitored("wrong.db")
    assert [d["object"] for d in got] == ["milk-2", "cup-1"] and summary.out_of_order >= 1


def test_an_object_put_down_with_the_hand_kept_at_it_is_complete_before_the_hand_leaves(
        tmp_path, model):
    """The put-down rule: a hand kept at an object standing where it was put is no release to wait for.

    The log of the test above with its scene's surfaces: cup-1 stands on the
    table after its last motion while the hand stays 2.5 s. The segmentation
    ends the action at the put-down (``put_down_rest_s`` of rest, standing as
    before), so the monitor knows it complete ``put_down_rest_s`` plus
    :func:`_put_down_wait` after the last motion, long before the hand leaves,
    and before milk-2; it still learns what replay learns.
    """
    path, scene = _scripted_log(tmp_path / "held-on.csv", "hands", duration_s=12.0,
                                script=HELD_ON, held_on_s={0: 2.5})
    assert scene.surfaces
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    assert [d["object"] for d in expected] == ["cup-1", "milk-2"]
    complete: dict = {}
    got, G_monitor, summary, _, stream_times = _monitored(
        iter(path.read_bytes().splitlines(keepends=True)), scene, model,
        f"sqlite:///{tmp_path / 'm.db'}", source=str(path), complete=complete)
    assert got == expected
    _same_knowledge(G_replay, G_monitor)
    assert summary.diverged == summary.out_of_order == 0
    cup = expected[0]
    key = (cup["object"], round(cup["t_end"], 6))
    p = PRESET.segmentation
    # the release as trimmed is max_idle_hold_s after the last motion
    soonest = cup["t_end"] - p.max_idle_hold_s + p.put_down_rest_s + monitor_module._put_down_wait(PRESET)
    assert soonest - 0.05 <= complete[key] <= soonest + 0.15
    hand_leaves = HELD_ON[0][3] + 2.5
    assert stream_times[0] < hand_leaves - 0.5


def test_a_hands_action_let_go_at_once_is_printed_within_1_s(tmp_path, model):
    """The hands proof: the hand lets go as the object arrives, and withdraws.

    Once the rigid test of the evaluations a bridging gap and a hold window
    after the release is final (the hand's offset changed), no later sample
    can hold the object near the action: it is proved complete, about 0.92 s
    after its release, before the 1.0 s release horizon (which no hands
    action waits for: it is no bound).
    """
    path, scene = _let_go_log(tmp_path / "let-go.csv")
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    assert len(expected) == len(LET_GO)
    got, G_monitor, summary, _, stream_times = _monitored(
        iter(path.read_bytes().splitlines(keepends=True)), scene, model,
        f"sqlite:///{tmp_path / 'm.db'}", source=str(path))
    assert got == expected
    _same_knowledge(G_replay, G_monitor)
    assert summary.diverged == summary.out_of_order == 0
    latency = [t - d["t_end"] for t, d in zip(stream_times, got, strict=True)]
    assert _early_hands_horizon(PRESET) <= min(latency) and max(latency) < 1.0, latency
    assert max(latency) < release_horizon("hands", PRESET)
    # the hand lets go at the scripted release: printed within 1 s of the let-go too
    let_go = [next(r for _, g, r, *_ in LET_GO if g < d["t_end"] <= r + 0.5) for d in got]
    assert max(t - r for t, r in zip(stream_times, let_go, strict=True)) < 1.0


def test_a_hold_bridged_to_a_release_keeps_the_action_open(tmp_path, model):
    """No action is complete while a later sample could still bridge a hold to it.

    The other hand, waiting half a metre from the object, takes it 0.1 s
    after the first let go: the segmentation bridges the two holds (one
    action), but the second hold has evidence only once the object has moved
    10 cm with it, more than a second after the first release; a rule that
    looked at the holds with evidence, or the 1.0 s release horizon, would
    learn the first transport alone.
    """
    path, scene = _let_go_log(tmp_path / "regrip.csv", regrip_after_s=0.1)
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    assert len(expected) == len(LET_GO) - 1  # the second and third transports are one action
    assert expected[1]["t_start"] < LET_GO[1][1] and expected[1]["t_end"] > LET_GO[2][2] - 0.1
    # the horizon is no bound here: the first part's t_end lies more than it before the end of
    # the samples that show the first part as an action of its own
    recording = read_csv_log(path)
    cut = LET_GO[1][2] + release_horizon("hands", PRESET) + 0.2
    early = _segments_until(recording, scene, cut)
    assert any(s.t_start < LET_GO[1][1] and s.t_end + release_horizon("hands", PRESET) < cut
               and s.t_end < expected[1]["t_end"] - 1.0 for s in early)
    got, G_monitor, summary, *_ = _monitored(
        iter(path.read_bytes().splitlines(keepends=True)), scene, model,
        f"sqlite:///{tmp_path / 'm.db'}", source=str(path))
    assert got == expected
    _same_knowledge(G_replay, G_monitor)
    assert summary.diverged == 0


def _segments_until(recording: Recording, scene, t_cut: float) -> list:
    """The segmentation of ``recording``'s samples up to ``t_cut`` (s), as a monitor sees them then."""
    bodies = {}
    for name, b in recording.bodies.items():
        k = int(b.trajectory.t.searchsorted(t_cut, side="right"))
        tr = b.trajectory
        bodies[name] = TrackedBody(name, Trajectory(tr.t[:k], tr.position[:k], tr.orientation[:k],
                                                    name=name),
                                   None if b.grasped is None else b.grasped[:k])
    return segment_recording(Recording(recording.source, bodies), scene, PRESET.segmentation)


def test_hands_actions_held_on_past_the_release_are_learned_as_replay_learns_them(tmp_path, model):
    """A generated hands log (seed 6, 120 s) on which the 1.0 s horizon is no bound.

    The hand keeps its grip on cup-1 at rest past the release (0.5 s after
    its last motion) for longer than the horizon and then moves it on:
    replay learns one action; a monitor that took the horizon as a bound
    would learn the first part (the old default: ``diverged``). Proved
    complete only once the hand let go, the action is learned as replay
    learns it. The scene without surfaces: with them the object's rest at
    the put-down ends the action (the release's nudge is no action of its
    own), and the horizon happens to hold.
    """
    path, scene, truth = _log(tmp_path, "hands", seed=6, duration_s=120.0)
    scene = replace(scene, surfaces=())
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    chunks = read_chunks(io.StringIO(path.read_text(encoding="utf-8")))
    got, G_monitor, summary, *_ = _monitored(chunks, scene, model, f"sqlite:///{tmp_path / 'm.db'}",
                                             source=str(path))
    assert got == expected
    _same_knowledge(G_replay, G_monitor)
    assert summary.diverged == summary.out_of_order == 0
    # the log is one the horizon gets wrong: a true action of cup-1 whose samples up to a
    # horizon after a part of it show that part as an action of its own
    horizon = release_horizon("hands", PRESET)
    recording = read_csv_log(path)
    misses = []
    for d in expected:
        if d["object"] != "cup-1":
            continue
        for cut in np.arange(d["t_start"] + 1.0 + horizon, d["t_end"], 0.25):
            misses += [s for s in _segments_until(recording, scene, float(cut))
                       if s.object == "cup-1" and d["t_start"] <= s.t_start
                       and s.t_end + horizon <= cut and s.t_end < d["t_end"] - 0.5]
    assert misses


def test_chunks_cut_anywhere_and_crlf_give_the_same_actions(tmp_path, model):
    path, scene, _ = _log(tmp_path, "grasped", seed=5, duration_s=60.0)
    crlf = tmp_path / "crlf.csv"
    crlf.write_bytes(path.read_bytes().replace(b"\n", b"\r\n"))
    expected, G_replay = _replayed(crlf, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    got, G_monitor, *_ = _monitored(_chunks(crlf.read_bytes(), 0), scene, model,
                                    f"sqlite:///{tmp_path / 'm.db'}", source=str(crlf))
    assert got == expected and len(got) >= 5
    _same_knowledge(G_replay, G_monitor)


def test_followed_file_appended_to_while_the_monitor_reads(tmp_path, model):
    path, scene, _ = _log(tmp_path, "grasped", seed=6, duration_s=60.0)
    expected, G_replay = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    lines = path.read_bytes().splitlines(keepends=True)
    growing = tmp_path / "growing.csv"
    growing.write_bytes(b"")
    done = threading.Event()

    def writer():
        with growing.open("ab") as f:
            for i in range(0, len(lines), 400):
                f.write(b"".join(lines[i:i + 400]))
                f.flush()
                time.sleep(0.01)
        done.set()

    thread = threading.Thread(target=writer)
    thread.start()
    chunks = follow_chunks(growing, poll_s=0.01, stop=done.is_set)
    got, G_monitor, summary, *_ = _monitored(chunks, scene, model,
                                             f"sqlite:///{tmp_path / 'm.db'}", source=str(growing))
    thread.join()
    assert got == expected and len(got) >= 5
    _same_knowledge(G_replay, G_monitor)


def test_a_stream_cut_mid_action_loses_only_that_action(tmp_path, model):
    path, scene, _ = _log(tmp_path, "grasped", seed=4, duration_s=60.0)
    full, _ = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'full.db'}")
    middle = full[len(full) // 2]
    t_cut = 0.5 * (middle["t_start"] + middle["t_end"])
    cut = tmp_path / "cut.csv"
    text = path.read_text(encoding="utf-8").splitlines(keepends=True)
    cut.write_text(text[0] + "".join(r for r in text[1:] if float(r.split(",", 1)[0]) < t_cut),
                   encoding="utf-8")
    expected, G_replay = _replayed(cut, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    got, G_monitor, *_ = _monitored(read_chunks(io.BytesIO(cut.read_bytes())), scene, model,
                                    f"sqlite:///{tmp_path / 'm.db'}", source=str(cut))
    assert got == expected  # at the end of the stream: what replay learns from the cut file
    _same_knowledge(G_replay, G_monitor)

    def fields(lines):
        return [{k: v for k, v in d.items() if k not in ("revision", "surprises", "hypotheses")}
                for d in lines]

    # every action that ended before the cut is the full log's; the cut one is not
    before = [d for d in full if d["t_end"] < t_cut - 1.0]
    assert fields(got[:len(before)]) == fields(before)
    assert middle["t_end"] not in [d["t_end"] for d in got if d["object"] == middle["object"]]


def test_stream_reader_reads_a_messy_log_as_the_csv_reader(tmp_path):
    rows = ["# a comment before the header", "", "T,Object,x,y,z,qx,qy,qz,qw,Grasped,extra"]
    rng = np.random.default_rng(3)
    t = 0.0
    for i in range(400):
        t += 0.02
        for name in ("cup", "bowl"):
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            rows.append(f"{t!r},{name},{rng.normal()!r},{rng.normal()!r},0.75,"
                        f"{q[0]!r},{q[1]!r},{q[2]!r},{q[3]!r},{i % 7 < 3:d},x")
    bad = {20: "0.5,cup,1,2", 35: "abc,cup,1,2,3,0,0,0,1,0,", 50: "0.9,,1,2,3,0,0,0,1,0,",
           64: "1.0,cup,1,2,3,0,0,0,1,2,", 80: "1.1,cup,1,2,3,0,0,0,0,0,", 90: "# comment",
           95: "   ", 101: '1.2,"cup,1,2,3,0,0,0,1,0,', 120: "0.3,bowl,1,2,3,0,0,0,1,0,",
           140: "2.0,cup,nan,2,3,0,0,0,1,0,", 150: '"2.1",bowl,1,2,3,0,0,0,1,1,q'}
    for line, text in sorted(bad.items()):
        rows.insert(line - 1, text)
    path = tmp_path / "messy.csv"
    path.write_bytes(("\ufeff" + "\n".join(rows) + "\n").encode("utf-8").replace(b"\n", b"\r\n", 40))
    rec = read_csv_log(path)
    reader = StreamReader(str(path))
    got: dict[str, list] = {}
    for chunk in _chunks(path.read_bytes(), 1):
        reader.feed(chunk)
        for name, s in reader.rows().items():
            got.setdefault(name, []).append(s)
    for name, s in reader.rows(final=True).items():
        got.setdefault(name, []).append(s)
    assert list(got) == list(rec.bodies)
    for name, body in rec.bodies.items():
        t = np.concatenate([s.t for s in got[name]])
        assert np.array_equal(t, body.trajectory.t)
        assert np.array_equal(np.concatenate([s.position for s in got[name]]), body.trajectory.position)
        assert np.array_equal(np.concatenate([s.orientation for s in got[name]]),
                              body.trajectory.orientation)
        assert np.array_equal(np.concatenate([s.grasped for s in got[name]]), body.grasped)
    assert reader.n_skipped == len(rec.issues) >= 8
    assert reader.n_rows == 800 + 9


def test_bad_line_mid_stream_is_named_and_skipped_or_ends_a_strict_stream(tmp_path, model, caplog):
    path, scene, _ = _log(tmp_path, "grasped", seed=5, duration_s=60.0)
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    at = len(lines) // 2
    lines.insert(at, "12.5,cup-1,0.1,0.2,not-a-number,0,0,0,1,0\n")
    bad = tmp_path / "bad.csv"
    bad.write_text("".join(lines), encoding="utf-8")
    expected, _ = _replayed(bad, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    with caplog.at_level("WARNING"):
        got, *_ = _monitored(read_chunks(io.BytesIO(bad.read_bytes())), scene, model,
                             f"sqlite:///{tmp_path / 'm.db'}", source=str(bad))
    assert got == expected  # skipped as replay skips it
    assert f"{bad}, line {at + 1}: skipped: value 'not-a-number' in column 'z' is not a number" \
        in caplog.text
    url = f"sqlite:///{tmp_path / 's.db'}"
    with pytest.raises(RecordingError) as err:
        _monitored(read_chunks(io.BytesIO(bad.read_bytes())), scene, model, url, source=str(bad),
                   strict=True)
    assert str(err.value).startswith(f"{bad}, line {at + 1}: value 'not-a-number'")
    t_bad = float(lines[at - 1].split(",", 1)[0])
    with WorkingMemory(url) as memory:
        stored = [a for a in memory.iter_actions(scene.name)]
    # what was complete before the bad line is learned, and only the full log's actions
    done_before = [d for d in expected if d["t_end"] < t_bad - 2.0]
    assert len(stored) >= len(done_before) >= 1
    assert [round(a["t_start"], 6) for a in stored] == [d["t_start"] for d in expected[:len(stored)]]


def _parser() -> argparse.ArgumentParser:
    return build_parser()


def _scene_file(tmp: Path, scene) -> Path:
    f = tmp / "scene.yaml"
    f.write_text(yaml.safe_dump(scene_to_dict(scene), sort_keys=False), encoding="utf-8")
    return f


def test_cli_refuses_batch_presets_and_wrong_sources(tmp_path, capsys):
    scene = _scene_file(tmp_path, continuous_log_scene(3))
    db = str(tmp_path / "k.db")
    for argv, says in (
            (["monitor", "-", "--scene", str(scene), "--db", db, "--preset", "paper-tracking"],
             "preset 'paper-tracking' normalises the rotation features of each object"),
            (["monitor", "--scene", str(scene), "--db", db], "expected SOURCE '-'"),
            (["monitor", "x.csv", "--scene", str(scene), "--db", db], "got 'x.csv'"),
            (["monitor", "-", "--follow", "f.csv", "--scene", str(scene), "--db", db], "not both"),
            (["monitor", "--follow", str(tmp_path / "none.csv"), "--scene", str(scene), "--db", db],
             "none.csv: no such file")):
        code = run_command(monitor_command.monitor, _parser().parse_args(argv), "knowledge monitor")
        err = capsys.readouterr().err
        assert code == 2 and says in err and err.count("\n") == 1, (argv, err)


def test_cli_prints_each_action_line_from_standard_input(tmp_path, model, monkeypatch, capsys):
    path, scene, _ = _log(tmp_path, "grasped", seed=6, duration_s=60.0)
    expected, _ = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    args = _parser().parse_args(["monitor", "-", "--scene", str(_scene_file(tmp_path, scene)),
                                 "--db", str(tmp_path / "m.db"), "--json"])
    monkeypatch.setattr(sys, "stdin", io.StringIO(path.read_text(encoding="utf-8")))
    assert run_command(monitor_command.monitor, args, "knowledge monitor") == 0
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert out == expected
    args.json = False
    monkeypatch.setattr(sys, "stdin", io.StringIO(path.read_text(encoding="utf-8")))
    assert run_command(monitor_command.monitor, args, "knowledge monitor") == 0
    text = capsys.readouterr().out.splitlines()
    assert text[0].split()[:3] == ["object", "t_start", "[s]"]
    assert [line.split()[:3] for line in text[1:-1]] == \
        [[d["object"], f"{d['t_start']:.2f}", f"{d['t_end']:.2f}"] for d in expected]
    assert text[-1].startswith(f"stream ended: {len(expected)} actions learned")


_RUN = ("import sys; from integration.cli.errors import run_command; "
        "from tests.test_monitor import _parser; from integration.cli import monitor_command; "
        "sys.exit(run_command(monitor_command.monitor, _parser().parse_args(sys.argv[1:]), "
        "'knowledge monitor'))")


def _start(tmp_path: Path, scene_file: Path, db: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, "-c", _RUN, "monitor", "-", "--scene", str(scene_file),
                             "--db", str(db), "--json"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path)


def _feed_until(proc: subprocess.Popen, lines: list[bytes], n_actions: int) -> list[dict]:
    """Write the log into the monitor's stdin until it printed ``n_actions`` action lines."""
    out: list[dict] = []
    os.set_blocking(proc.stdout.fileno(), False)
    pending = b""
    for i in range(0, len(lines), 200):
        proc.stdin.write(b"".join(lines[i:i + 200]))
        proc.stdin.flush()
        deadline = time.monotonic() + 0.2
        while time.monotonic() < deadline:
            chunk = proc.stdout.read()
            if chunk:
                pending += chunk
                *done, pending = pending.split(b"\n")
                out += [json.loads(d) for d in done if d.strip()]
            if len(out) >= n_actions:
                return out
            time.sleep(0.02)
    raise AssertionError(f"only {len(out)} actions printed")


@pytest.mark.parametrize("how", ["sigint", "sigkill"])
def test_ctrl_c_or_a_kill_keeps_the_completed_actions(tmp_path, model, how):
    path, scene, _ = _log(tmp_path, "grasped", seed=4, duration_s=60.0)
    expected, _ = _replayed(path, scene, model, f"sqlite:///{tmp_path / 'r.db'}")
    db = tmp_path / "m.db"
    proc = _start(tmp_path, _scene_file(tmp_path, scene), db)
    printed = _feed_until(proc, path.read_bytes().splitlines(keepends=True), 4)
    proc.send_signal(signal.SIGINT if how == "sigint" else signal.SIGKILL)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    with WorkingMemory(f"sqlite:///{db}") as memory:
        stored = [{"t_start": round(a["t_start"], 6), "object": a["object"]}
                  for a in memory.iter_actions(scene.name)]
    assert [{"t_start": d["t_start"], "object": d["object"]} for d in printed] == stored[:len(printed)]
    assert stored == [{"t_start": d["t_start"], "object": d["object"]} for d in expected[:len(stored)]]
    assert len(stored) < len(expected)
    if how == "sigint":
        assert proc.returncode == 130, err
        assert b"knowledge monitor: interrupted" in err
        assert len(stored) >= len(printed)
    else:
        assert proc.returncode == -signal.SIGKILL
