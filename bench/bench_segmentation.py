"""Segmentation CPU time per sample, before and after the rigid hold test (issue 8), in one run.

"Before" is ``knowledge/segmentation`` as of a git revision (default
:data:`BEFORE_REV`, the last commit before the rigid hold test), loaded from
git into a private package next to the current one; "after" is the working
tree's. Both segment the very same generated recordings:

* ``hands``: the continuous log with tracked hands (no grasp column), the
  default rig, and with :data:`~integration.demonstrations.rig.KITCHEN_RIG`
  at 50 Hz (tracking) and 30 Hz (vision);
* ``motion`` and ``grasped``: the same logs segmented by the objects' own
  motion and by the grasp flag (unchanged methods: their ratio shows the noise).

Per sample is per sample of every body of the recording (objects and hands).
CPU time is ``time.process_time``, best of 5 runs of each, in ``--repeat``
rounds (3 by default); the before / after rounds are interleaved so that machine noise hits both alike. The ratio is
after / before (<= 1: no slower).

Run: ``python bench/bench_segmentation.py [--rev REV] [--quick] [--repeat N] [--markdown FILE]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

from integration.demonstrations import KITCHEN_RIG, continuous_log, continuous_log_scene
from knowledge.pipeline.presets import get_preset
from knowledge.segmentation import segment_recording

#: knowledge/segmentation before the rigid hold test.
BEFORE_REV = "eaa1338"
ROOT = Path(__file__).resolve().parents[1]
_MODULES = ("params", "smoothing", "runs", "grasp_flag", "hands", "motion", "recording")


def load_before(rev: str) -> ModuleType:
    """``knowledge.segmentation`` as of ``rev``, as the package ``_segmentation_before``.

    Its modules' imports of ``knowledge.segmentation.*`` are pointed at the
    old package; everything else (records, trajectories) is the current code.
    """
    name = "_segmentation_before"
    package = ModuleType(name)
    package.__path__ = []
    sys.modules[name] = package
    for mod in _MODULES:
        source = subprocess.run(["git", "show", f"{rev}:knowledge/segmentation/{mod}.py"],
                                cwd=ROOT, check=True, capture_output=True, text=True).stdout
        source = source.replace("knowledge.segmentation.", f"{name}.")
        spec = importlib.util.spec_from_loader(f"{name}.{mod}", loader=None)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        exec(compile(source, f"{rev}:knowledge/segmentation/{mod}.py", "exec"), module.__dict__)
        setattr(package, mod, module)
    return package


def cpu_time(fn, repeat: int = 5) -> float:
    """Best CPU seconds of ``repeat`` calls of ``fn``."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def cases(quick: bool):
    """(label, method, recording, scene) of the benchmark."""
    seeds = (0,) if quick else (0, 1)
    duration = 120.0 if quick else 300.0
    for seed in seeds:
        for label, rig, sensor, rate in (("default rig", None, "tracking", 50.0),
                                         ("kitchen rig, tracking", KITCHEN_RIG, "tracking", 50.0),
                                         ("kitchen rig, vision", KITCHEN_RIG, "vision", 30.0)):
            rec, _ = continuous_log(seed, 6, duration, rate, False, True, rig=rig, sensor=sensor)
            yield f"hands, {label}", "hands", rec, continuous_log_scene(6, with_hands=True)
            if rig is None:
                yield "motion", "motion", rec, continuous_log_scene(6)
                flagged, _ = continuous_log(seed, 6, duration, rate, True, False)
                yield "grasped", "grasped", flagged, continuous_log_scene(6)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rev", default=BEFORE_REV, help="git revision of 'before'")
    parser.add_argument("--quick", action="store_true", help="fewer and shorter logs")
    parser.add_argument("--repeat", type=int, default=3,
                        help="interleaved before / after rounds per recording (best taken)")
    parser.add_argument("--markdown", help="also write the table to this file")
    args = parser.parse_args(argv)
    before = load_before(args.rev)
    params_after = get_preset("default").segmentation
    params_before = before.params.SegmentationParams()
    totals: dict[str, list[float]] = {}
    rows = []
    for label, method, rec, scene in cases(args.quick):
        n = sum(len(b.trajectory) for b in rec.bodies.values())
        def run_before(rec=rec, scene=scene):
            before.recording.segment_recording(rec, scene, params_before)

        def run_after(rec=rec, scene=scene):
            segment_recording(rec, scene, params_after)

        old = new = np.inf
        for _ in range(max(1, args.repeat)):  # interleaved
            old = min(old, cpu_time(run_before))
            new = min(new, cpu_time(run_after))
        found_old = len(before.recording.segment_recording(rec, scene, params_before))
        found_new = len(segment_recording(rec, scene, params_after))
        rows.append((label, n, 1e9 * old / n, 1e9 * new / n, new / old, found_old, found_new))
        t = totals.setdefault(method, [0.0, 0.0, 0])
        t[0] += old
        t[1] += new
        t[2] += n
    header = ("| recording | samples | before ns/sample | after ns/sample | after/before "
              "| actions before | actions after |")
    lines = [header, "|" + " --- |" * 7]
    for label, n, old, new, ratio, fo, fn in rows:
        lines.append(f"| {label} | {n} | {old:.1f} | {new:.1f} | {ratio:.2f} | {fo} | {fn} |")
    for method, (old, new, n) in totals.items():
        lines.append(f"| **all {method}** | {n} | {1e9 * old / n:.1f} | {1e9 * new / n:.1f} "
                     f"| **{new / old:.2f}** | | |")
    print(f"segmentation before ({args.rev}) and after (working tree), CPU per sample:")
    print("\n".join(lines))
    if args.markdown:
        Path(args.markdown).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
