"""Reading a CSV observation log: our reader against ``pandas.read_csv`` of the same file (issue 7).

Generates (seeded) a log of about ``--rows`` rows (default 700 000) with
:func:`integration.demonstrations.continuous_log` (12 objects interleaved at
50 Hz, with the ``grasped`` column) written by
:func:`integration.readers.csv_log.write_csv_log` (every float in full ``repr``
precision), then measures in the same run, interleaved so that both see the same
machine noise, best of ``--repeat``:

* ``pandas.read_csv(path)``, all defaults: the baseline;
* :func:`integration.readers.read_recording` of the same file, and the ratio
  (goal: at most 2x);
* the same two for variants of the log, each a copy with some rows changed
  (there the baseline is ``pandas.read_csv(path, on_bad_lines="skip")``, as a
  long row would stop the defaults): ``bad-values`` (11 rows with an empty,
  ``nan`` or infinite value, a zero quaternion or a missing field; the reader's
  fast path, then a look at those rows), ``non-numeric`` (one ``abc`` in the
  middle; the general path), ``comment+long-row`` (one comment line and one row
  with an extra field in the middle; the general path) and ``grasp-column`` (a
  last ``grasp`` column, empty in 9 rows of 10; the fast path, whose check for
  short rows then counts the file's commas);
* with ``--old-reader FILE``, a module defining ``read_csv_log`` (for instance
  the row-loop reader this issue replaced:
  ``git show 7cfef9f:integration/readers/csv_log.py > /tmp/old_csv_log.py``),
  its time on the clean log (best of ``--old-repeat``).

Times are CPU seconds (``time.process_time``; both readers are single-threaded)
and wall seconds (``time.perf_counter``); ratios are taken on CPU time, which
the other processes of a busy machine disturb less.

Run: ``python bench/bench_csv.py [--rows N] [--repeat K] [--old-reader FILE]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from integration.demonstrations import continuous_log
from integration.readers import read_recording
from integration.readers.csv_log import write_csv_log

logger = logging.getLogger("bench_csv")

N_OBJECTS = 12
RATE_HZ = 50.0


@dataclass(frozen=True)
class Timing:
    """Best CPU and wall seconds of one callable."""

    cpu: float
    wall: float


def measure(calls: dict[str, Callable[[], object]], repeat: int) -> dict[str, Timing]:
    """Best-of-``repeat`` CPU and wall time of each call, the calls interleaved per round."""
    best = {name: [float("inf"), float("inf")] for name in calls}
    for _ in range(repeat):
        for name, call in calls.items():
            c0, w0 = time.process_time(), time.perf_counter()
            call()
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            best[name][0] = min(best[name][0], cpu)
            best[name][1] = min(best[name][1], wall)
    return {name: Timing(cpu, wall) for name, (cpu, wall) in best.items()}


def make_log(path: Path, rows: int, seed: int) -> int:
    """Write the generated log to ``path``; returns its number of data rows."""
    duration = rows / (N_OBJECTS * RATE_HZ)
    recording, _ = continuous_log(seed=seed, n_objects=N_OBJECTS, duration_s=duration,
                                  rate_hz=RATE_HZ)
    write_csv_log(path, recording)
    return sum(len(body.trajectory) for body in recording.bodies.values())


def _with_changes(source: Path, target: Path, changes: dict[int, Callable[[str], str]]) -> None:
    """Copy ``source`` to ``target`` with data line ``i`` (0-based; -1 the header) changed."""
    lines = source.read_text(encoding="utf-8").split("\n")
    for i, change in changes.items():
        lines[i + 1] = change(lines[i + 1])
    target.write_text("\n".join(lines), encoding="utf-8")


def _set_field(index: int, value: str) -> Callable[[str], str]:
    def change(line: str) -> str:
        fields = line.split(",")
        fields[index] = value
        return ",".join(fields)
    return change


def make_variants(clean: Path, rows: int) -> dict[str, Path]:
    """The log variants described in the module docstring, beside ``clean``."""
    step = rows // 11
    bad_values = {step * (k + 1): _set_field(2 + k % 7, ["", "nan", "-inf", "0"][k % 4])
                  for k in range(10)}
    bad_values[step * 5] = lambda line: ",".join(line.split(",")[:5] + ["0", "0", "0", "0"]
                                                 + line.split(",")[9:])
    bad_values[step * 6] = lambda line: ",".join(line.split(",")[:8])
    variants = {
        "bad-values": bad_values,
        "non-numeric": {rows // 2: _set_field(3, "abc")},
        "comment+long-row": {rows // 3: lambda line: "# a comment in the middle\n" + line,
                             rows // 2: lambda line: line + ",extra"},
        "grasp-column": {-1: lambda line: line + ",grasp",
                         **{i: (lambda line, i=i: line + (",handle" if i % 10 == 0 else ","))
                            for i in range(rows)}},
    }
    paths = {}
    for name, changes in variants.items():
        paths[name] = clean.with_name(f"{name}.csv")
        _with_changes(clean, paths[name], changes)
    return paths


def load_reader(path: str) -> Callable[[Path], object]:
    """``read_csv_log`` of the module file at ``path``."""
    spec = importlib.util.spec_from_file_location("old_csv_reader", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"{path}: not a Python module")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.read_csv_log


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=700_000, help="rows of the generated log")
    ap.add_argument("--repeat", type=int, default=7, help="repeats; the best is reported")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--old-reader", metavar="FILE",
                    help="a module file with read_csv_log to time on the clean log too")
    ap.add_argument("--old-repeat", type=int, default=3)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("integration").setLevel(logging.ERROR)  # the variants' warnings

    with tempfile.TemporaryDirectory(prefix="bench_csv_") as tmp:
        clean = Path(tmp) / "log.csv"
        n = make_log(clean, args.rows, args.seed)
        size = clean.stat().st_size
        logger.info("generated %s: %d rows, %.1f MB", clean, n, size / 1e6)
        files = {"clean": clean, **make_variants(clean, n)}
        table = []
        for label, path in files.items():
            # the long row would stop pandas' defaults: skip it there (the clean log: defaults)
            options = {} if label == "clean" else {"on_bad_lines": "skip"}
            got = measure({"pandas": lambda p=path, o=options: pd.read_csv(p, **o),
                           "ours": lambda p=path: read_recording(p)}, args.repeat)
            table.append((label, got["pandas"], got["ours"]))
            logger.info("%s: pandas %.3f s, ours %.3f s CPU", label, got["pandas"].cpu,
                        got["ours"].cpu)
        old = None
        if args.old_reader:
            reader = load_reader(args.old_reader)
            old = measure({"old": lambda: reader(clean)}, args.old_repeat)["old"]

    print(f"\nCSV log: {n} rows, {size / 1e6:.1f} MB, {N_OBJECTS} objects, with 'grasped'; "
          f"best of {args.repeat} (CPU s / wall s)\n")
    print("| log | pandas.read_csv | read_recording | ratio (CPU) | ratio (wall) |")
    print("|---|---|---|---|---|")
    for label, base, ours in table:
        print(f"| {label} | {base.cpu:.3f} / {base.wall:.3f} | {ours.cpu:.3f} / {ours.wall:.3f} "
              f"| {ours.cpu / base.cpu:.2f}x | {ours.wall / base.wall:.2f}x |")
    if old is not None:
        base = table[0][1]
        print(f"| clean, old reader ({args.old_reader}, best of {args.old_repeat}) | | "
              f"{old.cpu:.3f} / {old.wall:.3f} | {old.cpu / base.cpu:.2f}x | "
              f"{old.wall / base.wall:.2f}x |")
    ratio = table[0][2].cpu / table[0][1].cpu
    print(f"\ngoal: clean log read within 2x of pandas.read_csv: "
          f"{'met' if ratio <= 2.0 else 'MISSED'} ({ratio:.2f}x)")


if __name__ == "__main__":
    main()
