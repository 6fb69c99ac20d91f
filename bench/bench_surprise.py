"""Surprise detection measured on generated streams with injected changes (issue 9, part 4).

Streams (:mod:`integration.demonstrations.changes`): 600 s continuous logs of
four objects, per seed and stream variant (marker rig with a grasp column,
stereo camera, offset hand markers without a grasp column, no grasp column
and no hands) one without a change and one per change kind (``tilted``,
``new_place``, ``pushed``, ``faster``; object and action drawn per seed).
Each is written as a CSV log and a scene file and learned in process as
``knowledge analyze`` learns it (:func:`integration.replay.measure_recordings`
then :func:`knowledge.pipeline.analysis.learn_features`, Atlas priors).
Scored by :mod:`integration.demonstrations.change_scoring`:

* false surprises per 100 actions after 10 warm-up actions per object, on
  the streams without a change (goals: < 1 marker tracking, < 2 vision; the
  marker rig's other two variants are held to the tracking goal) and away
  from the change on the others; hypotheses confirmed there;
* detection: a surprise of the change's kind (``unknown_area`` at the changed
  action itself, the others at it or how many actions later), its hypothesis
  confirmed within 3 actions of the object;
* right hypothesis: the confirmed hypothesis names the changed property and,
  where an Atlas state explains the change, the state change to it (goal >= 90 %);
* run time: reading (parse, segment, measure) against learning without
  surprises and with them, in the same run.

Seeds: ``--tune`` runs the tuning seeds 100-104, 200-209 and 300-309 (where
the thresholds and the model's parameters were chosen; 200-209 and 300-309
were held out in earlier rounds); by default the held-out seeds 800-809, where
nothing was tuned (400-409, 500-509, 600-609 and 700-709 were the held-out sets of the
third, fourth, fifth and seventh rounds, looked at since: not held out any more). ``--set NAME=VALUE`` overrides a ``SurpriseParams`` field of the
preset; ``--sweep NAME=V1,V2,...`` learns every stream once per value (the
streams are read once), for sweeping a threshold.

Run: ``python bench/bench_surprise.py [--tune] [--seeds 200,201] [--variants tracking,vision]
[--kinds tilted,faster] [--set rotation_bits=6] [--sweep acceleration_bits=6,8,10] [--json]
[--details] [--jobs 2] [--keep DIR] [--no-csv]``. A full held-out run (200 streams)
takes ~25 min on two cores, most of it generating and writing the CSV logs;
``--no-csv`` learns the generated recordings directly (no duplicate rows).
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import math
import os
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, fields, replace
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from integration.demonstrations.change_scoring import (
    WARM_UP,
    Detection,
    FalseSurprises,
    explaining_states,
    false_surprises,
    score_change,
)
from integration.demonstrations.changes import (
    CHANGE_KINDS,
    VARIANTS,
    changed_log,
    draw_change,
    write_changed_log,
)

TUNING_SEEDS = (100, 101, 102, 103, 104, *range(200, 210), *range(300, 310))
HELD_OUT_SEEDS = tuple(range(800, 810))
#: False surprises per 100 actions, at most (tracking and vision are the issue's;
#: the marker rig's other variants are held to the tracking goal).
FALSE_GOAL = {"tracking": 1.0, "vision": 2.0, "offset-hands": 1.0, "no-grasp": 1.0}
CONFIRM_WITHIN = 3
RIGHT_GOAL = 0.90
DELAY_BINS = ("0", "1", "2", "3", ">3", "never")


@dataclass
class StreamResult:
    """What one stream gave under each setting."""

    seed: int
    variant: str
    kind: str | None
    n_records: int = 0
    #: Stage -> (wall, CPU of the worker process) seconds: ``generate``,
    #: ``write``, ``read``, ``learn without surprise``, ``learn <setting>``.
    times: dict[str, tuple[float, float]] = field(default_factory=dict)
    false: dict[str, FalseSurprises] = field(default_factory=dict)
    detection: dict[str, Detection] = field(default_factory=dict)
    #: Why the stream could not be generated (its object had no action where the change
    #: could start); such a stream is reported and left out of every figure.
    not_generated: str | None = None


def parse_value(name: str, text: str, current: Any) -> Any:
    """``text`` as the type of a SurpriseParams field whose value is ``current``."""
    if isinstance(current, bool):
        if text.lower() not in ("true", "false", "1", "0"):
            raise SystemExit(f"--set {name}: expected true or false, got {text!r}")
        return text.lower() in ("true", "1")
    try:
        return type(current)(text)
    except ValueError:
        raise SystemExit(f"--set {name}: expected a {type(current).__name__}, got {text!r}") from None


def settings(base_surprise: Any, sets: list[str], sweeps: list[str]) -> dict[str, dict[str, Any]]:
    """Label -> SurpriseParams overrides: the ``--set`` ones, times each ``--sweep`` combination."""
    known = {f.name for f in fields(base_surprise)}

    def split(item: str, option: str) -> tuple[str, str]:
        name, sep, value = item.partition("=")
        if not sep or name not in known:
            raise SystemExit(f"{option} {item!r}: expected NAME=VALUE with NAME one of {', '.join(sorted(known))}")
        return name, value

    fixed = {}
    for item in sets:
        name, value = split(item, "--set")
        fixed[name] = parse_value(name, value, getattr(base_surprise, name))
    axes = []
    for item in sweeps:
        name, values = split(item, "--sweep")
        axes.append([(name, parse_value(name, v, getattr(base_surprise, name))) for v in values.split(",")])
    out = {}
    for combo in itertools.product(*axes) if axes else [()]:
        overrides = {**fixed, **dict(combo)}
        label = " ".join(f"{k}={v}" for k, v in overrides.items()) or "preset"
        out[label] = overrides
    return out


class _Clock:
    """Wall and process CPU time of a ``with`` block, added to ``times[stage]``."""

    def __init__(self, times: dict[str, tuple[float, float]], stage: str):
        self.times, self.stage = times, stage

    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def __exit__(self, *exc):
        w, c = self.times.get(self.stage, (0.0, 0.0))
        self.times[self.stage] = (w + time.perf_counter() - self.wall, c + time.process_time() - self.cpu)


@cache
def _model(name: str):
    from knowledge.rotation.classifier import RotationClassifier

    return RotationClassifier.load_packaged(name)


@cache
def _atlas():
    from atlas import default_atlas

    return default_atlas()


def run_stream(task: tuple) -> StreamResult:
    """Generate, write, read and learn one stream under every setting; score it."""
    from integration.replay import measure_recordings
    from integration.scene_file import load_scene
    from knowledge.pipeline.analysis import learn_features
    from knowledge.pipeline.presets import get_preset

    seed, variant, kind, preset_name, setting_map, keep, duration_s, use_csv = task
    logging.getLogger("integration.readers").setLevel(logging.ERROR)  # duplicate rows are expected
    preset = get_preset(preset_name)
    change = draw_change(seed, kind) if kind else None
    result = StreamResult(seed, variant, kind)
    from knowledge.errors import ConfigurationError

    with _Clock(result.times, "generate"):
        try:
            log = changed_log(seed, change, variant, duration_s=duration_s)
        except ConfigurationError as exc:  # e.g. no action of the object can be pushed from `at` on
            result.not_generated = str(exc)
            return result
    if use_csv:
        with tempfile.TemporaryDirectory() as tmp:
            with _Clock(result.times, "write"):
                csv_path, scene_path, _ = write_changed_log(log, keep or tmp)
            with _Clock(result.times, "read"):
                scene = load_scene(scene_path)
                _, features, _ = measure_recordings([str(csv_path)], scene, preset)
    else:  # the recording as generated: what measure_recordings does after reading
        from knowledge.pipeline.extraction import extract_features_batch
        from knowledge.segmentation import segment_recording

        with _Clock(result.times, "read"):
            scene = log.scene
            feats = extract_features_batch(segment_recording(log.recording, scene, preset.segmentation),
                                           preset, scene)
            features = [sorted(feats, key=lambda f: (f.segment.t_start, f.object))]
    model, atlas = _model(preset.rotation_model), _atlas()
    base = replace(preset, surprise=replace(preset.surprise, enabled=False))
    with _Clock(result.times, "learn without surprise"):
        learn_features(features, base, model, scene, priors=atlas.registration_prior)
    explaining: tuple[str, ...] = ()
    if log.truth is not None:
        prior = atlas.registration_prior(log.truth.class_name, log.truth.grasp)
        explaining = explaining_states(kind, [prior, *prior.alternatives]) if prior else ()
    for label, overrides in setting_map.items():
        p = replace(preset, surprise=replace(preset.surprise, **overrides))
        with _Clock(result.times, f"learn {label}"):
            analysis = learn_features(features, p, model, scene, priors=atlas.registration_prior)
        lines = [r.to_json_dict() for r in analysis.records]
        result.n_records = len(lines)
        result.false[label] = false_surprises(lines, log.actions, log.truth)
        if log.truth is not None:
            result.detection[label] = score_change(lines, log.actions, log.truth, explaining)
    return result


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.0f} %"


def _rate(items: list, pred) -> float:
    return sum(map(pred, items)) / len(items) if items else float("nan")


def _delay_bin(d: Detection) -> str:
    if not d.detected:
        return "never"
    return str(d.delay) if d.delay <= 3 else ">3"


def _table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows, strict=True)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths, strict=True))  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)])


def report(results: list[StreamResult], labels: list[str], variants: list[str], kinds: list[str],
           as_json: bool, details: bool, seeds: tuple[int, ...]) -> None:
    """Print the figures beside their goals (or JSON lines)."""
    out_json: list[dict] = []
    text: list[str] = []
    for r in (r for r in results if r.not_generated is not None):
        text.append(f"not generated, left out: seed {r.seed} {r.variant} {r.kind}: {r.not_generated}")
        out_json.append({"section": "not_generated", "seed": r.seed, "variant": r.variant,
                         "kind": r.kind, "reason": r.not_generated})
    results = [r for r in results if r.not_generated is None]
    for label in labels:
        text.append(f"\n== setting: {label}; seeds {','.join(map(str, seeds))}; warm-up {WARM_UP} actions "
                    "per object ==\n")
        rows = []
        for v in variants:
            for which, pick in (("no change", lambda r: r.kind is None), ("away from change",
                                                                           lambda r: r.kind is not None)):
                fs = sum((r.false[label] for r in results if r.variant == v and pick(r)), FalseSurprises())
                goal = FALSE_GOAL.get(v, float("nan"))
                ok = fs.per_100 < goal if fs.n_actions else False
                kinds_txt = ", ".join(f"{k} {n}" for k, n in fs.by_kind.most_common()) or "-"
                objs_txt = ", ".join(f"{k} {n}" for k, n in fs.by_object.most_common()) or "-"
                rows.append([v, which, fs.n_actions, fs.n_surprises, f"{fs.per_100:.2f}", f"< {goal:g}",
                             "yes" if ok else "NO", f"{fs.confirmed_per_100:.2f}", kinds_txt, objs_txt])
                out_json.append({"section": "false_surprises", "setting": label, "variant": v, "streams": which,
                                 "actions": fs.n_actions, "surprises": fs.n_surprises,
                                 "per_100": round(fs.per_100, 3), "goal_per_100": goal, "meets_goal": ok,
                                 "confirmed_per_100": round(fs.confirmed_per_100, 3),
                                 "by_kind": dict(fs.by_kind), "by_object": dict(fs.by_object)})
                for r in (r for r in results if details and r.variant == v and pick(r)):
                    for obj, t, k, score in r.false[label].events:
                        out_json.append({"section": "false_event", "setting": label, "variant": v,
                                         "streams": which, "seed": r.seed, "change": r.kind, "object": obj,
                                         "t_start": round(t, 2), "kind": k, "score": score})
        text.append(_table(["variant", "streams", "actions", "surprises", "per 100", "goal", "met",
                            "confirmed H per 100", "by kind", "by object"], rows))
        rows = []
        for v in [*variants, "all"]:
            for k in [*kinds, "all"]:
                ds = [r.detection[label] for r in results if r.kind is not None and (v == "all" or r.variant == v)
                      and (k == "all" or r.kind == k)]
                if not ds:
                    continue
                delays = Counter(_delay_bin(d) for d in ds)
                detected = _rate(ds, lambda d: d.detected)
                confirmed = _rate(ds, lambda d: d.confirmed_within(CONFIRM_WITHIN))
                right = _rate(ds, lambda d: d.right)
                with_state = [d for d in ds if d.right_state is not None]
                rows.append([v, k, len(ds), _pct(detected), " ".join(f"{b}:{delays[b]}" for b in DELAY_BINS),
                             _pct(confirmed), _pct(right), _pct(_rate(ds, lambda d: d.right_property)),
                             _pct(_rate(with_state, lambda d: d.right_state)),
                             "yes" if right >= RIGHT_GOAL else "NO"])
                out_json.append({"section": "detection", "setting": label, "variant": v, "kind": k,
                                 "changes": len(ds), "detected": round(detected, 4),
                                 "delays": {b: delays[b] for b in DELAY_BINS},
                                 "confirmed_within_3": round(confirmed, 4), "right_hypothesis": round(right, 4),
                                 "right_property": round(_rate(ds, lambda d: d.right_property), 4),
                                 "right_state": (round(_rate(with_state, lambda d: d.right_state), 4)
                                                 if with_state else None),
                                 "goal_detected": 1.0, "goal_confirmed_within_3": 1.0,
                                 "goal_right_hypothesis": RIGHT_GOAL})
        text.append("\nDetection (goals: detected 100 %, unknown_area at the changed action; confirmed within "
                    f"{CONFIRM_WITHIN} actions 100 %; right hypothesis >= {100 * RIGHT_GOAL:.0f} %)\n")
        text.append(_table(["variant", "change", "n", "detected", "delay (actions)", f"confirmed <= {CONFIRM_WITHIN}",
                            "right H", "right property", "right state", "right >= 90 %"], rows))
        if details:
            rows = []
            for r in results:
                d = r.detection.get(label)
                if d is None:
                    continue
                out_json.append({"section": "change", "setting": label, "seed": r.seed, "variant": r.variant,
                                 "kind": r.kind, "object": d.object, "detected": d.detected, "delay": d.delay,
                                 "score": d.score, "hypothesis": d.hypothesis,
                                 "confirmed_delay": d.confirmed_delay, "confirmed": d.confirmed,
                                 "right": d.right, "explaining": list(d.explaining),
                                 "other_kinds": dict(d.other_kinds)})
                c = d.confirmed or {}
                rows.append([r.seed, r.variant, r.kind, d.object, _delay_bin(d), d.hypothesis or "-",
                             d.confirmed_delay if d.confirmed_delay is not None else "-",
                             f"{c.get('kind', '-')} {c.get('property', '-')} {c.get('from', '-')}->{c.get('to', '-')}",
                             ",".join(d.explaining) or "-",
                             ", ".join(f"{k} {n}" for k, n in d.other_kinds.most_common()) or "-"])
            text.append("\n" + _table(["seed", "variant", "change", "object", "delay", "H", "confirmed at",
                                       "confirmed hypothesis", "explaining states", "other kinds after"], rows))
    stages = ["generate", "write", "read", "learn without surprise", *(f"learn {lb}" for lb in labels)]
    rows = []
    for v in variants:
        mine = [r for r in results if r.variant == v]
        n = sum(r.n_records for r in mine)
        tot = {st: np.sum([r.times.get(st, (0.0, 0.0)) for r in mine], axis=0) for st in stages}
        base = tot["learn without surprise"]
        for st in stages[2:]:
            w, c = tot[st]
            extra = "" if st in ("read", "learn without surprise") else \
                f"{1e3 * (c - base[1]) / max(n, 1):+.2f}"
            rows.append([v, len(mine), n, st, f"{w:.1f}", f"{c:.1f}", f"{1e3 * c / max(n, 1):.2f}",
                         f"{100 * c / tot['read'][1]:.0f} %" if tot["read"][1] else "-", extra])
        out_json.append({"section": "run_time", "variant": v, "streams": len(mine), "actions": n,
                         **{f"{st} wall_s": round(float(tot[st][0]), 3) for st in stages},
                         **{f"{st} cpu_s": round(float(tot[st][1]), 3) for st in stages}})
    text.append("\nRun time, summed over the streams (reading = parse the CSV (not with --no-csv), segment, measure; learning = "
                "classify, judge, learn: the path of `knowledge analyze`; CPU = the worker's process time; "
                f"generating {sum(r.times['generate'][0] for r in results):.0f} s and writing CSV "
                f"{sum(r.times.get('write', (0.0, 0.0))[0] for r in results):.0f} s wall in all)\n")
    text.append(_table(["variant", "streams", "actions", "stage", "wall [s]", "CPU [s]", "CPU [ms/action]",
                        "CPU vs reading", "surprise cost [CPU ms/action]"], rows))
    if as_json:
        for d in out_json:
            print(json.dumps(d))
    else:
        print("\n".join(text))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tune", action="store_true", help="the tuning seeds 100-104, 200-209, 300-309 (default: the held-out 800-809; "
                         "400-409, 500-509, 600-609 and 700-709 were earlier held-out sets)")
    ap.add_argument("--seeds", help="comma-separated seeds (overrides --tune; 400-409, 500-509, 600-609 and "
                    "700-709 were the third, fourth, fifth and seventh rounds' held-out sets)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"of {', '.join(VARIANTS)}")
    ap.add_argument("--kinds", default=",".join(CHANGE_KINDS), help=f"of {', '.join(CHANGE_KINDS)}")
    ap.add_argument("--preset", default="default")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a SurpriseParams field of the preset (repeatable)")
    ap.add_argument("--sweep", action="append", default=[], metavar="NAME=V1,V2",
                    help="learn every stream once per value (repeatable: every combination)")
    ap.add_argument("--duration", type=float, default=600.0, help="length of each stream, s")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--keep", metavar="DIR", help="keep the CSV logs, scene and truth files here")
    ap.add_argument("--no-csv", action="store_true",
                    help="learn the generated recordings without writing and reading CSV logs (faster; "
                         "no duplicate rows)")
    ap.add_argument("--json", action="store_true", help="JSON lines instead of tables")
    ap.add_argument("--details", action="store_true", help="every change and every false surprise")
    args = ap.parse_args(argv)

    from knowledge.pipeline.presets import get_preset

    seeds = (tuple(int(s) for s in args.seeds.split(",")) if args.seeds
             else TUNING_SEEDS if args.tune else HELD_OUT_SEEDS)
    variants = args.variants.split(",")
    kinds = args.kinds.split(",")
    for v in variants:
        if v not in VARIANTS:
            raise SystemExit(f"unknown variant {v!r}; known: {', '.join(VARIANTS)}")
    for k in kinds:
        if k not in CHANGE_KINDS:
            raise SystemExit(f"unknown change {k!r}; known: {', '.join(CHANGE_KINDS)}")
    preset = get_preset(args.preset)
    setting_map = settings(preset.surprise, args.set, args.sweep)
    keep = str(Path(args.keep).resolve()) if args.keep else None
    tasks = [(s, v, k, args.preset, setting_map, keep, args.duration, not args.no_csv)
             for s in seeds for v in variants for k in [None, *kinds]]
    t0 = time.perf_counter()
    results: list[StreamResult] = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for r in pool.map(run_stream, tasks):
            results.append(r)
            if not args.json:
                print(f"\r{len(results)}/{len(tasks)} streams", end="", file=sys.stderr, flush=True)
    if not args.json:
        print(f"\r{len(tasks)} streams in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    report(results, list(setting_map), variants, kinds, args.json, args.details, seeds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
