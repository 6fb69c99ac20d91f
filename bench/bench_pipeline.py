"""Throughput of segmentation + extraction + classification (issue 2, section 5).

Prints, for recordings of the demonstration generator:

* samples per second through the pipeline for one object and for 20 objects
  interleaved, each beside the baseline: a single numpy pass that reads every
  sample once (``np.diff`` over the log's time, position and orientation arrays);
* the CPU time of one 10 s action at 50 Hz through the pipeline.

Goals: one 10 s action in under 1 ms of CPU; the pipeline within 30x of the
baseline. CPU time is ``time.process_time`` (the machines are noisy; ratios are
measured in the same run).

Run: ``python bench/bench_pipeline.py [--quick]``; ``--markdown FILE`` also writes
the figures as a Markdown table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from integration.demonstrations import continuous_log
from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.areas.batch import LocationAreaModel
from knowledge.pipeline.analysis import location_area_points, rotation_sequences
from knowledge.pipeline.extraction import extract_features
from knowledge.pipeline.presets import get_preset
from knowledge.records.scene import Scene
from knowledge.records.segment import Segment
from knowledge.rotation.classifier import RotationClassifier
from knowledge.segmentation import segment_by_grasp_flag, segment_recording
from knowledge.trajectories.trajectory import Trajectory


def cpu_time(fn, repeat: int) -> float:
    """Best-of-3 mean CPU seconds per call of ``fn`` over ``repeat`` calls."""
    best = np.inf
    for _ in range(3):
        t0 = time.process_time()
        for _ in range(repeat):
            fn()
        best = min(best, (time.process_time() - t0) / repeat)
    return best


def baseline(recording) -> None:
    """One numpy pass over every sample of the log."""
    for body in recording.bodies.values():
        tr = body.trajectory
        np.diff(tr.t)
        np.diff(tr.position, axis=0)
        np.diff(tr.orientation, axis=0)


class Pipeline:
    """Segmentation + extraction + classification with models fitted beforehand."""

    def __init__(self, preset, scene, model, areas, classes):
        self.preset, self.scene, self.model, self.areas, self.classes = preset, scene, model, areas, classes

    def run(self, recording) -> int:
        segments = segment_recording(recording, self.scene, self.preset.segmentation)
        return self.classify([extract_features(s, self.preset, self.scene) for s in segments])

    def classify(self, features) -> int:
        if not features:
            return 0
        self.model.predict(rotation_sequences(features, self.preset))
        self.classes.predict([f.max_acceleration for f in features])
        self.areas.predict(location_area_points(features))
        return len(features)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter logs")
    ap.add_argument("--markdown", metavar="FILE")
    args = ap.parse_args()
    preset = get_preset("default")
    model = RotationClassifier.load_packaged(preset.rotation_model)
    scene = Scene(name="bench")

    duration = 120.0 if args.quick else 600.0
    single, _ = continuous_log(seed=1, n_objects=1, duration_s=duration, rate_hz=50.0)
    many, _ = continuous_log(seed=2, n_objects=20, duration_s=duration / 2, rate_hz=50.0)

    # Fit the batch-level models once (they are learned state, not per-action work).
    feats = [extract_features(s, preset, scene) for s in segment_recording(single, scene, preset.segmentation)]
    areas = LocationAreaModel(**preset.location_areas.model_params()).fit(location_area_points(feats))
    classes = AccelerationClasses(preset.acceleration.n_classes).fit([f.max_acceleration for f in feats])
    pipe = Pipeline(preset, scene, model, areas, classes)

    rows = []
    for label, rec in (("1 object", single), ("20 objects interleaved", many)):
        n = sum(len(b.trajectory) for b in rec.bodies.values())
        t_base = cpu_time(lambda rec=rec: baseline(rec), 20)
        t_pipe = cpu_time(lambda rec=rec: pipe.run(rec), 1)
        n_actions = pipe.run(rec)
        rows.append((f"pipeline, {label} ({n} samples, {n_actions} actions)",
                     n / t_pipe, n / t_base, t_pipe / t_base))

    # One 10 s action at 50 Hz, with 1 s of rest on both sides, grasp flag given.
    rng = np.random.default_rng(0)
    t = np.arange(600) / 50.0
    s = np.clip((t - 1.0) / 10.0, 0, 1)
    prof = 10 * s**3 - 15 * s**4 + 6 * s**5
    p = np.c_[0.6 * prof, 0.1 * np.sin(np.pi * s), 0.8 + 0.1 * np.sin(np.pi * s)] + rng.normal(0, 3e-4, (600, 3))
    q = np.tile([0, 0, 0, 1.0], (600, 1))
    tr = Trajectory(t, p, q, name="cup")
    from knowledge.trajectories.recording import TrackedBody

    body = TrackedBody("cup", tr, (t >= 1.0) & (t <= 11.0))

    def one_action():
        segs = segment_by_grasp_flag(body, preset.segmentation)
        pipe.classify([extract_features(sg, preset, scene) for sg in segs])

    t_action = cpu_time(one_action, 200)
    t_action_base = cpu_time(lambda: (np.diff(tr.t), np.diff(tr.position, axis=0),
                                      np.diff(tr.orientation, axis=0)), 2000)
    seg = Segment("cup", tr, 50, 550, "grasped")
    t_extract = cpu_time(lambda: extract_features(seg, preset, scene), 200)

    lines = ["| measurement | pipeline | baseline (numpy pass) | ratio |", "|---|---|---|---|"]
    for label, sps, bps, ratio in rows:
        lines.append(f"| {label} | {sps:,.0f} samples/s | {bps:,.0f} samples/s | {ratio:.1f}x |")
    lines.append(f"| one 10 s action at 50 Hz (segment + extract + classify), CPU | {1e3 * t_action:.3f} ms | "
                 f"{1e3 * t_action_base:.4f} ms | {t_action / t_action_base:.0f}x |")
    lines.append(f"| of which extraction only | {1e3 * t_extract:.3f} ms | | |")
    out = "\n".join(lines)
    print(out)
    print(f"goal: one action < 1 ms CPU: {'met' if t_action < 1e-3 else 'MISSED'}; "
          f"pipeline within 30x of the numpy pass: "
          f"{'met' if max(r[3] for r in rows) <= 30 else 'MISSED'}")
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(out + "\n")


if __name__ == "__main__":
    main()
