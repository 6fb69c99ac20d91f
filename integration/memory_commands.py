"""The stateful sub-commands: ``replay``, ``show``, ``atlas`` and ``db``.

Argument parsing is in :mod:`integration.cli`; the stateless ones are in
:mod:`integration.commands`.
"""

from __future__ import annotations

import argparse
import difflib
import json
import logging
import sys
from pathlib import Path

import networkx as nx

from integration.cli import CommandError
from integration.progress import Progress
from integration.tables import format_table
from knowledge.errors import RecordingError
from knowledge.pipeline.presets import get_preset
from knowledge.records.scene import Scene

logger = logging.getLogger(__name__)


def _emit(obj) -> None:
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")


def check_scene_classes(scene: Scene, atlas, source: str) -> None:
    """Every class the scene file names must be an Atlas class.

    Raises
    ------
    RecordingError
        Naming the scene file, the key path and the nearest known classes.
    """
    for name, spec in scene.objects.items():
        if spec.class_name is not None and spec.class_name not in atlas:
            near = difflib.get_close_matches(spec.class_name, list(atlas.names()), n=3)
            hint = f" (did you mean {', '.join(near)}?)" if near else \
                " (add it to a folder on $KNOWLEDGE_ATLAS_PATH; `knowledge atlas list` shows the known ones)"
            raise RecordingError(f"objects.{name}.class: {spec.class_name!r} is no Atlas class{hint}",
                                 source=source)


def _open_memory(args, *, create: bool = True):
    from atlas import default_atlas
    from working_memory.store import WorkingMemory

    return WorkingMemory(args.db, atlas=default_atlas(), create=create)


def replay(args: argparse.Namespace) -> int:
    """``knowledge replay``: learn recordings into a scene's Working Memory."""
    from atlas import default_atlas
    from integration.commands import _load_scene, _rotation_model
    from integration.replay import learn_planned, plan_recordings
    from working_memory.engine import database_exists

    if args.batch < 1:
        raise CommandError(f"--batch must be >= 1, got {args.batch}")
    scene = _load_scene(args.scene)
    check_scene_classes(scene, default_atlas(), args.scene)
    # Read and check every recording before the database is created or written.
    known = _open_memory(args) if database_exists(args.db) else None
    try:
        preset_name = args.preset
        if preset_name is None:  # an existing scene goes on with its own preset
            preset_name = "default"
            if known is not None and scene.name in known.scene_names():
                preset_name = known.scene_info(scene.name)["preset"]
        preset = get_preset(preset_name)
        model = _rotation_model(args, preset)
        planned, complete = plan_recordings(args.recordings, scene, preset, model, known,
                                            strict=args.strict)
    except BaseException:
        if known is not None:
            known.close()
        raise
    with known if known is not None else _open_memory(args) as memory:
        bar = Progress(1, f"replaying into {scene.name}", enabled=not args.json)

        def learned(a) -> None:
            if args.json:
                _emit(a.record.to_json_dict())
                sys.stdout.flush()

        with bar:
            summary = learn_planned(planned, complete, scene, preset, memory, batch_size=args.batch,
                                    on_learned=learned, on_progress=bar.set)
        if args.json:
            return 0
        rows = [(a.record.object, f"{a.record.t_start:.2f}", a.record.start_area or "unknown",
                 a.record.end_area or "unknown", a.record.mode, a.record.path,
                 "yes" if a.record.rotation else "no", f"{a.record.max_acceleration:.2f}",
                 a.record.acceleration_class, a.record.revision) for a in summary.learned]
        if rows:
            print(format_table(["object", "t_start", "from", "to", "mode", "path", "rotation",
                                "max_acc", "acc_class", "revision"], rows,
                               title=f"learned {len(rows)} action(s)"))
        for path in summary.already_in_memory:
            print(f"{path}: already in memory, nothing added")
        info = memory.scene_info(scene.name)
        print(f"scene {info['scene']}: {info['actions']} actions, {info['areas']} Location Areas, "
              f"{info['objects']} objects, {info['recordings']} recordings, revision {info['revision']}")
    return 0


def print_knowledge(G: nx.MultiDiGraph) -> None:
    """Print a scene's Object Containers and Functionality Map as tables."""
    rows = []
    for obj, d in sorted(G.graph.get("objects", {}).items()):
        max_acc = d.get("max_acceleration")
        limit = d.get("acceleration_limit")
        table = d.get("acceleration_classes") or []
        rows.append((obj, d.get("class") or "-", d.get("state") or "-",
                     d.get("n_actions", d.get("evidence", 0)),
                     "-" if max_acc is None else f"{max_acc:.2f}",
                     "-" if limit is None else f"{limit:.2f}",
                     {True: "yes", False: "no", None: "-"}[d.get("allow_rotation")],
                     " ".join(f"{r['no_rotation']}/{r['rotation']}" for r in table) or "-"))
    print(format_table(["object", "class", "state", "actions", "max_acc m/s2", "limit m/s2",
                        "rotation allowed", "acc classes (noR/R)"], rows, title="Object Containers"))
    print()
    print(format_table(["area", "center x,y,z (m)", "radius (m)", "points"],
                       [(n, ", ".join(f"{v:.3f}" for v in a["center"]), f"{a.get('radius', 0):.3f}",
                         a.get("count")) for n, a in G.nodes(data=True)],
                       title=f"Functionality Map {G.graph.get('scene')}: Location Areas"))
    print()
    rows = []
    for u, v, data in G.edges(data=True):
        rows.append((data["object"], data.get("grasp") or "-", f"{u} -> {v}", data["count"],
                     "/".join(str(data["mode"].get(k, 0)) for k in ("lift", "push")),
                     "/".join(str(data["path"].get(k, 0)) for k in ("constrained", "arbitrary")),
                     "/".join(str(data["rotation"].get(k, 0)) for k in ("true", "false"))))
    print(format_table(["object", "grasp", "connection", "n", "lift/push", "constr/arbitr",
                        "rot yes/no"], rows, title="Functionality Map: connections"))


def write_map(G: nx.MultiDiGraph, fmt: str, output: str | None, *, title: str,
              as_json: bool = False) -> Path | None:
    """Write the map as ``fmt`` to ``output`` (stdout when ``None``; PNG needs a file).

    With ``as_json`` a GraphML or DOT text bound for stdout is wrapped in one
    JSON object (``scene``, ``revision``, ``format``, ``content``).
    """
    from integration.drawing import draw_functionality_map
    from knowledge.maps.functionality_map import to_dot, to_graphml_graph, to_node_link

    if fmt == "png":
        if not output:
            raise CommandError("--format png needs -o FILE")
        draw_functionality_map(G, output, title=title)
        return Path(output)
    if fmt == "json":
        text = json.dumps(to_node_link(G), allow_nan=False) + "\n"
    elif fmt == "dot":
        text = to_dot(G)
    elif fmt == "graphml":
        text = "\n".join(nx.generate_graphml(to_graphml_graph(G))) + "\n"
    else:  # argparse restricts the choices
        raise CommandError(f"unknown format {fmt!r}")
    if output:
        try:
            Path(output).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise CommandError(f"{output}: cannot write: {exc.strerror or exc}") from None
        return Path(output)
    if as_json and fmt != "json":  # --json: nothing but JSON on stdout
        _emit({"scene": G.graph.get("scene"), "revision": G.graph.get("revision"), "format": fmt,
               "content": text})
    else:
        sys.stdout.write(text)
    return None


def show(args: argparse.Namespace) -> int:
    """``knowledge show``: a scene's Functionality Map and Object Containers."""
    with _open_memory(args, create=False) as memory:
        G = memory.functionality_map(args.scene, revision=args.revision)
    fmt = args.format or ("json" if args.json or args.output else None)
    if fmt is None:
        print(f"scene {args.scene}, revision {G.graph.get('revision')}, "
              f"{G.graph.get('actions', 0)} actions, preset {G.graph.get('preset')}\n")
        print_knowledge(G)
        return 0
    path = write_map(G, fmt, args.output, title=f"{args.scene} (revision {G.graph.get('revision')})",
                     as_json=args.json)
    if path is not None:
        if args.json:
            _emit({"scene": args.scene, "revision": G.graph.get("revision"), "format": fmt,
                   "file": str(path)})
        else:
            print(f"wrote {path}")
    return 0


def atlas(args: argparse.Namespace) -> int:
    """``knowledge atlas check [FILE...]`` and ``knowledge atlas list``."""
    from integration.atlas_check import run_atlas_check, summary

    if args.atlas_command == "list":
        from atlas import default_atlas

        rows = summary(default_atlas())
        if args.json:
            for r in rows:
                _emit(r)
        else:
            print(format_table(["class", "parent", "states", "grasps", "source"],
                               [(r["name"], r.get("parent") or "-", ", ".join(r.get("states", [])),
                                 ", ".join(r.get("grasps", [])), r.get("source", "-")) for r in rows],
                               title=f"{len(rows)} Atlas classes"))
        return 0
    lines, code = run_atlas_check(args.files, as_json=args.json)
    for line in lines:
        print(line)
    return code


def db(args: argparse.Namespace) -> int:
    """``knowledge db upgrade`` / ``knowledge db current``."""
    from working_memory.engine import (
        current_revision,
        head_revision,
        make_engine,
        resolve_url,
        upgrade_database,
    )

    url = resolve_url(args.db)
    if args.db_command == "upgrade":
        before, after = upgrade_database(url)
        result = {"before": before, "after": after}
    else:
        engine = make_engine(url)
        try:
            result = {"current": current_revision(engine), "head": head_revision()}
        finally:
            engine.dispose()
    if args.json:
        _emit(result)
    else:
        print(", ".join(f"{k}: {v}" for k, v in result.items()))
    return 0
