"""The ``knowledge`` command line (see ``interfaces.md``).

Every command takes ``--json`` (one JSON object per line on stdout, nothing
else) and exits with status 2 and a one-line reason on stderr for bad input.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from knowledge.errors import KnowledgeError

logger = logging.getLogger("knowledge")


class CommandError(KnowledgeError, ValueError):
    """Bad command-line usage that argparse cannot catch."""


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="machine output: one JSON object per line")
    p.add_argument("-v", "--verbose", action="count", default=0, help="log more (repeatable)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command."""
    parser = argparse.ArgumentParser(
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``knowledge`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    from integration import commands

    handler = {
        "analyze": commands.analyze,
        "evaluate": commands.evaluate,
        "demo": commands.demo,
        "train-rotation": commands.train_rotation,
    }[args.command]
    try:
        return handler(args)
    except KnowledgeError as exc:
        sys.stderr.write(f"knowledge {args.command}: error: {exc}\n")
        return 2
    except OSError as exc:
        name = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        sys.stderr.write(f"knowledge {args.command}: error:{name} {exc.strerror or exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"knowledge {args.command}: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
