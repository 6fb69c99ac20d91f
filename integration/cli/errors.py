"""How a command's failure becomes an exit status and one line on stderr.

==============================  ======  ===================================================
raised                          status  on stderr
==============================  ======  ===================================================
``KnowledgeError`` (bad input)  2       ``knowledge <cmd>: error: <reason>``
``OSError``                     2       ``knowledge <cmd>: error: <file>: <reason>``
``UnicodeDecodeError``          2       ``knowledge <cmd>: error: input is not UTF-8 text ...``
``BrokenPipeError``             1       nothing (stdout was closed: ``... | head``)
``KeyboardInterrupt``           130     ``knowledge <cmd>: interrupted``
anything else                   1       ``knowledge <cmd>: internal error: ...`` (``-v``: raised)
==============================  ======  ===================================================
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

from integration.cli.output import one_line
from knowledge.errors import KnowledgeError

#: Exit status of bad input or usage.
EXIT_BAD_INPUT = 2
#: Exit status of an internal error (or a closed stdout).
EXIT_INTERNAL = 1
#: Exit status when interrupted (128 + SIGINT).
EXIT_INTERRUPTED = 130


def fail(prog: str, reason: object) -> int:
    """Write ``prog: error: reason`` (one line) on stderr; return :data:`EXIT_BAD_INPUT`."""
    sys.stderr.write(f"{prog}: error: {one_line(reason)}\n")
    return EXIT_BAD_INPUT


def run_command(command: Callable[[argparse.Namespace], int], args: argparse.Namespace,
                prog: str) -> int:
    """Run one sub-command and map what it raises to an exit status (see the module's table).

    Parameters
    ----------
    command : callable
        The sub-command's function: ``args -> exit status``.
    args : argparse.Namespace
        Parsed arguments (``args.verbose`` re-raises an internal error).
    prog : str
        ``knowledge <cmd>``, the prefix of the stderr line.
    """
    try:
        return command(args)
    except KnowledgeError as exc:
        return fail(prog, exc)
    except BrokenPipeError:  # stdout closed early (``knowledge analyze x.csv | head``)
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):  # pragma: no cover - no real stdout
            pass
        return EXIT_INTERNAL
    except OSError as exc:
        filename = getattr(exc, "filename", None)
        reason = exc.strerror or str(exc)
        return fail(prog, f"{filename}: {reason}" if filename else reason)
    except UnicodeDecodeError as exc:
        return fail(prog, f"input is not UTF-8 text ({exc.reason} at byte {exc.start})")
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return EXIT_INTERRUPTED
    except Exception as exc:
        if args.verbose:
            raise
        sys.stderr.write(f"{prog}: internal error: {type(exc).__name__}: {one_line(exc)} "
                         f"(run with -v for the traceback)\n")
        return EXIT_INTERNAL
