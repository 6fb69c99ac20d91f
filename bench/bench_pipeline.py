"""Throughput of segmentation + extraction + classification (issues 2 and 7).

Prints, for recordings of the demonstration generator:

* samples per second through the pipeline for one object (nearly every sample
  belongs to an action) and for 20 objects interleaved, each beside the baseline:
  a single numpy pass that reads every sample once (``np.diff`` over the log's
  time, position and orientation arrays), measured in the same run;
* the pipeline with the batched extraction
  (:func:`knowledge.pipeline.extraction.extract_features_batch`) and, for
  comparison in the same run, with one :func:`extract_features` call per action;
* where the time of the one-object log goes (segmentation, extraction,
  classification);
* the CPU time of one 10 s action at 50 Hz through the pipeline.

Goals: one 10 s action in under 1 ms of CPU; the pipeline within 30x of the
baseline. CPU time is ``time.process_time``: the mean per call over a trial of
at least :data:`MIN_TRIAL_S` of CPU (enough calls of the 0.05 ms numpy pass to
be read well above the clock's and the scheduler's granularity), best of
:data:`TRIALS` trials, the same for the pipeline and for the baseline. The
baseline is measured before and after the pipeline and the faster figure is
kept, so that neither side of a ratio gets the quieter moment of a noisy
machine (ratios are measured in the same run). BLAS runs on one thread, as in
the ``knowledge`` command line (:mod:`integration.blas_threads`).

The table also says how much of the one-object pipeline's CPU time is the
kernel's (system time) and how many pages it faults in per run: the C library
returns freed memory to the system after each run, so a run touches its
~5 MB of temporaries afresh (see ``MALLOC_TRIM_THRESHOLD_`` in glibc's
``mallopt``).

Run: ``python bench/bench_pipeline.py [--quick]``; ``--markdown FILE`` also writes
the figures as a Markdown table.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from integration.demonstrations import continuous_log
from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.areas.batch import LocationAreaModel
from knowledge.pipeline.analysis import location_area_points, rotation_sequences
from knowledge.pipeline.extraction import extract_features, extract_features_batch
from knowledge.pipeline.presets import get_preset
from knowledge.records.scene import Scene
from knowledge.records.segment import Segment
from knowledge.rotation.classifier import RotationClassifier
from knowledge.segmentation import segment_by_grasp_flag, segment_recording
from knowledge.trajectories.recording import TrackedBody
from knowledge.trajectories.trajectory import Trajectory

#: The pipeline within this many times the numpy pass (issue 2).
RATIO_GOAL = 30.0


#: Trials per measurement (the best is kept) and the least CPU time of one trial.
TRIALS = 5
MIN_TRIAL_S = 0.02


def cpu_time(fn, trials: int = TRIALS, min_trial_s: float = MIN_TRIAL_S) -> float:
    """Mean CPU seconds per call of ``fn``: best of ``trials`` trials of at least ``min_trial_s`` each.

    The number of calls per trial is calibrated once (doubled from one call
    until a trial lasts ``min_trial_s``), so a 0.05 ms function gets hundreds
    of calls a trial and a 50 ms one a single call.
    """
    repeat = 1
    while True:
        t0 = time.process_time()
        for _ in range(repeat):
            fn()
        spent = time.process_time() - t0
        if spent >= min_trial_s:
            break
        repeat = max(2 * repeat, int(repeat * 1.2 * min_trial_s / max(spent, 1e-6)))
    best = spent / repeat
    for _ in range(trials - 1):
        t0 = time.process_time()
        for _ in range(repeat):
            fn()
        best = min(best, (time.process_time() - t0) / repeat)
    return best


def kernel_share(fn, repeat: int = 10) -> tuple[float, float]:
    """Minor page faults per call of ``fn`` and the system part of its CPU time (0..1)."""
    fn()
    a = resource.getrusage(resource.RUSAGE_SELF)
    for _ in range(repeat):
        fn()
    b = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (b.ru_utime - a.ru_utime) + (b.ru_stime - a.ru_stime)
    return (b.ru_minflt - a.ru_minflt) / repeat, (b.ru_stime - a.ru_stime) / cpu if cpu > 0 else 0.0


def baseline(recording) -> None:
    """One numpy pass over every sample of the log."""
    for body in recording.bodies.values():
        tr = body.trajectory
        np.diff(tr.t)
        np.diff(tr.position, axis=0)
        np.diff(tr.orientation, axis=0)


def per_action(segments, preset, scene) -> list:
    """The extraction before issue 7: one :func:`extract_features` call per segment."""
    return [extract_features(s, preset, scene) for s in segments]


class Pipeline:
    """Segmentation + extraction + classification with models fitted beforehand."""

    def __init__(self, preset, scene, model, areas, classes, extract=extract_features_batch):
        self.preset, self.scene, self.model, self.areas, self.classes = preset, scene, model, areas, classes
        self.extract = extract

    def segments(self, recording) -> list[Segment]:
        return segment_recording(recording, self.scene, self.preset.segmentation)

    def run(self, recording) -> int:
        return self.classify(self.extract(self.segments(recording), self.preset, self.scene))

    def classify(self, features) -> int:
        if not features:
            return 0
        self.model.predict(rotation_sequences(features, self.preset))
        self.classes.predict([f.max_acceleration for f in features])
        self.areas.predict(location_area_points(features))
        return len(features)


def one_action_body() -> tuple[TrackedBody, Trajectory]:
    """A 10 s action at 50 Hz with 1 s of rest on both sides, grasp flag given."""
    rng = np.random.default_rng(0)
    t = np.arange(600) / 50.0
    s = np.clip((t - 1.0) / 10.0, 0, 1)
    prof = 10 * s**3 - 15 * s**4 + 6 * s**5
    p = np.c_[0.6 * prof, 0.1 * np.sin(np.pi * s), 0.8 + 0.1 * np.sin(np.pi * s)] + rng.normal(0, 3e-4, (600, 3))
    q = np.tile([0, 0, 0, 1.0], (600, 1))
    tr = Trajectory(t, p, q, name="cup")
    return TrackedBody("cup", tr, (t >= 1.0) & (t <= 11.0)), tr


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter logs")
    ap.add_argument("--markdown", metavar="FILE")
    args = ap.parse_args()
    from integration.blas_threads import limit_blas_threads

    limit_blas_threads(1)  # as the knowledge command line runs (integration.blas_threads)
    preset = get_preset("default")
    model = RotationClassifier.load_packaged(preset.rotation_model)
    scene = Scene(name="bench")

    duration = 120.0 if args.quick else 600.0
    single, _ = continuous_log(seed=1, n_objects=1, duration_s=duration, rate_hz=50.0)
    many, _ = continuous_log(seed=2, n_objects=20, duration_s=duration / 2, rate_hz=50.0)

    # Fit the batch-level models once (they are learned state, not per-action work).
    feats = extract_features_batch(segment_recording(single, scene, preset.segmentation), preset, scene)
    areas = LocationAreaModel(**preset.location_areas.model_params()).fit(location_area_points(feats))
    classes = AccelerationClasses(preset.acceleration.n_classes).fit([f.max_acceleration for f in feats])
    pipe = Pipeline(preset, scene, model, areas, classes)
    before = Pipeline(preset, scene, model, areas, classes, extract=per_action)

    rows, worst = [], 0.0
    faults, system = kernel_share(lambda: pipe.run(single))
    for label, rec in (("1 object", single), ("20 objects interleaved", many)):
        n = sum(len(b.trajectory) for b in rec.bodies.values())
        t_base = cpu_time(lambda rec=rec: baseline(rec))
        t_pipe = cpu_time(lambda rec=rec: pipe.run(rec))
        t_before = cpu_time(lambda rec=rec: before.run(rec))
        t_base = min(t_base, cpu_time(lambda rec=rec: baseline(rec)))
        n_actions = pipe.run(rec)
        worst = max(worst, t_pipe / t_base)
        rows.append((f"pipeline, {label} ({n} samples, {n_actions} actions)",
                     f"{n / t_pipe:,.0f} samples/s", f"{n / t_base:,.0f} samples/s",
                     f"{t_pipe / t_base:.1f}x"))
        rows.append((f"same pipeline, extraction one action at a time (before issue 7), {label}",
                     f"{n / t_before:,.0f} samples/s", "", f"{t_before / t_base:.1f}x"))

    # Where the one-object log's time goes.
    segs = pipe.segments(single)
    feats = extract_features_batch(segs, preset, scene)
    parts = (("segmentation", lambda: pipe.segments(single)),
             ("extraction, batched", lambda: extract_features_batch(segs, preset, scene)),
             ("extraction, per action", lambda: per_action(segs, preset, scene)),
             ("classification (rotation HMMs, acceleration class, Location Area)",
              lambda: pipe.classify(feats)),
             ("of which the rotation HMMs", lambda: model.predict(rotation_sequences(feats, preset))))
    t_base = cpu_time(lambda: baseline(single))
    times = [(label, cpu_time(fn)) for label, fn in parts]
    t_base = min(t_base, cpu_time(lambda: baseline(single)))
    for label, t in times:
        rows.append((f"1 object: {label}", f"{1e3 * t:.2f} ms", f"{1e3 * t_base:.3f} ms",
                     f"{t / t_base:.1f}x"))
    rows.append(("1 object: pipeline's page faults per run, system share of its CPU time "
                 "(while its ratio above was measured; now)",
                 f"{faults:,.0f} faults, {100 * system:.0f} % system; "
                 "{:,.0f} faults, {:.0f} % system".format(*kernel_share(lambda: pipe.run(single))), "", ""))

    body, tr = one_action_body()

    def one_action():
        pipe.classify(extract_features_batch(segment_by_grasp_flag(body, preset.segmentation), preset, scene))

    t_action = cpu_time(one_action)
    t_action_base = cpu_time(lambda: (np.diff(tr.t), np.diff(tr.position, axis=0),
                                      np.diff(tr.orientation, axis=0)))
    seg = Segment("cup", tr, 50, 550, "grasped")
    t_extract = cpu_time(lambda: extract_features_batch([seg], preset, scene))
    t_extract_one = cpu_time(lambda: extract_features(seg, preset, scene))
    rows.append(("one 10 s action at 50 Hz (segment + extract + classify), CPU", f"{1e3 * t_action:.3f} ms",
                 f"{1e3 * t_action_base:.4f} ms", f"{t_action / t_action_base:.0f}x"))
    rows.append(("of which extraction (batch of one)", f"{1e3 * t_extract:.3f} ms", "", ""))
    rows.append(("extraction by extract_features", f"{1e3 * t_extract_one:.3f} ms", "", ""))

    lines = ["| measurement | pipeline | baseline (numpy pass) | ratio |", "|---|---|---|---|"]
    lines += [f"| {' | '.join(r)} |" for r in rows]
    out = "\n".join(lines)
    print(out)
    print(f"goal: one action < 1 ms CPU: {'met' if t_action < 1e-3 else 'MISSED'}; "
          f"pipeline within {RATIO_GOAL:.0f}x of the numpy pass: {'met' if worst <= RATIO_GOAL else 'MISSED'}")
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(out + "\n")


if __name__ == "__main__":
    main()
