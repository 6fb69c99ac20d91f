"""``knowledge analyze`` of a large log beside ``python -c "import pandas; pandas.read_csv(LOG)"`` (issue 7).

Generates (seeded) an observation log of about 700 000 rows and about 400
actions with :func:`integration.demonstrations.continuous_log` (objects
interleaved at 50 Hz, with the ``grasped`` column), writes it with
:func:`integration.readers.csv_log.write_csv_log`, then measures in the same run,
the two commands taking turns so that both see the same machine, best of
``--repeat`` (wall time of a fresh process each):

* ``python -c "import pandas; pandas.read_csv(LOG)"``: the baseline (start-up,
  import and a C parse of the file);
* ``knowledge analyze LOG --scene SCENE --json > /dev/null``: read, segment,
  measure, classify and learn every action;
* their ratio (goal: at most 3x).

Run: ``python bench/bench_analyze.py [--objects N] [--duration S] [--repeat K]``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from integration.demonstrations import continuous_log, continuous_log_scene
from integration.readers.csv_log import write_csv_log
from integration.scene_file import scene_to_dict


def _wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # One person handles one object at a time: actions grow with the duration (~0.18 a
    # second), rows with objects x duration (50 Hz each). 6 objects, 2330 s: ~700k rows, ~420 actions.
    ap.add_argument("--objects", type=int, default=6)
    ap.add_argument("--duration", type=float, default=2330.0, help="seconds of log")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    knowledge = shutil.which("knowledge") or str(Path(sys.executable).with_name("knowledge"))
    with tempfile.TemporaryDirectory(prefix="bench-analyze-") as tmp:
        log = Path(tmp) / "log.csv"
        scene_file = Path(tmp) / "scene.yaml"
        rec, truth = continuous_log(args.seed, args.objects, args.duration, with_grasp_flag=True)
        write_csv_log(log, rec)
        scene_file.write_text(yaml.safe_dump(scene_to_dict(continuous_log_scene(args.objects)),
                                             sort_keys=False))
        with log.open() as f:
            rows = sum(1 for _ in f) - 1
        baseline = [sys.executable, "-c", f"import pandas; pandas.read_csv({str(log)!r})"]
        ours = [knowledge, "analyze", str(log), "--scene", str(scene_file), "--json"]
        out = subprocess.run(ours, check=True, capture_output=True, text=True).stdout
        n_actions = len(out.splitlines())
        best_base = best_ours = float("inf")
        for _ in range(args.repeat):
            best_base = min(best_base, _wall(baseline))
            best_ours = min(best_ours, _wall(ours))
    print(f"knowledge analyze of a {rows:,}-row log ({n_actions} actions found, "
          f"{len(truth)} generated), wall time, best of {args.repeat}:")
    print(f"  python -c 'import pandas; pandas.read_csv(LOG)': {best_base:.3f} s")
    print(f"  knowledge analyze LOG --scene SCENE --json:    {best_ours:.3f} s")
    ratio = best_ours / best_base
    print(f"  ratio: {ratio:.2f}x (goal <= 3x: {'met' if ratio <= 3 else 'not met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
