"""A Functionality Map and its Object Containers as the command line shows and exports them.

Shared by ``analyze --export``, ``demo`` and ``show``. The exporters
(:mod:`knowledge.maps.functionality_map`, which pulls in scikit-learn through
the Location Areas, and :mod:`integration.drawing`, matplotlib) are imported
where a map is written, not at start-up.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import networkx as nx

from integration.cli.output import CommandError, emit, file_in, format_table, output_dir
from integration.cli.parser import MAP_FORMATS, PICTURE_FORMATS
from knowledge.formatting import plural

#: Unit of the maximal accelerations and the acceleration class boundaries.
ACC_UNIT = "m/s²"
#: What ``analyze --export`` and ``demo`` write.
EXPORT_FORMATS = ("json", "graphml", "dot", "png")


def acceleration_classes_line(classes: Any) -> str:
    """The acceleration classes with their boundaries, as one line.

    ``acceleration classes: 1 <= 1.23 m/s² < 2 <= 2.85 m/s² < 3``: an action
    whose maximal acceleration equals a boundary is in the lower class.

    Parameters
    ----------
    classes : StreamingAccelerationClasses, AccelerationClasses or tuple
        Anything with ``n_classes`` and ``boundaries_`` (m/s², ascending), or
        the pair ``(n_classes, boundaries)`` that
        ``WorkingMemory.acceleration_boundaries`` reads from the store.
    """
    if isinstance(classes, tuple):
        n, bounds = int(classes[0]), list(classes[1])
    else:
        n, bounds = int(classes.n_classes), list(getattr(classes, "boundaries_", ()))
    if n == 1:
        return "acceleration classes: 1 (a single class)"
    if len(bounds) != n - 1:
        return f"acceleration classes: 1..{n}, boundaries not known yet (no action learned)"
    parts = ["1"]
    for k, b in enumerate(bounds, start=2):
        parts.append(f"<= {float(b):.2f} {ACC_UNIT} < {k}")
    return "acceleration classes: " + " ".join(parts)


def map_format(fmt: str | None, output: str | None, as_json: bool) -> str | None:
    """The export format of ``show``: ``--format``, else -o's extension, else json or tables.

    Parameters
    ----------
    fmt : str or None
        ``--format``.
    output : str or None
        ``-o FILE``.
    as_json : bool
        ``--json``.

    Returns
    -------
    str or None
        One of :data:`~integration.cli.parser.MAP_FORMATS`; ``None``: print tables.

    Raises
    ------
    CommandError
        ``-o``'s extension is not one the format writes (``map.jpg`` with
        ``--format png``), or, without ``--format``, not one of any format.
    """
    suffix = Path(output).suffix.lower() if output else ""
    if fmt is not None:
        if suffix and suffix not in MAP_FORMATS[fmt]:
            raise CommandError(f"{output}: --format {fmt} writes "
                               f"{' or '.join(MAP_FORMATS[fmt])} files; got {suffix}")
        return fmt
    if suffix:
        for name, suffixes in MAP_FORMATS.items():
            if suffix in suffixes:
                return name
        known = ", ".join(s for suffixes in MAP_FORMATS.values() for s in suffixes)
        raise CommandError(f"{output}: cannot tell the export format from the extension {suffix}; "
                           f"name the file {known}, or give --format {'|'.join(MAP_FORMATS)}")
    return "json" if as_json or output else None


#: How ``show`` names an Object Container's ``provenance`` (where its evidence started from).
PROVENANCE_TEXT = {"observed": "observed here", "atlas": "Atlas", "transferred": "transferred",
                   "class": "class knowledge"}


def provenance_text(d: dict[str, Any]) -> str:
    """Where a container's evidence came from: ``transferred + 4 observed here``, ``Atlas``, ...

    ``d`` is an Object Container record (``provenance``, ``n_actions``,
    ``transferred_actions``); a record without ``provenance`` is ``-``.
    """
    provenance = d.get("provenance")
    if provenance is None:
        return "-"
    text = PROVENANCE_TEXT.get(provenance, str(provenance))
    own = int(d.get("n_actions") or 0) - int(d.get("transferred_actions") or 0)
    if provenance != "observed" and own > 0:
        text += f" + {own} observed here"
    return text


def print_knowledge(G: nx.MultiDiGraph, acceleration: Any = None, *, note: str = "") -> None:
    """Print a scene's Object Containers and Functionality Map as tables.

    Parameters
    ----------
    G : networkx.MultiDiGraph
        The map, with the contract's graph attributes (``objects``, ``scene``).
    acceleration : StreamingAccelerationClasses, AccelerationClasses or tuple, optional
        The scene's acceleration classes (see :func:`acceleration_classes_line`):
        their boundaries are printed under the Object Containers.
    note : str
        Appended to that line (``(as of revision 40)``).
    """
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
                     " ".join(f"{r['no_rotation']}/{r['rotation']}" for r in table) or "-",
                     provenance_text(d)))
    print(format_table(["object", "class", "state", "actions", f"max_acc [{ACC_UNIT}]",
                        f"limit [{ACC_UNIT}]", "rotation allowed", "acc classes (noR/R)",
                        "evidence from"], rows,
                       title="Object Containers"))
    if acceleration is not None:
        print(acceleration_classes_line(acceleration) + (f" {note}" if note else ""))
    print()
    print(format_table(["area", "center x,y,z [m]", "radius [m]", "points"],
                       [(n, ", ".join(f"{v:.3f}" for v in a["center"]), f"{a.get('radius', 0):.3f}",
                         a.get("count")) for n, a in G.nodes(data=True)],
                       title=f"Functionality Map {G.graph.get('scene')}: "
                             f"{plural(G.number_of_nodes(), 'Location Area')}"))
    print()
    rows = []
    for u, v, data in G.edges(data=True):
        rows.append((data["object"], data.get("grasp") or "-", f"{u} -> {v}", data["count"],
                     "/".join(str(data["mode"].get(k, 0)) for k in ("lift", "push")),
                     "/".join(str(data["path"].get(k, 0)) for k in ("constrained", "arbitrary")),
                     "/".join(str(data["rotation"].get(k, 0)) for k in ("true", "false"))))
    print(format_table(["object", "grasp", "connection", "n", "lift/push", "constr/arbitr",
                        "rot yes/no"], rows,
                       title=f"Functionality Map: {plural(len(rows), 'connection')}"))


def write_map(G: nx.MultiDiGraph, fmt: str, output: str | Path | None, *, title: str,
              as_json: bool = False) -> Path | None:
    """Write the map as ``fmt`` to ``output`` (stdout when ``None``; a picture needs a file).

    The pictures (:data:`~integration.cli.parser.PICTURE_FORMATS`) are the
    Fig.-5 drawing of :func:`integration.drawing.functionality_map_figure`,
    saved by matplotlib in that format. With ``as_json`` a GraphML or DOT text
    bound for stdout is wrapped in one JSON object (``scene``, ``revision``,
    ``format``, ``content``).

    Raises
    ------
    CommandError
        A picture without a file, an unknown format, or the file cannot be written.
    """
    from knowledge.maps.export import to_dot, to_graphml_graph, to_node_link

    if fmt in PICTURE_FORMATS:
        if not output:
            raise CommandError(f"--format {fmt} needs -o FILE")
        from integration.drawing import functionality_map_figure  # matplotlib

        fig = functionality_map_figure(G, title=title)
        fig.savefig(output, dpi=fig.dpi, format=fmt)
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
        emit({"scene": G.graph.get("scene"), "revision": G.graph.get("revision"), "format": fmt,
              "content": text})
    else:
        sys.stdout.write(text)
    return None


def export_map(G: nx.MultiDiGraph, out_dir: str | Path, stem: str, *, title: str | None = None,
               formats: Sequence[str] = EXPORT_FORMATS) -> list[Path]:
    """Write the map in each of ``formats`` as ``out_dir/stem.<ext>`` (:func:`write_map`).

    Parameters
    ----------
    G : networkx.MultiDiGraph
    out_dir : str or Path
        Made when missing.
    stem : str
        The files' name without extension.
    title : str, optional
        Title of the picture (default: ``stem``).
    formats : sequence of str
        Of :data:`~integration.cli.parser.MAP_FORMATS` (default: :data:`EXPORT_FORMATS`).

    Returns
    -------
    list of Path
        The files written, in the order of ``formats``.

    Raises
    ------
    CommandError
        ``out_dir`` cannot be made, or a file would land outside it (a ``stem``
        with a path separator, ``..`` or a link out of ``out_dir``): nothing is
        written then.
    """
    out = output_dir(out_dir, "the Functionality Map")
    paths = [file_in(out, f"{stem}{MAP_FORMATS[fmt][0]}") for fmt in formats]
    for fmt, path in zip(formats, paths):
        write_map(G, fmt, path, title=stem if title is None else title)
    return paths
