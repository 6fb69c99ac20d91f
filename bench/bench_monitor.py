"""The live monitor: how soon an action is printed after its release, and what it costs.

Goal: each action printed within 1 s of stream time after its release (the
rest window needed to see a release included).

For a generated continuous log (``continuous_log``: 3 objects, one person,
50 Hz tracker, seeded) segmented three ways -- the ``grasped`` column, tracked
hands, the objects' own motion -- the log's lines are fed to a
:class:`~integration.monitor.Monitor` one by one, as a live bridge writes them,
into a fresh SQLite Working Memory. Printed:

1. per method, the latency of each action in stream seconds: the newest sample
   time read when it was known complete (later samples can no longer change
   it) and when its line was printed (learned: by then no other object can
   still produce an action that starts earlier -- replay's learning order, so an
   action waits for an earlier-starting one of another object still in
   progress), minus its ``t_end`` (release); median, 90th percentile, maximum
   and the share within 1 s, beside the method's release horizon
   (:func:`~integration.monitor.release_horizon`, the least a monitor can wait
   to know later samples cannot change the action; for motion the shorter wait
   of an object seen still is given too);
2. the processing cost: wall-clock seconds per stream second (real time is
   1.0), and as a ratio against a baseline measured in the same run on the same
   lines: only reading them (the monitor's own :class:`StreamReader`, which
   splits and checks every row as the CSV reader does), batch by batch; with
   the share of the monitor's time spent in the Working Memory's transactions
   and the slowest batch (one segmentation round) beside the batch's stream
   duration.

Run: ``python bench/bench_monitor.py [--seconds 120] [--seed 4]``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from atlas import default_atlas  # noqa: E402
from integration.demonstrations import continuous_log, continuous_log_scene  # noqa: E402
from integration.monitor import (  # noqa: E402
    Monitor,
    MonitorParams,
    StreamReader,
    _early_motion_horizon,
    release_horizon,
)
from integration.readers.csv_log import write_csv_log  # noqa: E402
from knowledge.pipeline.presets import get_preset  # noqa: E402
from knowledge.rotation.classifier import RotationClassifier  # noqa: E402
from working_memory.store import WorkingMemory  # noqa: E402

METHODS = ("grasped", "hands", "motion")


def _lines(seed: int, seconds: float, method: str, folder: Path):
    rec, _ = continuous_log(seed, 3, seconds, with_grasp_flag=method == "grasped",
                            with_hands=method == "hands")
    path = folder / f"{method}.csv"
    write_csv_log(path, rec)
    return path.read_bytes().splitlines(keepends=True), continuous_log_scene(3, method == "hands")


def _baseline(lines: list[bytes], round_s: float) -> float:
    """Seconds to read the lines as the monitor does, parsed a round of stream time at a time."""
    reader = StreamReader("bench")
    start = time.perf_counter()
    last = -np.inf
    for line in lines:
        reader.feed(line)
        t = reader.peek_time()
        if t is not None and t - last >= round_s:
            reader.rows()
            last = t
    reader.rows(final=True)
    return time.perf_counter() - start


def _monitor(lines: list[bytes], scene, folder: Path, model) -> dict:
    preset = get_preset("default")
    latencies: list[float] = []
    db_s = [0.0]
    rounds: list[tuple[float, float]] = []
    with WorkingMemory(f"sqlite:///{folder / 'bench.db'}", atlas=default_atlas()) as memory:
        learn = memory.learn

        def timed_learn(*a, **k):
            t0 = time.perf_counter()
            try:
                return learn(*a, **k)
            finally:
                db_s[0] += time.perf_counter() - t0

        memory.learn = timed_learn
        mon = Monitor(scene, preset, model, memory, source="bench")
        mon.on_learned = lambda a: latencies.append(mon.stream_time - a.record.t_end)
        complete: list[float] = []
        measure = mon._measure

        def timed_measure(segments):
            complete.extend(mon.stream_time - s.t_end for s in segments)
            measure(segments)

        mon._measure = timed_measure
        step = mon.step

        def timed_step():
            t0, s0 = time.perf_counter(), mon.stream_time
            step()
            rounds.append((time.perf_counter() - t0, mon.stream_time - s0))

        mon.step = timed_step
        start = time.perf_counter()
        for line in lines:
            mon.feed(line)
        n_live, n_complete = len(latencies), len(complete)
        mon.finish()
        wall = time.perf_counter() - start
    return {"latencies": latencies[:n_live], "complete": complete[:n_complete], "at_end": len(latencies) - n_live, "wall": wall,
            "db": db_s[0], "rounds": rounds}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=120.0, help="length of each log, s")
    ap.add_argument("--seed", type=int, default=4)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    preset = get_preset("default")
    model = RotationClassifier.load_packaged("default")
    round_s = MonitorParams().round_s
    print(f"continuous log, 3 objects, 50 Hz, {args.seconds:g} s, seed {args.seed}; "
          f"lines fed one by one; segmentation every {round_s:g} s of stream time\n")
    print(f"{'':8} {'':>7} {'':>8} {'complete after [s]':>19}  {'printed after [s]':>26}")
    print(f"{'method':8} {'actions':>7} {'horizon':>8} {'median':>7} {'max':>6} {'<=1 s':>5}  "
          f"{'median':>7} {'p90':>6} {'max':>6} {'<=1 s':>5} {'x real time':>11} {'x parse':>8} "
          f"{'parse x rt':>10} {'db share':>8} {'worst round':>18}")
    for method in METHODS:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            lines, scene = _lines(args.seed, args.seconds, method, folder)
            base = min(_baseline(lines, round_s) for _ in range(3))
            run = _monitor(lines, scene, folder, model)
        lat = np.array(run["latencies"])
        horizon = f"{release_horizon(method, preset):.2f}"
        if method == "motion":
            horizon = f"{_early_motion_horizon(preset):.1f}-{release_horizon(method, preset):.1f}"
        worst = max(run["rounds"], key=lambda r: r[0])
        done = np.array(run["complete"])
        print(f"{method:8} {len(lat):>7} {horizon:>8} {np.median(done):>7.2f} {done.max():>6.2f} "
              f"{np.mean(done <= 1.0):>5.0%}  {np.median(lat):>7.2f} "
              f"{np.percentile(lat, 90):>6.2f} {lat.max():>6.2f} {np.mean(lat <= 1.0):>5.0%} "
              f"{run['wall'] / args.seconds:>11.3f} {run['wall'] / base:>8.1f} "
              f"{base / args.seconds:>10.4f} "
              f"{run['db'] / run['wall']:>8.0%} {worst[0] * 1e3:>7.1f} ms/{worst[1]:.2f} s")
        if run["at_end"]:
            print(f"         ({run['at_end']} more learned at the end of the stream)")
    print("\nlatency: stream seconds from an action's release (t_end) to the newest sample read when "
          "it was known complete (later samples cannot change it) and when it was printed (learned: "
          "also no other object can still produce an action that starts earlier, replay's learning "
          "order); horizon: the least wait that rules out later changes.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
