"""The ``knowledge transfer`` sub-command: seed a new scene from a similar scene in memory.

``knowledge transfer SOURCE_SCENE --to SCENE.yaml [--db URL] [--json]``
matches the new scene's support surfaces to the source's by geometry alone,
maps the source's Location Areas and map edges through the estimated
similarity transform and writes the new scene, seeded, as one transaction and
one revision of kind ``transferred``
(:meth:`working_memory.store.WorkingMemory.transfer`). It prints the match:
each surface pair with its score, the transform, how many areas and edges
came along and what stayed behind; ``--json``: one object for the match, then
one per transferred area. A layout that matches below the threshold, and a
target scene already in memory, are refused: one line on stderr, exit 2,
nothing written.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from integration.cli.history_commands import open_memory
from integration.cli.inputs import check_scene_classes
from integration.cli.output import CommandError, emit, format_table
from integration.scene_file import load_scene
from knowledge.formatting import plural

if TYPE_CHECKING:
    from integration.novelty import NoveltyTransfer
    from knowledge.transfer.scene_transfer import TransferResult


def _number(v: Any, digits: int = 3) -> str:
    return "-" if v is None else f"{float(v):.{digits}f}"


def _count(value: Any) -> int:
    """A count a result gives as a number or as the list of what it counts."""
    if value is None:
        return 0
    return len(value) if isinstance(value, (list, tuple, set, dict)) else int(value)


def transform_text(transform: Mapping[str, Any]) -> str:
    """``scale 1.120, turned 31.0° about z, shifted 1.200, -0.400, 0.000 m``."""
    t = transform.get("translation_m") or [0.0, 0.0, 0.0]
    yaw = math.degrees(float(transform.get("yaw_rad", 0.0)))
    return (f"scale {float(transform.get('scale', 1.0)):.3f}, turned {yaw:.1f}° about z, "
            f"shifted {', '.join(f'{float(v):.3f}' for v in t)} m")


def match_line(source: str, source_revision: int | None, target: str, revision: int,
               result: TransferResult) -> dict[str, Any]:
    """The ``--json`` match object: the surface match, what came along, what stayed behind."""
    summary = result.to_json_dict()
    match = result.match.to_json_dict()
    return {"source": source, "source_revision": source_revision, "scene": target,
            "revision": revision, "match": match,
            "areas": len(result.areas), "edges": int(result.edges_transferred),
            "areas_left_behind": summary.get("areas_left_behind"),
            "edges_left_behind": summary.get("edges_left_behind"),
            "objects": summary.get("objects")}


def _pairs_rows(pairs: Sequence[Mapping[str, Any]]) -> list[tuple]:
    return [(p.get("source"), p.get("target"), _number(p.get("score"))) for p in pairs]


def print_transfer(line: Mapping[str, Any], areas: Sequence[Mapping[str, Any]]) -> None:
    """Print a transfer's match (``match_line``) and its transferred areas as tables."""
    match = line["match"]
    print(f"transfer {line['source']} (revision {line['source_revision']}) -> {line['scene']}: "
          f"match score {_number(match.get('score'))}\n")
    print(format_table(["source surface", "target surface", "score"],
                       _pairs_rows(match.get("pairs") or []),
                       title=f"surfaces matched: {plural(len(match.get('pairs') or []), 'pair')}"))
    print(f"transform: {transform_text(match.get('transform') or {})}")
    unmatched = [*(f"{s} (source)" for s in match.get("unmatched_source") or []),
                 *(f"{s} (target)" for s in match.get("unmatched_target") or [])]
    print(f"unmatched surfaces: {', '.join(unmatched) or 'none'}\n")
    print(format_table(["source area", "area", "center x,y,z [m]", "radius [m]", "surface"],
                       [(a.get("source_area"), a.get("area"),
                         ", ".join(f"{float(v):.3f}" for v in a.get("center") or []),
                         _number(a.get("radius")), a.get("surface") or "-") for a in areas],
                       title=f"came along: {plural(line['areas'], 'Location Area')}, "
                             f"{plural(line['edges'], 'map edge')}"))
    print(f"stayed behind: {plural(_count(line.get('areas_left_behind')), 'Location Area')}, "
          f"{plural(_count(line.get('edges_left_behind')), 'map edge')}")
    print(f"scene {line['scene']}: revision {line['revision']} (transferred)")


def transfer(args: argparse.Namespace) -> int:
    """``knowledge transfer``: seed a new scene's Working Memory from a similar scene in memory."""
    from atlas import default_atlas
    from knowledge.errors import TransferRefusedError

    target = load_scene(args.to)
    check_scene_classes(target, default_atlas(), args.to)
    with open_memory(args) as memory:
        try:
            result = memory.transfer(args.source, target)
        except TransferRefusedError as exc:
            raise CommandError(f"{args.to}: {exc}; nothing was written") from None
        source_revision = memory.revisions(target.name)[0]["changes"]["transferred_from"]["revision"]
        revision = memory.scene_info(target.name)["revision"]
    line = match_line(args.source, source_revision, target.name, revision, result)
    areas = [dict(a) for a in result.areas]
    if args.json:
        emit(line)
        for a in areas:
            emit({"scene": target.name, **a})
        return 0
    print_transfer(line, areas)
    return 0


def novelty_reporter(args: argparse.Namespace) -> Callable[[NoveltyTransfer], None]:
    """What ``replay`` and ``monitor`` print when a new scene was looked up for a transfer.

    Text mode: one line on stderr (``knowledge replay: scene k2 is new: seeded
    from k1 ...``); ``--json``: one line ``{"transfer": {...}}`` on stdout
    (:meth:`NoveltyTransfer.to_json_dict`), before the first action's.
    """
    def report(found: NoveltyTransfer) -> None:
        if args.json:
            emit({"transfer": found.to_json_dict()})
            sys.stdout.flush()
        else:
            sys.stderr.write(f"knowledge {args.command}: {found.text()}\n")
            sys.stderr.flush()

    return report
