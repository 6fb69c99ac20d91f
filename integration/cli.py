"""The ``knowledge`` command line (see ``interfaces.md``).

Every command takes ``--json`` (one JSON object per line on stdout, nothing
else) and exits with status 2 and a one-line reason on stderr for bad input.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence

from knowledge.errors import KnowledgeError

logger = logging.getLogger("knowledge")


class CommandError(KnowledgeError, ValueError):
    """Bad command-line usage that argparse cannot catch."""


def one_line(text: object) -> str:
    """``text`` on one line: line breaks and runs of blanks become single spaces."""
    return " ".join(str(text).split())


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (``prog: error: ...``)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see '{self.prog} --help')\n")


class _StderrHandler(logging.Handler):
    """Log records as ``knowledge <cmd>: <level>: <message>`` on the *current* ``sys.stderr``.

    Looked up at every record, so in-process callers that swap ``sys.stderr``
    (tests) see the messages.
    """

    def __init__(self, prog: str, verbose: int):
        super().__init__()
        self.prog = prog
        self.verbose = verbose

    def emit(self, record: logging.LogRecord) -> None:
        try:
            where = f" [{record.name}]" if self.verbose else ""
            sys.stderr.write(f"{self.prog}: {record.levelname.lower()}{where}: "
                             f"{record.getMessage()}\n")
        except Exception:  # pragma: no cover - logging must never raise
            self.handleError(record)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="machine output: one JSON object per line")
    p.add_argument("-v", "--verbose", action="count", default=0, help="log more (repeatable)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command."""
    parser = _Parser(
        prog="knowledge",
        description="Learn how and where objects are handled from observed 6-DoF trajectories.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("analyze", help="segment, extract and classify actions of recordings (stateless)")
    p.add_argument("recordings", nargs="+", metavar="RECORDING", help="CSV logs or ROS bags")
    p.add_argument("--scene", metavar="FILE", help="scene file (YAML)")
    p.add_argument("--preset", default="default", help="default | paper-tracking | paper-vision")
    p.add_argument("--rotation-model", metavar="FILE", help="rotation model JSON (default: packaged)")
    p.add_argument("--strict", action="store_true", help="reject a recording with any bad record")
    p.add_argument("--export", metavar="DIR", help="also write the Functionality Map (JSON, GraphML, DOT, PNG) to DIR")
    _add_common(p)

    p = sub.add_parser("evaluate", help="the paper's leave-one-out experiment beside its Table II")
    p.add_argument("--protocol", choices=["tracking", "vision"], action="append",
                   help="protocol(s) to run (default: both)")
    p.add_argument("--preset", action="append",
                   help="preset(s) (default: the protocol's paper preset and default); "
                        "'paper' means the protocol's paper preset")
    p.add_argument("--seed", type=int, default=0, help="seed of the generated demonstrations")
    _add_common(p)

    p = sub.add_parser("demo", help="the main job end to end on generated demonstrations")
    p.add_argument("--out", metavar="DIR", default=".", help="where recordings and pictures go")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default="default")
    _add_db(p)
    _add_common(p)

    p = sub.add_parser("train-rotation", help="train the rotation HMMs (labelled recordings or generated)")
    p.add_argument("recordings", nargs="*", metavar="RECORDING")
    p.add_argument("--labels", metavar="FILE",
                   help="CSV object,t_start,t_end,rotation labelling actions of the recordings")
    p.add_argument("--scene", metavar="FILE")
    p.add_argument("--preset", default="default")
    p.add_argument("--seed", type=int, default=1000,
                   help="seed of the generated training demonstrations (no recordings given)")
    p.add_argument("-o", "--output", metavar="FILE", help="model file (default rotation_<preset>.json)")
    _add_common(p)

    p = sub.add_parser("replay", help="feed recordings into a scene's Working Memory (stateful)")
    p.add_argument("recordings", nargs="+", metavar="RECORDING", help="CSV logs or ROS bags")
    p.add_argument("--scene", metavar="FILE", required=True, help="scene file (YAML)")
    p.add_argument("--preset", default=None,
                   help="default | paper-tracking | paper-vision (default: the scene's own, "
                        "else default)")
    p.add_argument("--rotation-model", metavar="FILE", help="rotation model JSON (default: packaged)")
    p.add_argument("--strict", action="store_true", help="reject a recording with any bad record")
    p.add_argument("--batch", type=int, default=1, metavar="N",
                   help="actions per transaction (default 1: one action, one transaction)")
    _add_db(p)
    _add_common(p)

    p = sub.add_parser("show", help="a scene's Functionality Map and Object Containers")
    p.add_argument("scene", metavar="SCENE", help="scene name")
    p.add_argument("--format", choices=["json", "graphml", "dot", "png"],
                   help="export format (default: tables; json with --json or -o)")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of stdout")
    p.add_argument("--revision", type=int, metavar="N", help="as of revision N (default: now)")
    _add_db(p)
    _add_common(p)

    p = sub.add_parser("atlas", help="the Atlas of a-priori object classes")
    asub = p.add_subparsers(dest="atlas_command", required=True, metavar="ACTION")
    q = asub.add_parser("check", help="validate Atlas class files (default: the installed Atlas)")
    q.add_argument("files", nargs="*", metavar="FILE", help="YAML files or folders")
    _add_common(q)
    q = asub.add_parser("list", help="list the known classes")
    _add_common(q)

    p = sub.add_parser("db", help="the Working Memory database schema")
    dsub = p.add_subparsers(dest="db_command", required=True, metavar="ACTION")
    for name, text in (("upgrade", "upgrade the schema to this software's"),
                       ("current", "print the schema revision of the database")):
        q = dsub.add_parser(name, help=text)
        _add_db(q)
        _add_common(q)
    return parser


def _add_db(p: argparse.ArgumentParser) -> None:
    p.add_argument("--db", metavar="URL", default=None,
                   help="SQLAlchemy URL of the Working Memory (default: $KNOWLEDGE_DB, "
                        "else sqlite:///knowledge.db)")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``knowledge`` console script; returns the exit status.

    0 on success, 2 for bad input or usage (one line ``knowledge <cmd>: error:
    <reason>`` on stderr, no traceback), 1 for an internal error (one line; the
    traceback with ``-v``), 130 when interrupted.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # usage error or --help: argparse already wrote the message
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    prog = f"knowledge {args.command}"
    sub_action = getattr(args, "atlas_command", None) or getattr(args, "db_command", None)
    if sub_action:
        prog += f" {sub_action}"
    root = logging.getLogger()
    handler = _StderrHandler(prog, args.verbose)
    handler.setLevel(logging.WARNING - 10 * min(args.verbose, 2))
    old_level = root.level
    root.addHandler(handler)
    root.setLevel(min(handler.level, old_level))  # never hide what other handlers want
    try:
        return _run(args, prog)
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)


def _fail(prog: str, reason: object) -> int:
    sys.stderr.write(f"{prog}: error: {one_line(reason)}\n")
    return 2


def _run(args: argparse.Namespace, prog: str) -> int:
    from integration import commands, memory_commands

    handler = {
        "analyze": commands.analyze,
        "evaluate": commands.evaluate,
        "demo": commands.demo,
        "train-rotation": commands.train_rotation,
        "replay": memory_commands.replay,
        "show": memory_commands.show,
        "atlas": memory_commands.atlas,
        "db": memory_commands.db,
    }[args.command]
    try:
        return handler(args)
    except KnowledgeError as exc:
        return _fail(prog, exc)
    except BrokenPipeError:  # stdout closed early (``knowledge analyze x.csv | head``)
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):  # pragma: no cover - no real stdout
            pass
        return 1
    except OSError as exc:
        filename = getattr(exc, "filename", None)
        reason = exc.strerror or str(exc)
        return _fail(prog, f"{filename}: {reason}" if filename else reason)
    except UnicodeDecodeError as exc:
        return _fail(prog, f"input is not UTF-8 text ({exc.reason} at byte {exc.start})")
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return 130
    except Exception as exc:
        if args.verbose:
            raise
        sys.stderr.write(f"{prog}: internal error: {type(exc).__name__}: {one_line(exc)} "
                         f"(run with -v for the traceback)\n")
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
