"""The argument parser of the ``knowledge`` command line (``interfaces.md``, "Command line")."""

from __future__ import annotations

import argparse
from importlib.metadata import PackageNotFoundError, version

from integration.cli.output import one_line

#: The distribution whose version ``knowledge --version`` prints.
DISTRIBUTION = "manipulation-knowledge"

#: Export formats of ``show --format`` and the file name extensions each writes.
MAP_FORMATS: dict[str, tuple[str, ...]] = {
    "json": (".json",),
    "graphml": (".graphml",),
    "dot": (".dot", ".gv"),
    "png": (".png",),
    "jpg": (".jpg", ".jpeg"),
    "svg": (".svg",),
    "pdf": (".pdf",),
}
#: The formats of :data:`MAP_FORMATS` that are pictures (drawn by matplotlib; need a file).
PICTURE_FORMATS = ("png", "jpg", "svg", "pdf")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (``prog: error: ...``)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see '{self.prog} --help')\n")


def package_version() -> str:
    """The installed version of :data:`DISTRIBUTION` (``unknown`` when it is not installed)."""
    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:
        return "unknown"


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="machine output: one JSON object per line")
    p.add_argument("-v", "--verbose", action="count", default=0, help="log more (repeatable)")


def _add_db(p: argparse.ArgumentParser) -> None:
    p.add_argument("--db", metavar="URL", default=None,
                   help="SQLAlchemy URL of the Working Memory (default: $KNOWLEDGE_DB, "
                        "else sqlite:///knowledge.db)")


def _revision(text: str) -> int:
    """A revision number (an integer >= 0) of the history commands."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a revision number, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"expected a revision number >= 0, got {n}")
    return n


def add_history_parsers(sub: argparse._SubParsersAction) -> None:
    """The sub-commands of a scene's history: ``surprises``, ``revisions``, ``diff``, ``revert``."""
    def scene_command(name: str, text: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=text)
        p.add_argument("scene", metavar="SCENE", help="scene name")
        return p

    surprises = scene_command("surprises", "the surprise events of a scene's actions")
    surprises.add_argument("--object", metavar="O", help="only the surprises of object O")
    revisions = scene_command("revisions", "a scene's revisions: number, kind, cause, reason")
    revisions.add_argument("--since", type=_revision, default=0, metavar="N",
                           help="only the revisions after N (default: all)")
    diff = scene_command("diff", "what changed in a scene's map between revisions A and B")
    diff.add_argument("a", type=_revision, metavar="A", help="the earlier revision")
    diff.add_argument("b", type=_revision, metavar="B", help="the later revision")
    revert = scene_command("revert", "make a scene's knowledge that of revision N again, as a new "
                                     "revision (the history stays)")
    revert.add_argument("--to", type=_revision, required=True, metavar="N", help="the revision")
    for p in (surprises, revisions, diff, revert):
        _add_db(p)
        _add_common(p)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command."""
    parser = _Parser(
        prog="knowledge",
        description="Learn how and where objects are handled from observed 6-DoF trajectories.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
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
    p.add_argument("--gui", action="store_true",
                   help="open PyBullet's window for the planner's runs (DIRECT otherwise)")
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
    p.add_argument("--no-transfer", action="store_true",
                   help="do not seed a scene new to the memory from the most similar scene in "
                        "memory (default: seeded when its layout matches)")
    _add_db(p)
    _add_common(p)

    p = sub.add_parser("transfer", help="seed a new scene from a similar scene in memory "
                                        "(surfaces matched by geometry)")
    p.add_argument("source", metavar="SOURCE_SCENE", help="the scene in memory to transfer from")
    p.add_argument("--to", metavar="SCENE.yaml", required=True,
                   help="scene file of the new scene (its name must not be in memory)")
    _add_db(p)
    _add_common(p)

    p = sub.add_parser("show", help="a scene's Functionality Map and Object Containers")
    p.add_argument("scene", metavar="SCENE", help="scene name")
    p.add_argument("--format", choices=list(MAP_FORMATS),
                   help="export format; the pictures (png, jpg, svg, pdf) need -o (default: "
                        "the extension of -o, else json with --json or -o, else tables)")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of stdout")
    p.add_argument("--revision", type=int, metavar="N", help="as of revision N (default: now)")
    _add_db(p)
    _add_common(p)

    add_history_parsers(sub)

    p = sub.add_parser("query", help="the planner's answer: how to move an object of a scene "
                                     "(mode, acceleration limit, rotation, targets)")
    p.add_argument("object", metavar="OBJECT", help="object name in the scene")
    p.add_argument("--scene", metavar="NAME", required=True, help="scene name in the memory")
    p.add_argument("--from", dest="from_area", metavar="AREA", help="the Location Area it starts in")
    p.add_argument("--to", dest="to_area", metavar="AREA",
                   help="narrow the handling to the edge to this Location Area")
    p.add_argument("--from-position", metavar="X,Y,Z",
                   help="where it stands (m, world frame), resolved to its Location Area")
    _add_db(p)
    _add_common(p)

    p = sub.add_parser("plan", help="move an object in a PyBullet simulation as the memory says "
                                    "(or --baseline without it) and print what was measured")
    p.add_argument("object", metavar="OBJECT", help="object name in the scene")
    p.add_argument("--scene", metavar="NAME", required=True, help="scene name in the memory")
    p.add_argument("--to", metavar="AREA",
                   help="target Location Area (default: the most probable target from where it is)")
    p.add_argument("--baseline", action="store_true",
                   help="the baseline planner: no memory, one fixed profile and top grasp, "
                        "always lift, no orientation constraint")
    p.add_argument("--trace", metavar="FILE.csv",
                   help="write the object's simulated trajectory as a CSV observation log")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the trial (start offset, yaw, mass, friction; default 0)")
    p.add_argument("--gui", action="store_true",
                   help="open PyBullet's window and run in real time (for a person watching)")
    _add_db(p)
    _add_common(p)

    p = sub.add_parser("monitor", help="learn a live observation log as it arrives "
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
    p.add_argument("--no-transfer", action="store_true",
                   help="do not seed a scene new to the memory from the most similar scene in "
                        "memory (default: seeded when its layout matches)")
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
