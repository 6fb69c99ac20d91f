"""The story ``knowledge demo`` tells after it has learned the protocol: surprises, history, transfer, planner.

``knowledge demo`` (:func:`integration.cli.analysis_commands.demo`) observes
(generates the paper's tracking protocol and replays it) and learns (prints
the tables, draws the map); the steps here go on from there, on the same
Working Memory:

3. **be surprised**: the protocol's later sequences tilt the cup (a
   ``rotation_change`` and its ``filled -> empty`` hypothesis, confirmed); then
   the cup is put on the floor, below the table and in no known area
   (:func:`floor_recording`: four more sequences of the protocol's cup, the
   first two table -> floor -> table): an ``unknown_area`` surprise at that
   very action and a new Location Area;
4. **revisions**: the revisions the floor made, a diff across an object's state
   change, a revert to before the floor (its area gone) and the revert of that
   revert (history is append-only: the knowledge ends as it was);
5. **transfer** to the demo's second lab (its scene file beside the demo's);
6. **plan**: the planner in PyBullet with and without the memory, for the object
   whose state changed as the memory held it before (upright only) and as it
   holds it now, and for a pushed object when an answer of the memory pushes;
   side by side, and a PNG of the runs (:mod:`integration.planner_figure`).

Every step reads what it shows from the memory, so a second run on the same
database tells the same story: recordings already in memory add nothing, a
revert pair already made is shown rather than repeated, a second lab already
there is said to be there. ``--json`` prints one line per item, each with a
``"story"`` key naming its kind (``docs/json.md``).
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from integration.cli.history_commands import cause_text, print_diff
from integration.cli.output import emit, file_in, format_table
from integration.cli.plan_command import run_text
from integration.cli.surprise_output import surprise_lines
from integration.cli.transfer_command import match_line, print_transfer
from knowledge.formatting import plural
from knowledge.records.scene import Scene

if TYPE_CHECKING:
    from integration.demonstrations import Protocol
    from integration.sim.planner import Answer, RunResult
    from knowledge.pipeline.presets import Preset
    from knowledge.rotation.classifier import RotationClassifier
    from working_memory.store import WorkingMemory

logger = logging.getLogger(__name__)

#: The object the demo surprises: the cup held at its handle.
CUP = "cup-handle"
#: Actions lower than this are off the tables: on the floor, m.
FLOOR_BELOW_M = 0.4
#: Name of the floor recording in the demo's recordings folder (under ``injected/``).
FLOOR_RECORDING = "tracking-cup-handle-floor.csv"
#: The demo's second lab.
SECOND_LAB = "second-lab"


def heading(number: int, text: str) -> None:
    """Print a section heading of the story (text mode)."""
    print(f"\n== {number}. {text} ==")


@dataclass
class Story:
    """What the story's steps share.

    Attributes
    ----------
    memory : WorkingMemory
        Open; the demo's scene is in it.
    scene : Scene
        The demo's scene (as in its scene file).
    args : argparse.Namespace
        ``json``, ``seed``, ``gui``, ``db``.
    out : Path
        The demo's output folder (pictures).
    rec_dir : Path
        Its recordings folder.
    """

    memory: WorkingMemory
    scene: Scene
    args: argparse.Namespace
    out: Path
    rec_dir: Path

    @property
    def text(self) -> bool:
        """Text output (not ``--json``)."""
        return not self.args.json

    def say(self, line: str = "") -> None:
        """Print a line in text mode."""
        if self.text:
            print(line)


# --------------------------------------------------------------------- 3. surprised
def floor_specs() -> list[Any]:
    """The injected sequences of the cup: table -> floor -> table, twice (lifted lines, upright)."""
    from integration.demonstrations.protocols import TABLE_I, SequenceSpec

    first = len(TABLE_I) + 1
    trips = (("table-start", "floor"), ("floor", "table-start")) * 2
    return [SequenceSpec(first + i, "line", False, a, b) for i, (a, b) in enumerate(trips)]


def floor_recording(protocol: Protocol, seed: int, path: Path) -> Path:
    """Write the cup's floor sequences as a CSV log that goes on after the protocol's.

    Four more sequences of the protocol's cup (:func:`floor_specs`), by the same
    person and tracker (:func:`integration.demonstrations.protocols.tracking_sequences`),
    on the cup's clock after its last protocol demonstration.

    Parameters
    ----------
    protocol : Protocol
        The demo's protocol (the cup's log ends where this one's clock starts).
    seed : int
    path : Path
        The CSV file (its folder is made when missing).

    Returns
    -------
    Path
    """
    from integration.demonstrations.protocol_logs import GAP_S, protocol_recordings
    from integration.demonstrations.protocols import Protocol as _Protocol
    from integration.demonstrations.protocols import tracking_sequences
    from integration.readers.csv_log import write_csv_log

    recordings, _ = protocol_recordings(protocol)
    end = float(recordings[CUP].bodies[CUP].trajectory.t[-1])
    demos = tracking_sequences(seed, CUP, floor_specs())
    extra = _Protocol(protocol.name, protocol.rate_hz, protocol.places, protocol.scene, demos)
    logs, _ = protocol_recordings(extra, start=end + GAP_S)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_csv_log(path, logs[CUP])
    return path


def _surprise_text(s: Mapping[str, Any]) -> str:
    record = {"object": s["object"], "t_start": s["t_start"], "surprises": [s]}
    return surprise_lines(record)[0]


def _hypothesis_text(h: Mapping[str, Any]) -> str:
    opened = h.get("opened_revision")
    when = (f"opened at revision {opened}, {h['status']} at revision {h['revision']}"
            if opened is not None and opened != h["revision"]
            else f"opened and {h['status']} at revision {h['revision']}")
    return f"{h['object']}: {h['id']} {h['kind']} {h['from']} -> {h['to']} ({h.get('property', '')}): {when}"


def _floor_actions(memory: WorkingMemory, scene: str) -> list[dict[str, Any]]:
    """The cup's actions that start or end below the tables (on the floor), in learning order."""
    out = []
    for a in memory.iter_actions(scene):
        if a["object"] != CUP:
            continue
        z = [p[2] for p in (a.get("start_position"), a.get("end_position")) if p is not None]
        if z and min(z) < FLOOR_BELOW_M:
            out.append(a)
    return out


@dataclass(frozen=True)
class FloorStory:
    """What the floor did to the memory.

    Attributes
    ----------
    area : str or None
        The floor's Location Area (None: none was made).
    first_revision, last_revision : int
        Revisions of the floor's first action and of the end of its last step.
    """

    area: str | None
    first_revision: int
    last_revision: int


def be_surprised(story: Story, protocol: Protocol, preset: Preset, model: RotationClassifier,
                 on_progress: Callable[[float], None] | None = None) -> FloorStory | None:
    """Section 3: the cup's tilt (from the protocol) and the cup on the floor (injected)."""
    from integration.replay import replay

    memory, name = story.memory, story.scene.name
    hyps = memory.hypotheses(name)
    surprises = memory.surprises(name, object=CUP)
    tilt = [s for s in surprises if s["kind"] == "rotation_change"]
    tilt_h = [h for h in hyps if h["object"] == CUP and h["kind"] == "state_change"]
    story.say(f"The protocol's later sequences tilt the objects (pouring, inspecting); the cup "
              f"{CUP} was tilted at t={tilt[0]['t_start']:.2f} s:" if tilt else
              f"The protocol's later sequences tilt the objects; {CUP} raised no tilt surprise.")
    for s in tilt:
        story.say(f"  {_surprise_text(s)}")
        if not story.text:
            emit({"story": "surprise", "scene": name, **s})
    for h in tilt_h:
        story.say(f"  {_hypothesis_text(h)}")
        if not story.text:
            emit({"story": "hypothesis", "scene": name, **h})
    path = floor_recording(protocol, story.args.seed, story.rec_dir / "injected" / FLOOR_RECORDING)
    summary = replay([str(path)], story.scene, preset, model, memory, on_progress=on_progress)
    actions = _floor_actions(memory, name)
    if not actions:
        story.say(f"The cup put on the floor: no action of {CUP} below the tables was learned.")
        return None
    revisions = memory.revisions(name, since=max(0, int(actions[0]["revision"]) - 5))
    # the floor's first learning step: its action and the structural change before it (a new area)
    first = min(r["number"] for r in revisions
                if r["number"] == int(actions[0]["revision"])
                or (r["cause"] and r["cause"].get("object") == CUP
                    and r["cause"].get("t_start") == actions[0]["t_start"]))
    # the end of the floor's last learning step: its action and what followed it (a confirmation)
    last = int(actions[-1]["revision"])
    for r in revisions:
        if r["number"] > last and r["kind"] != "action" and r["cause"] and \
                r["cause"].get("object") == CUP and r["kind"] not in ("reverted", "transferred"):
            last = r["number"]
        elif r["number"] > last:
            break
    area = actions[0].get("end_area")
    G = memory.functionality_map(name, revision=last)
    center = G.nodes[area]["center"] if area in G.nodes else None
    floor_surprises = [s for s in memory.surprises(name, object=CUP)
                       if first <= int(s["revision"]) <= last]
    floor_h = [h for h in memory.hypotheses(name) if h["object"] == CUP
               and first <= int(h.get("opened_revision") or h["revision"]) <= last]
    learned = len(summary.learned)
    if story.text:
        where = ", ".join(f"{v:.2f}" for v in center) if center is not None else "-"
        print(f"\nInjected: {CUP} put on the floor beside the table ({plural(len(actions), 'action')} "
              f"to and from it, {path}).")
        if learned:
            print(f"Replayed {plural(learned, 'action')} of it into {name}.")
        else:
            print("That recording was already in the memory: nothing added (as learned then:)")
        print(f"  new Location Area {area} at {where} m (on no surface of the scene), "
              f"made by the action at t={actions[0]['t_start']:.2f} s (revision {first})")
        for s in floor_surprises:
            print(f"  {_surprise_text(s)}")
        for h in floor_h:
            print(f"  {_hypothesis_text(h)}")
    else:
        emit({"story": "injected", "scene": name, "object": CUP, "recording": str(path),
              "actions": len(actions), "learned": learned,
              "already_in_memory": bool(summary.already_in_memory), "area": area,
              "center": None if center is None else [float(v) for v in center],
              "first_revision": first, "last_revision": last})
        for s in floor_surprises:
            emit({"story": "surprise", "scene": name, **s})
        for h in floor_h:
            emit({"story": "hypothesis", "scene": name, **h})
    return FloorStory(area, first, last)


# --------------------------------------------------------------------- 4. revisions
def state_change_diff(memory: WorkingMemory, scene: str) -> dict[str, Any] | None:
    """The diff across the first confirmed state change whose object's state changes in it.

    From the revision before the confirming action's learning step to the
    confirmation (``None`` when no state change was confirmed).
    """
    revs = memory.revisions(scene)
    for h in memory.hypotheses(scene):
        if h["kind"] != "state_change" or h["status"] != "confirmed":
            continue
        confirmed = int(h["revision"])
        step = max((r["number"] for r in revs if r["kind"] == "action" and r["number"] < confirmed),
                   default=confirmed - 1)
        d = memory.diff(scene, step - 1, confirmed)
        for o in d["objects"]:
            if o["object"] == h["object"] and o["state"]["before"] != o["state"]["after"]:
                return {**d, "object": h["object"], "hypothesis": h["id"]}
    return None


def _areas(memory: WorkingMemory, scene: str) -> list[str]:
    return sorted(str(n) for n in memory.functionality_map(scene).nodes)


def revisions(story: Story, floor: FloorStory | None) -> dict[str, Any] | None:
    """Section 4: the floor's revisions, a diff across a state change, a revert and its revert.

    Returns
    -------
    dict or None
        The diff shown (``object``: whose state changed), for the planner's step.
    """
    memory, name = story.memory, story.scene.name
    if floor is not None:
        rows = [r for r in memory.revisions(name, since=floor.first_revision - 1)
                if r["number"] <= floor.last_revision]
        if story.text:
            print(format_table(["revision", "kind", "cause", "reason"],
                               [(r["number"], r["kind"], cause_text(r["cause"]), r["reason"] or "-")
                                for r in rows],
                               title=f"The floor's revisions of {name}"))
        else:
            for r in rows:
                emit({"story": "revision", "scene": name,
                      **{k: r[k] for k in ("number", "kind", "cause", "reason")}})
    d = state_change_diff(memory, name)
    if d is not None:
        if story.text:
            print(f"\nWhat {d['hypothesis']} ({d['object']} found empty) changed: "
                  f"knowledge diff {name} {d['from']} {d['to']}")
            print_diff(d)
        else:
            emit({"story": "diff", **d})
    if floor is not None:
        _revert_and_back(story, floor)
    return d


def _revert_and_back(story: Story, floor: FloorStory) -> None:
    """Revert to before the floor (its area gone), then revert that revert (or show the pair made before)."""
    memory, name = story.memory, story.scene.name
    before = floor.first_revision - 1
    revs = memory.revisions(name, since=max(0, floor.last_revision - 1))
    by_number = {r["number"]: r for r in revs}
    head = max(by_number) if by_number else memory.scene_info(name)["revision"]
    last, prev = by_number.get(head), by_number.get(head - 1)
    done = (last is not None and prev is not None and last["kind"] == "reverted"
            and prev["kind"] == "reverted"
            and (prev["changes"] or {}).get("reverted_to") == before
            and (last["changes"] or {}).get("reverted_to") == head - 2)
    if done:
        lines = [{"story": "revert", "scene": name, "reverted_to": before, "revision": head - 1,
                  "areas": None, "repeated": False},
                 {"story": "revert", "scene": name, "reverted_to": head - 2, "revision": head,
                  "areas": _areas(memory, name), "repeated": False}]
        story.say(f"\nRevert to before the floor: done in an earlier run (revision {head - 1} "
                  f"reverted to {before}, revision {head} back to {head - 2}); not repeated. "
                  f"Areas now: {', '.join(lines[1]['areas'])}.")
    else:
        r1 = memory.revert(name, to=before)
        gone = _areas(memory, name)
        r2 = memory.revert(name, to=head)
        back = _areas(memory, name)
        lines = [{"story": "revert", "scene": name, "reverted_to": before, "revision": r1,
                  "areas": gone, "repeated": True},
                 {"story": "revert", "scene": name, "reverted_to": head, "revision": r2,
                  "areas": back, "repeated": True}]
        if story.text:
            missing = sorted(set(back) - set(gone))
            print(f"\nknowledge revert {name} --to {before}   (before the floor): revision {r1}; "
                  f"areas {', '.join(gone)}"
                  + (f" ({', '.join(missing)} gone)" if missing else ""))
            print(f"knowledge revert {name} --to {head}   (undo the revert): revision {r2}; "
                  f"areas {', '.join(back)}; history stays append-only")
    if not story.text:
        for line in lines:
            emit(line)


# --------------------------------------------------------------------- 5. transfer
def transfer(story: Story, second: Scene) -> dict[str, Any]:
    """Section 5: seed the second lab from the demo's scene (or say it was there)."""
    memory, name = story.memory, story.scene.name
    if second.name in memory.scene_names():
        first = memory.revisions(second.name)[:1]
        src = ((first[0]["changes"] or {}).get("transferred_from") or {}) if first else {}
        info = memory.scene_info(second.name)
        line = {"story": "transfer", "source": src.get("scene", name),
                "source_revision": src.get("revision"), "scene": second.name,
                "revision": info["revision"], "already_in_memory": True, "areas": info["areas"]}
        if story.text:
            print(f"Scene {second.name} was in the memory already (seeded from "
                  f"{line['source']} revision {line['source_revision']}; now revision "
                  f"{info['revision']}, {plural(info['areas'], 'Location Area')}): nothing written.")
        else:
            emit(line)
        return line
    result = memory.transfer(name, second)
    source_revision = memory.revisions(second.name)[0]["changes"]["transferred_from"]["revision"]
    revision = memory.scene_info(second.name)["revision"]
    line = {"story": "transfer", **match_line(name, source_revision, second.name, revision, result),
            "already_in_memory": False}
    areas = [dict(a) for a in result.areas]
    if story.text:
        print_transfer(line, areas)
    else:
        emit(line)
    return line


# --------------------------------------------------------------------- 6. plan
@dataclass(frozen=True)
class PlanTask:
    """One task of the planner step: a label, its setup, the answer to use and the target."""

    label: str
    setup: Any
    answer: Answer
    to_area: str | None


def _reachable_target(answer: Answer, floor_area: str | None) -> str | None:
    """The most probable target other than where it stands and other than the floor (out of reach)."""
    here = getattr(answer, "from_area", None)
    best = [t for t in answer.targets if t["area"] not in (here, floor_area)
            and float(t["center"][2]) >= FLOOR_BELOW_M]
    if not best:
        return None
    return str(max(best, key=lambda t: float(t.get("probability") or 0.0))["area"])


def plan_tasks(memory: WorkingMemory, scene: str, diff: Mapping[str, Any] | None,
               floor_area: str | None) -> tuple[list[PlanTask], str]:
    """The planner's tasks, and a line on the pushed object (found or not).

    * the object whose state change ``diff`` shows, with the handling the memory
      held before (its limit and rotation as of ``diff["from"]``: upright only)
      and with the answer it gives now;
    * a pushed object: the first (object, from, to) whose answer is a push.
    """
    from integration.sim.from_memory import last_positions, setup, with_handling

    tasks: list[PlanTask] = []
    if diff is not None:
        obj = diff["object"]
        ps = setup(memory, scene, obj)
        answer = ps.answer
        then = memory.functionality_map(scene, revision=int(diff["from"])).graph["objects"][obj]
        before = with_handling(answer, max_acceleration=float(then["acceleration_limit"]),
                               allow_rotation=bool(then["allow_rotation"]),
                               revision=int(diff["from"]))
        to = _reachable_target(answer, floor_area)
        tasks.append(PlanTask(f"{obj} as of revision {diff['from']} ({then['state']})", ps,
                              before, to))
        now = memory.functionality_map(scene).graph["objects"][obj]["state"]
        tasks.append(PlanTask(f"{obj} now, revision {ps.answer.revision} ({now})", ps, answer, to))
    seen = last_positions(memory, scene)
    areas = [str(n) for n in memory.functionality_map(scene).nodes if n != floor_area]
    pushed = None
    for obj in sorted(seen):
        for a in areas:
            for b in areas:
                if a == b:
                    continue
                ans = memory.query(scene, obj, from_area=a, to_area=b)
                if ans.mode == "push":
                    pushed = (obj, a, b, ans)
                    break
            if pushed:
                break
        if pushed:
            break
    if pushed is None:
        note = ("No pushed object: every answer of the memory between its areas is a lift "
                "(the protocol pushes each object in 2 of its 18 sequences).")
    else:
        from integration.sim.from_memory import PlanSetup, area_radii, stored_scene
        from integration.sim.planner import PlanAnswer

        obj, a, b, ans = pushed
        center = memory.functionality_map(scene).nodes[a]["center"]
        ps = PlanSetup(stored_scene(memory, scene), np.asarray(center, float),
                       PlanAnswer.from_mapping(ans.to_json_dict()), area_radii(memory, scene))
        tasks.append(PlanTask(f"{obj} pushed {a} -> {b}", ps, ps.answer, b))
        note = f"Pushed object: {obj} from {a} to {b} (the memory's answer: push)."
    return tasks, note


def plan(story: Story, diff: Mapping[str, Any] | None, floor_area: str | None) -> Path | None:
    """Section 6: each task with the memory and with the baseline in PyBullet; a table and a PNG."""
    from integration.planner_figure import PlannedRun, draw_planner_runs
    from integration.sim.from_memory import run_trial

    memory, name = story.memory, story.scene.name
    tasks, note = plan_tasks(memory, name, diff, floor_area)
    story.say(note)
    hook = None
    if story.args.gui:
        def hook(world) -> None:
            time.sleep(world.time_step)
    drawn: list[tuple[str, list[PlannedRun]]] = []
    rows = []
    for task in tasks:
        runs = []
        for baseline in (False, True):
            res: RunResult = run_trial(task.setup, seed=story.args.seed, baseline=baseline,
                                       to_area=task.to_area, answer=task.answer,
                                       atlas=memory.atlas, gui=story.args.gui, step_hook=hook)
            line = res.to_json_dict(name)
            if story.text:
                logger.info("%s", run_text(line))
                rows.append(_plan_row(task.label, line))
            else:
                emit({"story": "plan", "task": task.label, **line})
            runs.append(PlannedRun(line["planner"], res.record, float(res.task.limit),
                                   bool(res.task.allow_rotation)))
        drawn.append((task.label, runs))
    if story.text and rows:
        print(format_table(["task", "planner", "mode", "target", "limit [m/s²]", "rotation",
                            "peak [m/s²]", "tilt [°]", "contact", "dropped", "in target",
                            "success"], rows,
                           title=f"The planner in PyBullet, seed {story.args.seed}: memory vs "
                                 "baseline (measured in the simulation)"))
    if not drawn:
        return None
    path = draw_planner_runs(drawn, file_in(story.out, f"planner-runs-{name}.png"),
                             title=f"{name}: the planner's runs, memory vs baseline "
                                   f"(seed {story.args.seed})")
    if story.text:
        print(f"wrote {path}")
    else:
        emit({"story": "picture", "path": str(path)})
    return path


def _plan_row(label: str, d: Mapping[str, Any]) -> tuple:
    return (label, d["planner"], d["mode"], d["target_area"], f"{d['max_acceleration_limit']:.2f}",
            "allowed" if d["allow_rotation"] else "not allowed", f"{d['peak_acceleration']:.2f}",
            f"{d['max_tilt_deg']:.1f}", "lost" if d["contact_lost"] else "kept",
            "yes" if d["dropped"] else "no", "yes" if d["in_target"] else "no",
            "yes" if d["success"] else "NO")


def tell(story: Story, protocol: Protocol, preset: Preset, model: RotationClassifier,
         second: Scene) -> None:
    """Sections 3 to 6 of the demo, in order (sections 1 and 2 are the demo's own)."""
    if story.text:
        heading(3, "Be surprised: the cup tilted, the cup on the floor")
    floor = be_surprised(story, protocol, preset, model)
    if story.text:
        heading(4, "Revisions: the history, a diff, a revert")
    diff = revisions(story, floor)
    if story.text:
        heading(5, f"Transfer to a second, similar lab ({SECOND_LAB})")
    transfer(story, second)
    if story.text:
        heading(6, "Plan: the planner in PyBullet with and without the memory")
    plan(story, diff, None if floor is None else floor.area)

