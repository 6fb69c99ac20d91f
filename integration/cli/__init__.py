"""The ``knowledge`` command line (see ``interfaces.md``).

Every command takes ``--json`` (one JSON object per line on stdout, nothing
else) and exits with status 2 and a one-line reason on stderr for bad input.

Layout (imports point one way: this module -> the command modules -> the
shared modules):

* :mod:`~integration.cli.parser`: the argument parser;
* :mod:`~integration.cli.errors`: what a failure prints and its exit status;
* :mod:`~integration.cli.analysis_commands` (``analyze``, ``evaluate``,
  ``train-rotation``, ``demo``), :mod:`~integration.cli.memory_commands`
  (``replay``, ``show``), :mod:`~integration.cli.monitor_command` (``monitor``),
  :mod:`~integration.cli.transfer_command` (``transfer``),
  :mod:`~integration.cli.query_command` (``query``),
  :mod:`~integration.cli.plan_command` (``plan``),
  :mod:`~integration.cli.history_commands`
  (``surprises``, ``revisions``, ``diff``, ``revert``), :mod:`~integration.cli.atlas_commands`,
  :mod:`~integration.cli.db_commands`: one module per command group, each
  importing its heavy libraries where it uses them;
* shared by the commands: :mod:`~integration.cli.output` (errors, JSON lines,
  tables, plurals, output paths), :mod:`~integration.cli.progress`,
  :mod:`~integration.cli.inputs` (rotation model, Atlas classes, recordings),
  :mod:`~integration.cli.map_output` (map tables and exports).
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable, Sequence

from integration.cli import (
    analysis_commands,
    atlas_commands,
    db_commands,
    history_commands,
    memory_commands,
    monitor_command,
    plan_command,
    query_command,
    transfer_command,
)
from integration.cli.errors import run_command
from integration.cli.output import StderrHandler
from integration.cli.parser import build_parser

__all__ = ["COMMANDS", "build_parser", "main"]

#: The function of each sub-command: parsed arguments -> exit status.
COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "analyze": analysis_commands.analyze,
    "evaluate": analysis_commands.evaluate,
    "demo": analysis_commands.demo,
    "train-rotation": analysis_commands.train_rotation,
    "replay": memory_commands.replay,
    "show": memory_commands.show,
    "monitor": monitor_command.monitor,
    "transfer": transfer_command.transfer,
    "query": query_command.query,
    "plan": plan_command.plan,
    "surprises": history_commands.surprises,
    "revisions": history_commands.revisions,
    "diff": history_commands.diff,
    "revert": history_commands.revert,
    "atlas": atlas_commands.atlas,
    "db": db_commands.db,
}


def console_main() -> int:
    """The ``knowledge`` console script and ``python -m integration.cli``: :func:`main` on one BLAS thread.

    The commands' matrix products are small, and a multi-threaded BLAS costs
    more CPU than it saves (:mod:`integration.blas_threads`; an
    ``OPENBLAS_NUM_THREADS`` in the environment wins).
    """
    from integration.blas_threads import limit_blas_threads

    limit_blas_threads(1)
    return main()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``knowledge`` console script; returns the exit status.

    0 on success, 2 for bad input or usage (one line ``knowledge <cmd>: error:
    <reason>`` on stderr, no traceback), 1 for an internal error (one line; the
    traceback with ``-v``), 130 when interrupted.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # usage error, --help or --version: argparse wrote the message
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    prog = f"knowledge {args.command}"
    sub_action = getattr(args, "atlas_command", None) or getattr(args, "db_command", None)
    if sub_action:
        prog += f" {sub_action}"
    root = logging.getLogger()
    handler = StderrHandler(prog, args.verbose)
    handler.setLevel(logging.WARNING - 10 * min(args.verbose, 2))
    old_level = root.level
    root.addHandler(handler)
    root.setLevel(min(handler.level, old_level))  # never hide what other handlers want
    try:
        return run_command(COMMANDS[args.command], args, prog)
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)
