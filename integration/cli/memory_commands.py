"""The sub-commands of the Working Memory: ``replay`` (learn into it) and ``show`` (read it).

The memory, the replay pipeline and the exporters are imported inside the
command that uses them: ``show`` never pays for reading recordings or
classifying actions.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from integration.cli.inputs import check_scene_classes, rotation_model
from integration.cli.map_output import (
    ACC_UNIT,
    acceleration_classes_line,
    map_format,
    print_knowledge,
    write_map,
)
from integration.cli.output import CommandError, emit, format_table
from integration.cli.progress import Progress
from integration.cli.surprise_output import print_surprises, surprise_summary
from integration.cli.transfer_command import novelty_reporter
from integration.scene_file import load_scene
from knowledge.formatting import plural

if TYPE_CHECKING:
    from working_memory.store import LearnedAction, WorkingMemory


def open_memory(args: argparse.Namespace, *, create: bool = True) -> WorkingMemory:
    """The Working Memory of ``--db`` with the default Atlas (``create=False``: never a new database)."""
    from atlas import default_atlas
    from working_memory.store import WorkingMemory

    return WorkingMemory(args.db, atlas=default_atlas(), create=create)


def skipped_line(path: str) -> dict:
    """The ``--json`` line of a recording the scene already holds completely."""
    return {"recording": path, "status": "already_in_memory", "actions_added": 0}


def replay(args: argparse.Namespace) -> int:
    """``knowledge replay``: learn recordings into a scene's Working Memory."""
    from atlas import default_atlas
    from integration.replay import learn_planned, plan_recordings
    from knowledge.pipeline.presets import get_preset
    from working_memory.engine import database_exists

    if args.batch < 1:
        raise CommandError(f"--batch must be >= 1, got {args.batch}")
    scene = load_scene(args.scene)
    check_scene_classes(scene, default_atlas(), args.scene)
    # Read and check every recording before the database is created or written.
    known = open_memory(args) if database_exists(args.db) else None
    try:
        preset_name = args.preset
        if preset_name is None:  # an existing scene goes on with its own preset
            preset_name = "default"
            if known is not None and scene.name in known.scene_names():
                preset_name = known.scene_info(scene.name)["preset"]
        preset = get_preset(preset_name)
        model = rotation_model(args, preset)
        planned, complete = plan_recordings(args.recordings, scene, preset, model, known,
                                            strict=args.strict)
    except BaseException:
        if known is not None:
            known.close()
        raise
    with known if known is not None else open_memory(args) as memory:
        bar = Progress(1, f"replaying into {scene.name}", enabled=not args.json)

        def learned(a: LearnedAction) -> None:
            if args.json:
                emit(a.record.to_json_dict())
                sys.stdout.flush()

        with bar:
            summary = learn_planned(planned, complete, scene, preset, memory, batch_size=args.batch,
                                    on_learned=learned, on_progress=bar.set,
                                    transfer=not args.no_transfer,
                                    on_transfer=novelty_reporter(args))
        if args.json:
            for path in summary.already_in_memory:
                emit(skipped_line(path))
            return 0
        rows = [(a.record.object, f"{a.record.t_start:.2f}", a.record.start_area or "unknown",
                 a.record.end_area or "unknown", a.record.mode, a.record.path,
                 "yes" if a.record.rotation else "no", f"{a.record.max_acceleration:.2f}",
                 a.record.acceleration_class, a.record.revision) for a in summary.learned]
        if rows:
            print(format_table(["object", "t_start [s]", "from", "to", "mode", "path", "rotation",
                                f"max_acc [{ACC_UNIT}]", "acc_class", "revision"], rows,
                               title=f"learned {plural(len(rows), 'action')}"))
            print(acceleration_classes_line(memory.acceleration_boundaries(scene.name)))
            lines = [a.record.to_json_dict() for a in summary.learned]
            print_surprises(lines)
            print(surprise_summary(lines))
        for path in summary.already_in_memory:
            print(f"{path}: already in memory, nothing added")
        info = memory.scene_info(scene.name)
        print(f"scene {info['scene']}: {plural(info['actions'], 'action')}, "
              f"{plural(info['areas'], 'Location Area')}, {plural(info['objects'], 'object')}, "
              f"{plural(info['recordings'], 'recording')}, revision {info['revision']}")
    return 0


def show(args: argparse.Namespace) -> int:
    """``knowledge show``: a scene's Functionality Map and Object Containers."""
    fmt = map_format(args.format, args.output, args.json)  # before the database is opened
    with open_memory(args, create=False) as memory:
        G = memory.functionality_map(args.scene, revision=args.revision)
        acceleration = memory.acceleration_boundaries(args.scene) if fmt is None else None
        head = memory.scene_info(args.scene)["revision"] if args.revision is not None else None
    revision = G.graph.get("revision")
    if fmt is None:
        print(f"scene {args.scene}, revision {revision}, "
              f"{plural(G.graph.get('actions', 0), 'action')}, preset {G.graph.get('preset')}\n")
        note = "" if head is None or head == revision else f"(now, at revision {head})"
        print_knowledge(G, acceleration, note=note)
        return 0
    path = write_map(G, fmt, args.output, title=f"{args.scene} (revision {revision})",
                     as_json=args.json)
    if path is not None:
        if args.json:
            emit({"scene": args.scene, "revision": revision, "format": fmt, "file": str(path)})
        else:
            print(f"wrote {path}")
    return 0
