"""The stateless sub-commands: ``analyze``, ``evaluate``, ``train-rotation`` and ``demo``.

Each imports its heavy dependencies (scikit-learn and hmmlearn behind the
pipeline, pandas and rosbags behind the readers, matplotlib behind the
pictures) inside the function that runs it, so the other commands start
without them.
"""

from __future__ import annotations

import argparse
import csv
import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from integration.cli.inputs import read_recordings, rotation_model, segments_of, warn_scene_classes
from integration.cli.map_output import (
    ACC_UNIT,
    acceleration_classes_line,
    export_map,
    print_knowledge,
)
from integration.cli.output import (
    CommandError,
    emit,
    file_in,
    format_table,
    output_dir,
    pct,
)
from integration.cli.progress import Progress
from integration.cli.surprise_output import print_surprises, surprise_summary
from integration.scene_file import load_scene
from knowledge.errors import ConfigurationError, RecordingError
from knowledge.formatting import plural
from knowledge.records.scene import Scene

if TYPE_CHECKING:
    from integration.demonstrations import Protocol
    from knowledge.pipeline.evaluation import EvaluationResult

logger = logging.getLogger(__name__)


def analyze(args: argparse.Namespace) -> int:
    """``knowledge analyze``: one line per action, learned as ``replay`` would into a new scene."""
    from atlas import default_atlas
    from integration.replay import analyze_recordings
    from knowledge.pipeline.presets import get_preset

    preset = get_preset(args.preset)
    atlas = default_atlas()
    if args.scene:
        scene = load_scene(args.scene)
        warn_scene_classes(scene, atlas, args.scene)
    else:
        scene = Scene(name="analyze")
    model = rotation_model(args, preset)
    export = output_dir(args.export, "the Functionality Map") if args.export else None
    analysis = analyze_recordings(args.recordings, scene, preset, model, atlas=atlas,
                                  strict=args.strict)
    if not analysis.records:
        logger.warning("no actions found in %s", plural(len(args.recordings), "recording"))
    if export is not None:  # before any output: a failed export leaves stdout empty
        for p in export_map(analysis.graph, export, scene.name):
            logger.info("wrote %s", p)
    if args.json:
        for r in analysis.records:
            emit(r.to_json_dict())
        return 0
    rows = [(r.object, r.class_name or "-", f"{r.t_start:.2f}", f"{r.t_end:.2f}",
             r.start_area or "unknown", r.end_area or "unknown", r.mode, r.path,
             "yes" if r.rotation else "no", f"{r.max_acceleration:.2f}", r.acceleration_class,
             f"{r.pickup_speed:.3f}", r.grasp or "-") for r in analysis.records]
    print(format_table(["object", "class", "t_start [s]", "t_end [s]", "from", "to", "mode", "path",
                        "rotation", f"max_acc [{ACC_UNIT}]", "acc_class", "pickup_speed [m/s]",
                        "grasp"], rows,
                       title=f"{plural(len(rows), 'action')}, preset {preset.name}"))
    print(acceleration_classes_line(analysis.acceleration_classes))
    lines = [r.to_json_dict() for r in analysis.records]
    print_surprises(lines)
    print(surprise_summary(lines))
    return 0


def _score_rows(results: Sequence[EvaluationResult]) -> list[tuple]:
    rows = []
    for res in results:
        for row in res.rows():
            rows.append((res.protocol, res.preset, row["property"], pct(row["accuracy"]),
                         pct(row["paper_accuracy"]), pct(row["tpr"]), pct(row["paper_tpr"]),
                         pct(row["tnr"]), pct(row["paper_tnr"]), row["n"]))
    return rows


def print_evaluation(results: Sequence[EvaluationResult]) -> None:
    """Table II, Table III and the Location Area rate beside the paper's figures."""
    from knowledge.pipeline.evaluation import PAPER_TABLE_III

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
    from knowledge.pipeline.presets import get_preset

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
                    emit(row)
    if not args.json:
        print_evaluation(results)
    return 0


def write_protocol_recordings(protocol: Protocol, out_dir: Path) -> list[Path]:
    """One CSV log per object of a protocol, its demonstrations one after another in time.

    Parameters
    ----------
    protocol : Protocol
    out_dir : Path
        Made when missing; each log is ``<protocol>-<object>.csv`` in it.

    Returns
    -------
    list of Path

    Raises
    ------
    CommandError
        A log's name would land outside ``out_dir`` (nothing is written then).
    """
    from integration.demonstrations.protocol_logs import protocol_recordings
    from integration.readers.csv_log import write_csv_log

    recordings, _ = protocol_recordings(protocol)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {obj: file_in(out_dir, f"{protocol.name}-{obj}.csv") for obj in recordings}
    for obj, rec in recordings.items():
        write_csv_log(paths[obj], rec)
    return list(paths.values())


def second_lab(scene: Scene) -> Scene:
    """The demo's second lab: ``scene`` turned 30 degrees about z, scaled by 1.15, moved, objects renamed.

    What ``knowledge transfer`` seeds from the demo's scene (its scene file is
    written beside the demo's).
    """
    from integration.demonstrations.layouts import LayoutChange, moved_scene, renamed_objects

    change = LayoutChange(np.deg2rad(30.0), 1.15, np.array([1.5, -0.8, 0.05]))
    return moved_scene(scene, change, name="second-lab", rename=renamed_objects(scene, "lab2-"))


def demo(args: argparse.Namespace) -> int:
    """``knowledge demo``: the whole story, in sections (the later ones: :mod:`integration.cli.demo_story`).

    1. observe: generate the tracking protocol, write its CSV logs and scene files,
       replay them into the Working Memory; 2. learn: the tables and the map's
       pictures; 3.-6. surprised, revisions, transfer, plan
       (:func:`integration.cli.demo_story.tell`).
    """
    import yaml

    from atlas import default_atlas
    from integration.cli.demo_story import Story, heading, tell
    from integration.experiment import PROTOCOLS, protocol_scene
    from integration.replay import replay
    from integration.scene_file import scene_to_dict
    from knowledge.pipeline.presets import get_preset
    from knowledge.rotation.classifier import RotationClassifier
    from working_memory.engine import resolve_url
    from working_memory.store import WorkingMemory

    started = time.monotonic()
    if getattr(args, "gui", False):  # before the story, not at its last section
        from integration.sim.world import require_gui

        require_gui()
    preset = get_preset(args.preset)
    out = output_dir(args.out, "the demo's pictures")
    rec_dir = output_dir(out / "recordings", "the demo's recordings")
    if not args.json:
        heading(1, "Observe: people handling five objects (the paper's tracking protocol, generated)")
    with Progress(2, "generating, writing", enabled=not args.json) as bar:
        protocol = PROTOCOLS["tracking"](args.seed)
        scene = protocol_scene(protocol)
        bar.update()
        paths = write_protocol_recordings(protocol, rec_dir)
        scene_file = file_in(rec_dir, "scene.yaml")
        scene_file.write_text(yaml.safe_dump(scene_to_dict(scene), sort_keys=False))
        second = second_lab(scene)
        second_file = file_in(rec_dir, "second-lab.yaml")
        second_file.write_text(yaml.safe_dump(scene_to_dict(second), sort_keys=False))
        bar.update()
    if not args.json:
        print(f"Generated the paper's tracking protocol "
              f"({plural(len(protocol.demonstrations), 'demonstration')}, "
              f"{plural(len(paths), 'object')}) as CSV logs in {rec_dir}")
    url = resolve_url(args.db)
    model = RotationClassifier.load_packaged(preset.rotation_model)
    with WorkingMemory(url, atlas=default_atlas()) as memory:
        with Progress(1, f"replaying into {scene.name}", enabled=not args.json) as bar:
            summary = replay([str(p) for p in paths], scene, preset, model, memory,
                             on_progress=bar.set)
        G = memory.functionality_map(scene.name)
        info = memory.scene_info(scene.name)
        acceleration = memory.knowledge(scene.name).acceleration
        pictures = export_map(G, out, f"functionality-map-{scene.name}",
                              title=f"{scene.name} (revision {info['revision']})")
        if args.json:
            for a in summary.learned:
                emit(a.record.to_json_dict())
            for obj, c in sorted(G.graph["objects"].items()):
                emit({"object_container": obj, **c})
        else:
            _print_learned(summary, url, preset.name, info, G, acceleration, pictures)
        tell(Story(memory, scene, args, out, rec_dir), protocol, preset, model, second)
    if not args.json:
        print(f"\nThe whole story took {time.monotonic() - started:.0f} s. Try: knowledge show "
              f"{scene.name} --db {url}   |   knowledge surprises {scene.name} --object cup-handle "
              f"--db {url}\n     knowledge revisions {scene.name} --since 90 --db {url}   |   "
              f"knowledge plan milk --scene {scene.name} --baseline --db {url}   |   "
              f"knowledge show {second.name} --db {url}")
    return 0


def _print_learned(summary, url: str, preset: str, info: dict, G, acceleration,
                   pictures: Sequence[Path]) -> None:
    """Sections 1 (what the replay learned) and 2 (the tables and the map's pictures) in text."""
    if summary.learned:
        print(f"Replayed {plural(len(summary.learned), 'action')} into the Working Memory at {url} "
              f"(preset {preset}, one transaction per action).")
    n_known = len(summary.already_in_memory)
    if n_known:
        print(f"{plural(n_known, 'recording')} {'was' if n_known == 1 else 'were'} already in the "
              f"memory: nothing added.")
    print(f"Scene {G.graph.get('scene')}: {plural(info['actions'], 'action')}, "
          f"{plural(info['areas'], 'Location Area')}, {plural(info['objects'], 'object')}, "
          f"revision {info['revision']}.")
    lines = [a.record.to_json_dict() for a in summary.learned]
    if lines:
        print(f"The protocol changes how the objects are handled between its sequences (the "
              f"later ones tilt them): {surprise_summary(lines)}.")
        print_surprises(lines)
    from integration.cli.demo_story import heading

    heading(2, "Learn: what the memory knows (tables, and the map's picture)")
    print_knowledge(G, acceleration)
    print()
    for p in pictures:
        print(f"wrote {p}")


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
    from knowledge.pipeline.analysis import rotation_sequences, train_rotation_classifier
    from knowledge.pipeline.extraction import extract_features_batch
    from knowledge.pipeline.presets import get_preset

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
        scene = load_scene(args.scene) if args.scene else Scene(name="training")
        labels = _read_labels(args.labels)
        segments = segments_of(read_recordings(args.recordings, strict=False), scene, preset)
        labelled, ys = [], []
        for s in segments:
            best, overlap = None, 0.0
            for obj, t0, t1, rot in labels:
                if obj == s.object:
                    ov = min(t1, s.t_end) - max(t0, s.t_start)
                    if ov > overlap:
                        best, overlap = rot, ov
            if best is not None:
                labelled.append(s)
                ys.append(best)
        feats = extract_features_batch(labelled, preset, scene)
        logger.info("%d of %s labelled", len(ys), plural(len(segments), "action"))
        if not ys:
            raise RecordingError(
                f"none of the {plural(len(labels), 'label')} overlaps one of the "
                f"{plural(len(segments), 'action')} found in the recordings (check the object "
                "names and the times: the recordings' own clock)", source=args.labels)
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
        which = "the 1 labelled action is" if len(ys) == 1 else f"all {len(ys)} labelled actions are"
        raise ConfigurationError(f"training needs labelled actions both with and without rotation; "
                                 f"{which} {have} rotation")
    model = train_rotation_classifier(feats, ys, preset)
    model.save(output)
    pred = model.predict(rotation_sequences(feats, preset))
    train_acc = float(np.mean(pred == np.asarray(ys)))
    if args.json:
        emit({"model": str(output), "preset": preset.name, "actions": len(ys),
              "with_rotation": int(sum(ys)), "training_accuracy": train_acc})
    else:
        print(f"wrote {output}: {plural(len(ys), 'action')} ({sum(ys)} with rotation), "
              f"preset {preset.name}, training accuracy {pct(train_acc)}")
    return 0
