"""The ``knowledge query`` sub-command: the planner's answer for one object of a scene.

``knowledge query OBJECT --scene NAME [--from AREA] [--to AREA]
[--from-position X,Y,Z] [--json] [--db URL]`` prints
:meth:`working_memory.store.WorkingMemory.query`'s answer: a table of the
handling and one of the targets, or with ``--json`` the answer's
:meth:`~working_memory.query.PlannerAnswer.to_json_dict` as one line
(``docs/json.md``, "The planner's answer"). An unknown scene, object or area,
a position in no Location Area and a malformed position are one line on
stderr, exit 2.
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING, Any

from integration.cli.history_commands import open_memory
from integration.cli.output import CommandError, emit, format_table

if TYPE_CHECKING:
    from working_memory.query import PlannerAnswer


def parse_position(text: str) -> tuple[float, float, float]:
    """``X,Y,Z`` (metres, world frame) as three finite floats.

    Raises
    ------
    CommandError
        Not three comma-separated finite numbers.
    """
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise CommandError(f"--from-position expected X,Y,Z: three numbers in metres, got {text!r}")
    return values  # type: ignore[return-value]


def _value(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    if isinstance(v, (list, tuple)):
        return ", ".join(_value(x, digits) for x in v)
    return str(v)


def answer_text(answer: PlannerAnswer) -> str:
    """The answer as two readable tables: the handling, then the targets."""
    d = answer.to_json_dict()
    where = f"from {d['from_area'] or 'anywhere'}" + (f" to {d['to_area']}" if d["to_area"] else "")
    rows = [
        ("mode", f"{d['mode']} (p {d['mode_probability']:.3f})"),
        ("max_acceleration", f"{d['max_acceleration']:.3f} m/s²"),
        ("allow_rotation", f"{_value(d['allow_rotation'])} (p rotated "
                           f"{d['rotation_probability']:.3f})"),
        ("pickup_speed_limit", "-" if d["pickup_speed_limit"] is None
         else f"{d['pickup_speed_limit']:.3f} m/s"),
        ("grasp", _value(d["grasp"])),
        ("approach_vector", _value(d["approach_vector"])),
        ("evidence", f"{d['evidence']} observed action(s)"
                     + ("" if d["edge_evidence"] is None else f", {d['edge_evidence']} on the edge")
                     + (f", {d['transferred_actions']} transferred" if d["transferred_actions"]
                        else "")),
        ("knowledge", f"{d['provenance']} (class {_value(d['class'])}, state {d['state']})"),
    ]
    head = format_table(("property", "value"), rows,
                        title=f"{d['object']} in {d['scene']} (revision {d['revision']}), {where}")
    targets = format_table(("target", "probability", "center (m)"),
                           [(t["area"], f"{t['probability']:.3f}", _value(t["center"]))
                            for t in d["targets"]])
    return f"{head}\n\n{targets}" if d["targets"] else f"{head}\n\nno Location Area yet: no targets"


def query(args: argparse.Namespace) -> int:
    """``knowledge query``: print the planner's answer."""
    position = None if args.from_position is None else parse_position(args.from_position)
    if position is not None and args.from_area is not None:
        raise CommandError("give --from or --from-position, not both")
    with open_memory(args) as memory:
        answer = memory.query(args.scene, args.object, from_area=args.from_area,
                              from_position=position, to_area=args.to_area)
    if args.json:
        emit(answer.to_json_dict())
    else:
        print(answer_text(answer))
    return 0

