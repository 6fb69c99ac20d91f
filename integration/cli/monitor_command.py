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


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``monitor`` sub-command to the ``knowledge`` parser's sub-parsers.

    Parameters
    ----------
    subparsers
        What ``ArgumentParser.add_subparsers`` returned.

    Returns
    -------
    argparse.ArgumentParser
        The sub-command's parser.
    """
    p = subparsers.add_parser("monitor", help="learn a live observation log as it arrives "
                                              "(standard input or a file that grows)")
    p.add_argument("source", nargs="?", metavar="SOURCE",
                   help="'-': read the CSV log from standard input")
    p.add_argument("--follow", metavar="FILE", help="follow FILE as it grows (tail -f)")
    p.add_argument("--scene", metavar="FILE", required=True, help="scene file (YAML)")
    p.add_argument("--preset", default=None,
                   help="default (the paper presets classify in batch and are refused; default: "
                        "the scene's own, else default)")
    p.add_argument("--rotation-model", metavar="FILE", help="rotation model JSON (default: packaged)")
    p.add_argument("--strict", action="store_true",
                   help="end at the first bad row (what was complete is learned)")
    p.add_argument("--poll", type=float, default=0.1, metavar="S",
                   help="--follow: seconds between looks at a file that has not grown (default 0.1)")
    p.add_argument("--idle-exit", type=float, default=None, metavar="S",
                   help="--follow: end as at the end of a stream once the file has not grown for "
                        "S seconds (default: follow until Ctrl-C)")
    p.add_argument("--db", metavar="URL", default=None,
                   help="SQLAlchemy URL of the Working Memory (default: $KNOWLEDGE_DB, "
                        "else sqlite:///knowledge.db)")
    p.add_argument("--json", action="store_true", help="machine output: one JSON object per line")
    p.add_argument("-v", "--verbose", action="count", default=0, help="log more (repeatable)")
    return p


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
                      on_learned=learned)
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
