"""The ``default`` path test (arbitrary movement vs constrained trajectory) on generated path cases.

Prints, per seed set (the seeds its thresholds were chosen on, and the held-out
ones, :mod:`integration.demonstrations.paths`) and sensor (marker tracker 50 Hz,
stereo camera 30 Hz): cases, accuracy, the share of arbitrary movements found
(those that return, those that end at another place) and the share of
constrained ones called arbitrary, for the ``default`` preset's ``wander`` test
and, beside it, for the ``reversals`` test it replaced. Then the CPU cost of
the path test per action, batched over a continuous log and for one action.

Run: ``python bench/bench_paths.py [--quick] [--markdown FILE]``.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from bench_pipeline import cpu_time  # bench/ is the script's folder: on the path

from integration.demonstrations import continuous_log
from integration.demonstrations.paths import HELD_OUT_SEEDS, TUNING_SEEDS, path_cases, score_paths
from integration.experiment import demonstration_segment
from knowledge.features import ragged
from knowledge.features.path_shape import classify_path, classify_path_batch
from knowledge.features.preprocessing import preprocess, preprocess_batch
from knowledge.pipeline.extraction import _BatchSmoothed, _raw_samples, extract_features_batch
from knowledge.pipeline.presets import get_preset
from knowledge.records.scene import Scene
from knowledge.segmentation import segment_recording


def figures(presets: dict, seeds: tuple[int, ...], sensor: str, n_actions: int) -> dict:
    """Per preset label: the :class:`~integration.demonstrations.paths.PathScores` of the seeds."""
    kinds: list[str] = []
    decided: dict[str, list[str]] = {label: [] for label in presets}
    for seed in seeds:
        cases = path_cases(seed, n_actions, sensor)
        segments = [demonstration_segment(d) for d in cases.demonstrations]
        kinds += cases.kinds
        for label, preset in presets.items():
            decided[label] += [f.path.path for f in extract_features_batch(segments, preset, cases.scene)]
    return {label: score_paths(kinds, d) for label, d in decided.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="100 cases per seed instead of 200")
    ap.add_argument("--markdown", metavar="FILE")
    args = ap.parse_args()
    n_actions = 100 if args.quick else 200
    default = get_preset("default")
    presets = {"wander (default)": default,
               "reversals (before)": default.with_changes(path=replace(default.path, method="reversals"))}
    lines = ["| seeds | sensor | test | cases | accuracy | arbitrary found (return / elsewhere) "
             "| constrained called arbitrary |", "|---|---|---|---|---|---|---|"]
    for set_label, seeds in (("tuning", TUNING_SEEDS), ("held out", HELD_OUT_SEEDS)):
        for sensor in ("tracking", "vision"):
            for label, sc in figures(presets, seeds, sensor, n_actions).items():
                lines.append(
                    f"| {set_label} {','.join(map(str, seeds))} | {sensor} | {label} | {sc.n} "
                    f"| {100 * sc.accuracy:.1f} % | {100 * sc.found:.1f} % "
                    f"({100 * sc.rate('arbitrary-return'):.1f} / {100 * sc.rate('arbitrary-elsewhere'):.1f}) "
                    f"| {100 * sc.false_arbitrary:.1f} % |")
    # Cost of the path test alone, per action.
    scene = Scene(name="bench")
    log, _ = continuous_log(seed=1, n_objects=1, duration_s=120.0 if args.quick else 600.0, rate_hz=50.0)
    segments = segment_recording(log, scene, default.segmentation)
    pre = preprocess_batch(_raw_samples(segments), default.preprocessing)
    periods = ragged.sample_periods(pre)
    smoothed = _BatchSmoothed(pre, periods)(default.path.smoothing_s)
    one = preprocess(segments[0].trajectory, default.preprocessing)
    lines += ["", "| path test CPU per action | wander (default) | reversals (before) |", "|---|---|---|"]
    batched, single = [], []
    for preset in presets.values():
        batched.append(cpu_time(lambda p=preset: classify_path_batch(
            pre.t, smoothed, pre.offsets, p.path, raw_position=pre.position_columns,
            orientation=pre.orientation_columns, periods=periods), 5) / len(segments))
        single.append(cpu_time(lambda p=preset: classify_path(one, p.path), 200))
    lines.append(f"| batched over a {len(segments)}-action log | {1e6 * batched[0]:.0f} us "
                 f"| {1e6 * batched[1]:.0f} us |")
    lines.append(f"| one {one.duration:.0f} s action (classify_path) | {1e6 * single[0]:.0f} us "
                 f"| {1e6 * single[1]:.0f} us |")
    out = "\n".join(lines)
    print(out)
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(out + "\n")


if __name__ == "__main__":
    main()
