"""The ``knowledge monitor`` sub-command: a live observation log learned as it arrives.

``knowledge monitor --scene FILE [--db URL] [--json] [--preset P] (- | --follow FILE)``
reads a CSV observation log from standard input (``-``) or from a file it
follows as it grows, prints every action as soon as it is complete and learns
it into the Working Memory, one transaction per action
(:mod:`integration.monitor`). Exit status 0 when the stream ends (everything
learned, the recording closed), 130 on Ctrl-C (what was complete learned), 2
for bad input (one line naming the file and line).
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import TYPE_CHECKING

from integration.cli.errors import EXIT_INTERRUPTED
from integration.cli.inputs import check_scene_classes, rotation_model
from integration.cli.map_output import ACC_UNIT
from integration.cli.memory_commands import open_memory
from integration.cli.output import CommandError, emit
from integration.cli.transfer_command import novelty_reporter
from integration.scene_file import load_scene
from knowledge.formatting import plural

if TYPE_CHECKING:
    from knowledge.records.action import ActionRecord
    from working_memory.store import LearnedAction

logger = logging.getLogger(__name__)

#: Columns of a text action line: header, width.
_COLUMNS = (("object", 12), ("t_start [s]", 11), ("t_end [s]", 10), ("from", 6), ("to", 6),
            ("mode", 5), ("path", 11), ("rotation", 8), (f"max_acc [{ACC_UNIT}]", 15),
            ("acc_class", 9), ("revision", 8), ("surprises", 0))


def action_line(record: ActionRecord) -> str:
    """One learned action as a text line, in the columns of ``replay``'s table."""
    cells = (record.object, f"{record.t_start:.2f}", f"{record.t_end:.2f}",
             record.start_area or "unknown", record.end_area or "unknown", record.mode, record.path,
             "yes" if record.rotation else "no", f"{record.max_acceleration:.2f}",
             record.acceleration_class, record.revision,
             ",".join(s["kind"] for s in record.surprises) or "-")
    return "  ".join(str(c).ljust(w) for c, (_, w) in zip(cells, _COLUMNS, strict=True)).rstrip()


def _header() -> str:
    return "  ".join(h.ljust(w) for h, w in _COLUMNS).rstrip()


def _source(args: argparse.Namespace) -> str:
    """``-`` or the followed file.

    Raises
    ------
    CommandError
        Neither or both given, or a SOURCE other than ``-``.
    """
    if args.follow and args.source:
        raise CommandError("give either SOURCE '-' (standard input) or --follow FILE, not both")
    if args.follow:
        if args.poll <= 0:
            raise CommandError(f"--poll must be > 0 seconds, got {args.poll}")
        return args.follow
    if args.source != "-":
        got = "nothing" if args.source is None else repr(args.source)
        raise CommandError(f"expected SOURCE '-' (standard input) or --follow FILE, got {got}")
    if args.idle_exit is not None:
        raise CommandError("--idle-exit applies to --follow FILE only")
    return "-"


def monitor(args: argparse.Namespace) -> int:
    """``knowledge monitor``: read, segment and learn a live stream; returns the exit status."""
    from atlas import default_atlas
    from integration.monitor import Monitor, check_preset, follow_chunks, read_chunks, run_monitor
    from knowledge.pipeline.presets import get_preset

    source = _source(args)
    scene = load_scene(args.scene)
    check_scene_classes(scene, default_atlas(), args.scene)
    with open_memory(args) as memory:
        name = args.preset
        if name is None:  # an existing scene goes on with its own preset
            name = (memory.scene_info(scene.name)["preset"] if scene.name in memory.scene_names()
                    else "default")
        preset = get_preset(name)
        check_preset(preset)
        model = rotation_model(args, preset)
        if args.follow:
            chunks = follow_chunks(source, poll_s=args.poll, idle_exit_s=args.idle_exit)
        else:
            chunks = read_chunks(sys.stdin)
        if not args.json:
            print(_header(), flush=True)

        def learned(a: LearnedAction) -> None:
            if args.json:
                emit(a.record.to_json_dict())
            else:
                sys.stdout.write(action_line(a.record) + "\n")
            sys.stdout.flush()

        mon = Monitor(scene, preset, model, memory, source=source, strict=args.strict,
                      on_learned=learned, transfer=not args.no_transfer,
                      on_transfer=novelty_reporter(args))
        try:
            summary = run_monitor(chunks, mon)
        except KeyboardInterrupt:
            logger.info("interrupted after %s", plural(mon.summary.learned, "learned action"))
            sys.stderr.write(f"knowledge monitor: interrupted ({plural(mon.summary.learned, 'action')} "
                             "learned; the recording stays open)\n")
            return EXIT_INTERRUPTED
        if not args.json:
            info = memory.scene_info(scene.name)
            print(f"stream ended: {plural(summary.learned, 'action')} learned from "
                  f"{plural(summary.rows, 'row')}; scene {info['scene']}: "
                  f"{plural(info['actions'], 'action')}, revision {info['revision']}")
    return 0
