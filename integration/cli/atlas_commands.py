"""``knowledge atlas check [FILE...]`` and ``knowledge atlas list``."""

from __future__ import annotations

import argparse

from integration.cli.output import emit, format_table
from knowledge.formatting import plural


def atlas(args: argparse.Namespace) -> int:
    """``knowledge atlas check [FILE...]`` (exit 2 on any problem) and ``knowledge atlas list``."""
    from atlas import default_atlas
    from integration.atlas_check import run_atlas_check, summary

    if args.atlas_command == "list":
        rows = summary(default_atlas())
        if args.json:
            for r in rows:
                emit(r)
        else:
            print(format_table(["class", "parent", "states", "grasps", "source"],
                               [(r["name"], r.get("parent") or "-", ", ".join(r.get("states", [])),
                                 ", ".join(r.get("grasps", [])), r.get("source", "-")) for r in rows],
                               title=plural(len(rows), "Atlas class", "Atlas classes")))
        return 0
    lines, code = run_atlas_check(args.files, as_json=args.json)
    for line in lines:
        print(line)
    return code
