"""Implementations of the ``knowledge`` sub-commands (argument parsing is in :mod:`integration.cli`)."""

from __future__ import annotations

import argparse
import csv
import json
import logging
import sys
from pathlib import Path

import numpy as np

from integration.cli import CommandError
from integration.progress import Progress
from integration.scene_file import load_scene
from integration.tables import format_table, pct
from knowledge.errors import ConfigurationError, RecordingError
from knowledge.pipeline.analysis import (
    Analysis,
    analyze_segments,
    rotation_sequences,
    train_rotation_classifier,
)
from knowledge.pipeline.evaluation import PAPER_TABLE_III, EvaluationResult
from knowledge.pipeline.extraction import extract_features
from knowledge.pipeline.presets import get_preset
from knowledge.records.scene import Scene
from knowledge.rotation.classifier import RotationClassifier
from knowledge.segmentation import segment_recording

logger = logging.getLogger(__name__)


def _emit(obj) -> None:
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")


def _rotation_model(args, preset) -> RotationClassifier:
    path = getattr(args, "rotation_model", None)
    if path:
        try:
            return RotationClassifier.load(path)
        except UnicodeDecodeError as exc:
            raise ConfigurationError(f"{path}: expected a JSON rotation model, but the file is "
                                     f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return RotationClassifier.load_packaged(preset.rotation_model)


def _load_scene(path: str) -> Scene:
    """Read a scene file; every failure is a :class:`RecordingError` naming the file."""
    try:
        return load_scene(path)
    except UnicodeDecodeError as exc:
        raise RecordingError(f"scene file is not UTF-8 text ({exc.reason} at byte {exc.start})",
                             source=path) from None


def _output_dir(path: str | Path, what: str) -> Path:
    """Create (if needed) the directory ``path`` for ``what``; a clear error if that is impossible."""
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise CommandError(f"{out}: cannot write {what} there: exists and is not a directory") from None
    except OSError as exc:
        raise CommandError(f"{out}: cannot create the directory for {what}: "
                           f"{exc.strerror or exc}") from None
    return out


def _read_all(paths, strict: bool):
    from integration.readers import read_recording

    recordings = []
    for path in paths:
        rec = read_recording(path, strict=strict)
        for issue in rec.issues:  # the reader already warned with a summary
            logger.info("skipped %s", issue)
        recordings.append(rec)
    return recordings


def _segments(recordings, scene: Scene, preset):
    segments = []
    for rec in recordings:
        segments.extend(segment_recording(rec, scene, preset.segmentation))
    return segments


def export_map(analysis: Analysis, out_dir: Path, stem: str) -> list[Path]:
    """Write the Functionality Map as node-link JSON, GraphML, DOT and PNG; return the paths."""
    from integration.drawing import draw_functionality_map
    from knowledge.maps.functionality_map import to_dot, to_node_link, write_graphml

    out_dir = _output_dir(out_dir, "the Functionality Map")
    g = analysis.graph
    paths = [out_dir / f"{stem}.json", out_dir / f"{stem}.graphml", out_dir / f"{stem}.dot",
             out_dir / f"{stem}.png"]
    paths[0].write_text(json.dumps(to_node_link(g), indent=1), encoding="utf-8")
    write_graphml(g, paths[1])
    paths[2].write_text(to_dot(g), encoding="utf-8")
    draw_functionality_map(g, paths[3], title=stem)
    return paths


def analyze(args: argparse.Namespace) -> int:
    """``knowledge analyze``: one line per action."""
    preset = get_preset(args.preset)
    scene = _load_scene(args.scene) if args.scene else Scene(name="analyze")
    model = _rotation_model(args, preset)
    export = _output_dir(args.export, "the Functionality Map") if args.export else None
    recordings = _read_all(args.recordings, args.strict)
    segments = _segments(recordings, scene, preset)
    if not segments:
        logger.warning("no actions found in %d recording(s)", len(recordings))
    analysis = analyze_segments(segments, preset, model, scene)
    if export is not None:  # before any output: a failed export leaves stdout empty
        for p in export_map(analysis, export, scene.name):
            logger.info("wrote %s", p)
    if args.json:
        for r in analysis.records:
            _emit(r.to_json_dict())
    else:
        rows = [(r.object, r.class_name or "-", f"{r.t_start:.2f}", f"{r.t_end:.2f}",
                 r.start_area or "unknown", r.end_area or "unknown", r.mode, r.path,
                 "yes" if r.rotation else "no", f"{r.max_acceleration:.2f}", r.acceleration_class,
                 f"{r.pickup_speed:.3f}", r.grasp or "-") for r in analysis.records]
        print(format_table(["object", "class", "t_start", "t_end", "from", "to", "mode", "path",
                            "rotation", "max_acc", "acc_class", "pickup_speed", "grasp"], rows,
                           title=f"{len(rows)} action(s), preset {preset.name}"))
    return 0


def _score_rows(results: list[EvaluationResult]):
    rows = []
    for res in results:
        for row in res.rows():
            rows.append((res.protocol, res.preset, row["property"], pct(row["accuracy"]),
                         pct(row["paper_accuracy"]), pct(row["tpr"]), pct(row["paper_tpr"]),
                         pct(row["tnr"]), pct(row["paper_tnr"]), row["n"]))
    return rows


def print_evaluation(results: list[EvaluationResult]) -> None:
    """Table II, Table III and the Location Area rate beside the paper's figures."""
    print(format_table(
        ["protocol", "preset", "property", "accuracy", "paper", "TPR", "paper", "TNR", "paper", "n"],
        _score_rows(results), title="Table II: classification (leave-one-out) beside the paper"))
    for res in results:
        paper = PAPER_TABLE_III.get(res.protocol, {})
        rows = []
        for obj, table in res.acceleration_table.items():
            ours = " ".join(f"{a:>2}/{b:<2}" for a, b in table)
            ref = " ".join(f"{a:>2}/{b:<2}" for a, b in paper.get(obj, [])) or "-"
            rows.append((obj, ours, ref))
        print()
        print(format_table(["object", "ours: class 1..3 (no R/R)", "paper"], rows,
                           title=f"Table III ({res.protocol}, {res.preset}): actions per acceleration class"))


def evaluate(args: argparse.Namespace) -> int:
    """``knowledge evaluate``: the paper's experiment."""
    from integration.experiment import PROTOCOLS, evaluate_protocol, paper_preset_name

    protocols = args.protocol or list(PROTOCOLS)
    results = []
    for protocol_name in protocols:
        protocol = PROTOCOLS[protocol_name](args.seed)
        names = args.preset or [paper_preset_name(protocol_name), "default"]
        names = [paper_preset_name(protocol_name) if n == "paper" else n for n in names]
        for name in names:
            preset = get_preset(name)
            total = 2 * len(protocol.demonstrations)
            with Progress(total, f"{protocol_name}/{name}", enabled=not args.json) as bar:
                res = evaluate_protocol(protocol, preset, progress=bar.update)
            results.append(res)
            if args.json:
                for row in res.rows():
                    _emit(row)
    if not args.json:
        print_evaluation(results)
    return 0


def write_protocol_recordings(protocol, out_dir: Path) -> list[Path]:
    """One CSV log per object of a protocol, its demonstrations one after another in time."""
    from integration.readers.csv_log import write_csv_log
    from knowledge.trajectories.recording import Recording, TrackedBody
    from knowledge.trajectories.trajectory import Trajectory

    by_object: dict[str, list] = {}
    for d in protocol.demonstrations:
        by_object.setdefault(d.object, []).append(d)
    paths = []
    out_dir.mkdir(parents=True, exist_ok=True)
    for obj, demos in by_object.items():
        ts, ps, qs, gs = [], [], [], []
        offset = 0.0
        for d in demos:
            tr = d.trajectory
            t = tr.t - tr.t[0] + offset
            ts.append(t)
            ps.append(tr.position)
            qs.append(tr.orientation)
            gs.append((tr.t >= d.grasp_start) & (tr.t <= d.grasp_end))
            offset = float(t[-1]) + 1.0
        traj = Trajectory(np.concatenate(ts), np.concatenate(ps), np.concatenate(qs), name=obj)
        rec = Recording(f"demo:{obj}", {obj: TrackedBody(obj, traj, np.concatenate(gs))})
        path = out_dir / f"{protocol.name}-{obj}.csv"
        write_csv_log(path, rec)
        paths.append(path)
    return paths


def demo(args: argparse.Namespace) -> int:
    """``knowledge demo``: generate, record, replay into the Working Memory, show."""
    import yaml

    from atlas import default_atlas
    from integration.experiment import PROTOCOLS, protocol_scene
    from integration.memory_commands import print_knowledge, write_map
    from integration.replay import replay
    from integration.scene_file import scene_to_dict
    from working_memory.engine import resolve_url
    from working_memory.store import WorkingMemory

    preset = get_preset(args.preset)
    out = _output_dir(args.out, "the demo's pictures")
    rec_dir = _output_dir(out / "recordings", "the demo's recordings")
    with Progress(2, "generating, writing", enabled=not args.json) as bar:
        protocol = PROTOCOLS["tracking"](args.seed)
        scene = protocol_scene(protocol)
        bar.update()
        paths = write_protocol_recordings(protocol, rec_dir)
        scene_file = rec_dir / "scene.yaml"
        scene_file.write_text(yaml.safe_dump(scene_to_dict(scene), sort_keys=False))
        bar.update()
    if not args.json:
        print(f"Generated the paper's tracking protocol ({len(protocol.demonstrations)} demonstrations, "
              f"{len(paths)} objects) as CSV logs in {rec_dir}")
    url = resolve_url(args.db)
    model = RotationClassifier.load_packaged(preset.rotation_model)
    with WorkingMemory(url, atlas=default_atlas()) as memory:
        with Progress(1, f"replaying into {scene.name}", enabled=not args.json) as bar:
            summary = replay([str(p) for p in paths], scene, preset, model, memory,
                             on_progress=bar.set)
        G = memory.functionality_map(scene.name)
        info = memory.scene_info(scene.name)
    stem = f"functionality-map-{scene.name}"
    pictures = [write_map(G, fmt, str(out / f"{stem}.{fmt}"), title=f"{scene.name} "
                          f"(revision {info['revision']})") for fmt in ("json", "graphml", "dot", "png")]
    if args.json:
        for a in summary.learned:
            _emit(a.record.to_json_dict())
        for obj, c in sorted(G.graph["objects"].items()):
            _emit({"object_container": obj, **c})
        return 0
    if summary.learned:
        print(f"Replayed {len(summary.learned)} actions into the Working Memory at {url} "
              f"(preset {preset.name}, one transaction per action).")
    if summary.already_in_memory:
        print(f"{len(summary.already_in_memory)} recording(s) were already in the memory: "
              f"nothing added.")
    print(f"Scene {scene.name}: {info['actions']} actions, {info['areas']} Location Areas, "
          f"{info['objects']} objects, revision {info['revision']}.\n")
    print_knowledge(G)
    print()
    for p in pictures:
        print(f"wrote {p}")
    print(f"\nTry: knowledge show {scene.name} --db {url}   |   knowledge show {scene.name} "
          f"--revision 10 --db {url}")
    return 0


def _read_labels(path: str) -> list[tuple[str, float, float, bool]]:
    """The labels file of ``train-rotation``: CSV ``object,t_start,t_end,rotation``.

    Raises
    ------
    RecordingError
        Naming the file (and line): missing, not UTF-8, malformed CSV, missing
        columns, a bad value, ``t_end`` not after ``t_start``, no label at all.
    """
    need = ("object", "t_start", "t_end", "rotation")
    out = []
    try:
        fh = open(path, newline="", encoding="utf-8-sig")  # noqa: SIM115 - closed below
    except FileNotFoundError:
        raise RecordingError("labels file: no such file", source=path) from None
    except OSError as exc:
        raise RecordingError(f"cannot read labels file: {exc.strerror or exc}", source=path) from None
    reader = csv.DictReader(fh)
    with fh:
        try:
            names = reader.fieldnames
            if names is None or not set(need) <= {n.strip().lower() for n in names}:
                got = ",".join(names or []) or "an empty file"
                raise RecordingError(f"expected a header with columns {','.join(need)}, got {got}",
                                     source=path, line=1)
            key = {n.strip().lower(): n for n in names}
            for row in reader:
                line = reader.line_num
                if not any((v or "").strip() for k, v in row.items() if k is not None):
                    continue  # blank line
                values = {k: (row.get(key[k]) or "").strip() for k in need}
                if not values["object"]:
                    raise RecordingError("empty value in column 'object'", source=path, line=line)
                try:
                    t0, t1 = float(values["t_start"]), float(values["t_end"])
                except ValueError:
                    bad = "t_start" if not _is_number(values["t_start"]) else "t_end"
                    raise RecordingError(f"value {values[bad]!r} in column {bad!r} is not a number",
                                         source=path, line=line) from None
                if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
                    raise RecordingError(f"expected finite times with t_end > t_start, got "
                                         f"t_start={values['t_start']}, t_end={values['t_end']}",
                                         source=path, line=line)
                rot = values["rotation"].lower()
                if rot not in ("0", "1", "true", "false"):
                    raise RecordingError(f"value {values['rotation']!r} in column 'rotation'; "
                                         "expected 0, 1, true or false", source=path, line=line)
                out.append((values["object"], t0, t1, rot in ("1", "true")))
        except csv.Error as exc:
            raise RecordingError(f"malformed CSV: {exc}", source=path, line=reader.line_num) from None
        except UnicodeDecodeError as exc:
            raise RecordingError(f"not UTF-8 text ({exc.reason} at byte {exc.start})",
                                 source=path, line=reader.line_num + 1) from None
    if not out:
        raise RecordingError("no labels after the header; expected rows object,t_start,t_end,rotation",
                             source=path)
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def train_rotation(args: argparse.Namespace) -> int:
    """``knowledge train-rotation``: fit and save a rotation model."""
    preset = get_preset(args.preset)
    output = Path(args.output or f"rotation_{preset.name}.json")
    if not output.parent.is_dir():
        raise CommandError(f"{output}: cannot write the model: directory {output.parent} does not exist")
    if args.labels and not args.recordings:
        raise CommandError("--labels needs the labelled RECORDING(s) too")
    if args.recordings:
        if not args.labels:
            raise CommandError("training on recordings needs --labels FILE "
                               "(CSV object,t_start,t_end,rotation)")
        scene = _load_scene(args.scene) if args.scene else Scene(name="training")
        labels = _read_labels(args.labels)
        segments = _segments(_read_all(args.recordings, strict=False), scene, preset)
        feats, ys = [], []
        for s in segments:
            best, overlap = None, 0.0
            for obj, t0, t1, rot in labels:
                if obj == s.object:
                    ov = min(t1, s.t_end) - max(t0, s.t_start)
                    if ov > overlap:
                        best, overlap = rot, ov
            if best is not None:
                feats.append(extract_features(s, preset, scene))
                ys.append(best)
        logger.info("%d of %d actions labelled", len(ys), len(segments))
        if not ys:
            raise RecordingError(
                f"none of the {len(labels)} labels overlaps one of the {len(segments)} actions found "
                "in the recordings (check the object names and the times: the recordings' own clock)",
                source=args.labels)
    else:
        from integration.experiment import PROTOCOLS, labelled_actions

        feats, ys = [], []
        for name, make in PROTOCOLS.items():
            if preset.name.startswith("paper-") and preset.name != f"paper-{name}":
                continue  # a paper preset holds the parameters of its own protocol only
            protocol = make(args.seed)
            with Progress(len(protocol.demonstrations), f"features {name}", enabled=not args.json) as bar:
                for e in labelled_actions(protocol, preset, bar.update):
                    feats.append(e.features)
                    ys.append(e.rotation)
    if len(set(ys)) < 2:
        have = "with" if ys and ys[0] else "without"
        raise ConfigurationError(f"training needs labelled actions both with and without rotation; "
                                 f"all {len(ys)} labelled actions are {have} rotation")
    model = train_rotation_classifier(feats, ys, preset)
    model.save(output)
    pred = model.predict(rotation_sequences(feats, preset))
    train_acc = float(np.mean(pred == np.asarray(ys)))
    if args.json:
        _emit({"model": str(output), "preset": preset.name, "actions": len(ys),
               "with_rotation": int(sum(ys)), "training_accuracy": train_acc})
    else:
        print(f"wrote {output}: {len(ys)} actions ({sum(ys)} with rotation), preset {preset.name}, "
              f"training accuracy {pct(train_acc)}")
    return 0
