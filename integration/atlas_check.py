"""``knowledge atlas check [FILE...]``: validate Atlas class files.

The CLI wiring needs only :func:`run_atlas_check`::

    lines, code = run_atlas_check(args.files, as_json=args.json)
    for line in lines:
        print(line)
    return code

Semantics: with files or folders, they are checked as one user source on top
of the packaged classes (so a user file may say ``parent: cup`` or replace
``cup``); without, the packaged classes and the ``$KNOWLEDGE_ATLAS_PATH``
folders are checked. The output is ``ok: N classes in M files`` (``1 class``,
``1 file`` by count) or one ``file:line: key.path: message`` line per problem
(exit code 2); ``--json`` prints one JSON object per problem, or one summary
object.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import Any

from atlas import Atlas, AtlasError, check_atlas
from knowledge.formatting import plural

#: Exit code when any problem is found.
EXIT_INVALID = 2


def _run(paths: Sequence[str]) -> tuple[Atlas, list[AtlasError]]:
    if paths:
        return check_atlas(list(paths), include_packaged=True, use_env=False)
    return check_atlas((), include_packaged=True, use_env=True)


def check_atlas_files(paths: Sequence[str] = ()) -> list[AtlasError]:
    """Every problem of the given Atlas files, checked against the packaged classes.

    Parameters
    ----------
    paths : sequence of str
        Class files, or folders of ``*.yaml``; empty: check the packaged
        classes and the ``$KNOWLEDGE_ATLAS_PATH`` folders.

    Returns
    -------
    list of AtlasError
        Empty when all is valid; a missing path is an error naming it.
    """
    return _run(paths)[1]


def summary(atlas: Atlas, files: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """One JSON-safe row per class: ``name, parent, abstract, states, default_state, grasps, source``.

    Parameters
    ----------
    atlas : Atlas
    files : sequence of str, optional
        Keep only classes defined in these files (paths as :meth:`Atlas.files` names them).
    """
    keep = None if files is None else {os.path.realpath(f) for f in files}
    rows = []
    for name in atlas.names():
        c = atlas[name]
        if keep is not None and os.path.realpath(c.source) not in keep:
            continue
        rows.append({"name": name, "parent": c.parent, "abstract": c.abstract,
                     "states": list(c.state_names), "default_state": c.default_state,
                     "grasps": [g.label for g in c.grasps], "source": c.source})
    return rows


def _user_files(atlas: Atlas, paths: Sequence[str]) -> list[str]:
    """The files of ``atlas`` that came from ``paths`` (all of them when there are no paths)."""
    if not paths:
        return list(atlas.files())
    roots = [os.path.realpath(p) for p in paths]
    out = []
    for f in atlas.files():
        real = os.path.realpath(f)
        if any(real == r or os.path.dirname(real) == r for r in roots):
            out.append(f)
    return out


def run_atlas_check(paths: Sequence[str] = (), *, as_json: bool = False) -> tuple[list[str], int]:
    """Output lines and exit code of ``knowledge atlas check``.

    Parameters
    ----------
    paths : sequence of str
        As for :func:`check_atlas_files`.
    as_json : bool
        One JSON object per line (per error, or one summary object).

    Returns
    -------
    lines : list of str
    code : int
        0 when valid, :data:`EXIT_INVALID` when any problem was found.
    """
    atlas, errors = _run(paths)
    if errors:
        if as_json:
            return [json.dumps(e.to_dict()) for e in errors], EXIT_INVALID
        return [str(e) for e in errors], EXIT_INVALID
    files = _user_files(atlas, paths)
    rows = summary(atlas, files if paths else None)
    if as_json:
        return [json.dumps({"ok": True, "classes": len(rows), "files": files, "summary": rows})], 0
    return [f"ok: {plural(len(rows), 'class', 'classes')} in {plural(len(files), 'file')}"], 0
