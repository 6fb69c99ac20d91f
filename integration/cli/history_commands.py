"""The sub-commands of a scene's history: ``surprises``, ``revisions``, ``diff`` and ``revert``.

``docs/revisions.md`` says what a revision is and what a revert does. Each
command opens an existing Working Memory (a mistyped ``--db`` is an error, never
a new empty database); ``--json`` prints one JSON object per line.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from integration.cli.output import emit, format_table
from knowledge.formatting import plain, plural

if TYPE_CHECKING:
    from working_memory.store import WorkingMemory


def open_memory(args: argparse.Namespace) -> WorkingMemory:
    """The existing Working Memory of ``--db`` (never a new database), with the default Atlas."""
    from atlas import default_atlas
    from working_memory.store import WorkingMemory

    return WorkingMemory(args.db, atlas=default_atlas(), create=False)


def _value(v: Any) -> str:
    """A value in a table cell: ``-`` for none, booleans as yes/no, numbers plainly."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return plain(round(v, 4))
    return str(v)


def cause_text(cause: Mapping[str, Any] | None) -> str:
    """A revision's cause in a few words.

    ``'cup-1' t=12.30 s``, ``H3 ('cup-1' t=40.00 s)``, ``revert to 40``,
    ``transfer from kitchen-1 (revision 96)``.
    """
    if not cause:
        return "-"
    if "reverted_to" in cause:
        return f"revert to {cause['reverted_to']}"
    if "transferred_from" in cause:
        return f"transfer from {cause['transferred_from']} (revision {cause.get('revision')})"
    what = repr(cause["object"]) if cause.get("object") is not None else ""
    if cause.get("t_start") is not None:
        what += f" t={cause['t_start']:.2f} s"
    if cause.get("hypothesis"):
        return f"{cause['hypothesis']} ({what})" if what else str(cause["hypothesis"])
    return what or "-"


def surprises(args: argparse.Namespace) -> int:
    """``knowledge surprises``: the surprise events of a scene's actions."""
    with open_memory(args) as memory:
        rows = memory.surprises(args.scene, object=args.object)
    if args.json:
        for r in rows:
            emit(r)
        return 0
    of = f" of {args.object!r}" if args.object else ""
    print(format_table(
        ["revision", "object", "t_start [s]", "kind", "score [bits]", "observed", "hypothesis"],
        [(r["revision"], r["object"], f"{r['t_start']:.2f}", r["kind"], f"{r['score']:.1f}",
          _value(r["observed"]), r["hypothesis"] or "-") for r in rows],
        title=f"scene {args.scene}: {plural(len(rows), 'surprise')}{of}"))
    return 0


def revisions(args: argparse.Namespace) -> int:
    """``knowledge revisions``: a scene's revisions with their causes and reasons."""
    with open_memory(args) as memory:
        rows = memory.revisions(args.scene, since=args.since)
    if args.json:
        for r in rows:
            emit({k: r[k] for k in ("number", "kind", "cause", "reason")})
        return 0
    after = f" after revision {args.since}" if args.since else ""
    print(format_table(["revision", "kind", "cause", "reason"],
                       [(r["number"], r["kind"], cause_text(r["cause"]), r["reason"] or "-")
                        for r in rows],
                       title=f"scene {args.scene}: {plural(len(rows), 'revision')}{after}"))
    return 0


def _center(c: Sequence[float]) -> str:
    return ", ".join(f"{v:.3f}" for v in c)


def _pairs(fields: Mapping[str, Mapping[str, Any]]) -> str:
    return "; ".join(f"{name} {_value(p['before'])} -> {_value(p['after'])}"
                     if not isinstance(p["before"], (list, dict)) else name
                     for name, p in fields.items()) or "-"


def print_diff(d: Mapping[str, Any]) -> None:
    """Print a :meth:`WorkingMemory.diff` result as short tables."""
    counters = ", ".join(f"{name.replace('_', ' ')} {d[name]['before']} -> {d[name]['after']}"
                         for name in ("actions", "unassigned_actions"))
    print(f"scene {d['scene']}: revision {d['from']} -> {d['to']}: {counters}\n")
    print(format_table(
        ["object", "state before", "state after", "changed"],
        [(o["object"], o["state"]["before"] or "-", o["state"]["after"] or "-", _pairs(o["fields"]))
         for o in d["objects"]],
        title=f"Object Containers: {plural(len(d['objects']), 'object')} changed"))
    print()
    a = d["areas"]
    rows = [(x["id"], "added", "-", _center(x["center"]), x["count"]) for x in a["added"]]
    rows += [(x["id"], "removed", "-", _center(x["center"]), x["count"]) for x in a["removed"]]
    rows += [(x["id"], "moved", f"{x['shift_m']:.3f}", _center(x["center"]["after"]),
              f"{x['count']['before']} -> {x['count']['after']}") for x in a["moved"]]
    print(format_table(["area", "change", "shift [m]", "center x,y,z [m]", "points"], rows,
                       title=f"Location Areas: {len(a['added'])} added, {len(a['removed'])} removed, "
                             f"{len(a['moved'])} moved"))
    print()
    e = d["edges"]
    rows = [(x["object"], f"{x['source']} -> {x['target']}", "added", f"- -> {x['count']}", "-")
            for x in e["added"]]
    rows += [(x["object"], f"{x['source']} -> {x['target']}", "removed", f"{x['count']} -> -", "-")
             for x in e["removed"]]
    rows += [(x["object"], f"{x['source']} -> {x['target']}", "changed",
              f"{x['count']['before']} -> {x['count']['after']}", ", ".join(x["fields"]) or "-")
             for x in e["changed"]]
    print(format_table(["object", "connection", "change", "n", "properties changed"], rows,
                       title=f"Functionality Map: {len(e['added'])} connections added, "
                             f"{len(e['removed'])} removed, {len(e['changed'])} changed"))


def diff(args: argparse.Namespace) -> int:
    """``knowledge diff``: what changed between two revisions of a scene's map."""
    with open_memory(args) as memory:
        d = memory.diff(args.scene, args.a, args.b)
    if args.json:
        emit(d)
    else:
        print_diff(d)
    return 0


def revert(args: argparse.Namespace) -> int:
    """``knowledge revert``: make a scene's knowledge that of an earlier revision, as a new one."""
    with open_memory(args) as memory:
        number = memory.revert(args.scene, to=args.to)
        info = memory.scene_info(args.scene)
    if args.json:
        emit({"scene": args.scene, "revision": number, "reverted_to": args.to,
              "actions": info["actions"]})
    else:
        print(f"scene {args.scene}: reverted to revision {args.to} as revision {number} "
              f"({plural(info['actions'], 'action')}, {plural(info['areas'], 'Location Area')}, "
              f"{plural(info['objects'], 'object')})")
    return 0
