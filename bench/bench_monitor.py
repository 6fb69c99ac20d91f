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
   still produce a not yet complete action that ends earlier -- the learning
   order, by release), measured from two moments:

   * its ``t_end``, the release as the segmentation reports it: for hands
     trimmed to ``max_idle_hold_s`` after the object's last motion, so often
     before the hand lets go;
   * the let-go: the generator's release of the object (the end of the last
     true action of the object, :class:`GroundTruthAction` ``t_end``, that
     overlaps the learned action: its last grip's end for hands, the flag's
     end for ``grasped``); an action no true action overlaps (a held-in-place
     episode taken for one) has none and is left out of those columns.

   Median, 90th percentile, maximum and the share within 1 s of each, beside
   the method's release horizon (:func:`~integration.monitor.release_horizon`,
   the wait after which the monitor takes an action as complete; for hands
   the lesser of the waits after ``t_end`` of its two rules, an object put
   down (``put_down_rest_s`` less ``max_idle_hold_s`` plus
   :func:`~integration.monitor._put_down_wait`) and the proof from the hands'
   data (:func:`~integration.monitor._early_hands_horizon`), and for motion
   the shorter wait of an object seen still are given too);
   how many actions waited for the learning order (printed more than a round
   after they were complete) and the longest such wait; and the number of
   actions that differ from what ``replay`` learns (learned as complete and
   then extended: ``diverged``);
2. the processing cost: wall-clock seconds per stream second (real time is
   1.0), and as a ratio against a baseline measured in the same run on the same
   lines: only reading them (the monitor's own :class:`StreamReader`, which
   splits and checks every row as the CSV reader does), batch by batch; with
   the share of the monitor's time spent in the Working Memory's transactions
   and the slowest batch (one segmentation round) beside the batch's stream
   duration.

Run: ``python bench/bench_monitor.py [--seconds 120] [--seed 4] [--method hands] [--rig kitchen]``.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from atlas import default_atlas  # noqa: E402
from integration.demonstrations import continuous_log, continuous_log_scene  # noqa: E402
from integration.demonstrations.continuous import GroundTruthAction  # noqa: E402
from integration.demonstrations.rig import KITCHEN_RIG, RigProperties  # noqa: E402
from integration.monitor import (  # noqa: E402
    Monitor,
    MonitorParams,
    StreamReader,
    _early_hands_horizon,
    _early_motion_horizon,
    _put_down_wait,
    release_horizon,
)
from integration.readers.csv_log import write_csv_log  # noqa: E402
from knowledge.pipeline.presets import get_preset  # noqa: E402
from knowledge.rotation.classifier import RotationClassifier  # noqa: E402
from working_memory.store import WorkingMemory  # noqa: E402

#: The rows: (label, segmentation method, monitor parameters).
RUNS = (("grasped", "grasped", MonitorParams()), ("hands", "hands", MonitorParams()),
        ("motion", "motion", MonitorParams()))


def _lines(seed: int, seconds: float, method: str, folder: Path, rig: RigProperties | None = None):
    """The log's lines, its scene and its true actions (``rig``: a real rig's log, e.g. the kitchen's)."""
    rec, truth = continuous_log(seed, 3, seconds, with_grasp_flag=method == "grasped",
                                with_hands=method == "hands", rig=rig)
    path = folder / f"{method}.csv"
    write_csv_log(path, rec)
    return (path.read_bytes().splitlines(keepends=True), continuous_log_scene(3, method == "hands"),
            truth)


def _let_go(truth: list[GroundTruthAction], obj: str, t_start: float, t_end: float) -> float:
    """When the hand let go of ``obj`` at the end of the learned action ``t_start .. t_end``, seconds.

    The latest true release among the true actions of the object that
    overlap the learned one (several when the segmentation joined them);
    NaN when none does.
    """
    ends = [a.t_end for a in truth if a.object == obj and a.t_start < t_end and a.t_end > t_start]
    return max(ends, default=math.nan)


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


def _monitor(lines: list[bytes], scene, folder: Path, model, truth: list[GroundTruthAction],
             params: MonitorParams | None = None) -> dict:
    """Feed the lines one by one; per action learned while the stream went on: its latencies, s.

    ``latencies`` / ``complete``: printed / known complete after ``t_end``;
    ``let_go``: the let-go (:func:`_let_go`) minus ``t_end``, seconds.
    """
    preset = get_preset("default")
    latencies: list[float] = []
    complete: list[float] = []  # per action learned, paired with latencies
    let_go: list[float] = []
    known: dict[tuple[str, float], float] = {}  # (object, t_end) -> stream time when complete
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
        mon = Monitor(scene, preset, model, memory, source="bench", params=params)

        def printed(a):
            r = a.record
            latencies.append(mon.stream_time - r.t_end)
            complete.append(known[(r.object, round(r.t_end, 6))] - r.t_end)
            let_go.append(_let_go(truth, r.object, r.t_start, r.t_end) - r.t_end)

        mon.on_learned = printed
        measure = mon._measure

        def timed_measure(segments):
            known.update({(s.object, round(s.t_end, 6)): mon.stream_time for s in segments})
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
        n_live = len(latencies)
        summary = mon.finish()
        wall = time.perf_counter() - start
    return {"latencies": latencies[:n_live], "complete": complete[:n_live],
            "let_go": let_go[:n_live],
            "at_end": len(latencies) - n_live, "wall": wall, "db": db_s[0], "rounds": rounds,
            "out_of_order": summary.out_of_order, "diverged": summary.diverged}


def _spread(values: np.ndarray) -> str:
    """Median, 90th percentile, maximum and the share within 1 s, as table cells.

    Within 1 s: at most 1 s to the microsecond (a latency of exactly the
    1.0 s horizon on a clock of exact multiples of the frame period is
    1 s give or take the last bit of a sum).
    """
    return (f"{np.median(values):>7.2f} {np.percentile(values, 90):>6.2f} {values.max():>6.2f} "
            f"{np.mean(np.round(values, 6) <= 1.0):>5.0%}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=120.0, help="length of each log, s")
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--method", choices=[label for label, _, _ in RUNS], action="append",
                    help="only this method (repeatable; default: all)")
    ap.add_argument("--rig", choices=["none", "kitchen"], default="none",
                    help="the log's rig: none (the generator's defaults) or the kitchen's marker rig "
                         "(hand markers 12-30 cm off, hand-overs, tool rests, dropouts, ...)")
    args = ap.parse_args(argv)
    rig = KITCHEN_RIG if args.rig == "kitchen" else None
    logging.basicConfig(level=logging.ERROR)
    preset = get_preset("default")
    model = RotationClassifier.load_packaged("default")
    round_s = MonitorParams().round_s
    print(f"continuous log{' (kitchen rig)' if rig else ''}, 3 objects, 50 Hz, {args.seconds:g} s, "
          f"seed {args.seed}; "
          f"lines fed one by one; segmentation every {round_s:g} s of stream time\n")
    group = f"{'median':>7} {'p90':>6} {'max':>6} {'<=1 s':>5}"
    print(f"{'':8} {'':>7} {'':>8} {'from t_end: complete':>26}  {'printed':>26}  "
          f"{'from the let-go: complete':>26}  {'printed':>26}  {'order wait':>12}")
    print(f"{'method':8} {'actions':>7} {'horizon':>8} {group}  {group}  {group}  {group}  "
          f"{'n':>3} {'max':>8} {'let-go':>6} "
          f"{'x real time':>11} {'x parse':>8} {'parse x rt':>10} {'db share':>8} "
          f"{'worst round':>18}")
    for label, method, params in RUNS:
        if args.method and label not in args.method:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            lines, scene, truth = _lines(args.seed, args.seconds, method, folder, rig)
            base = min(_baseline(lines, round_s) for _ in range(3))
            run = _monitor(lines, scene, folder, model, truth, params)
        lat = np.array(run["latencies"])
        horizon = f"{release_horizon(method, preset):.2f}"
        if method == "hands":  # put down, else proved: no upper wait
            put_down = (preset.segmentation.put_down_rest_s - preset.segmentation.max_idle_hold_s
                        + _put_down_wait(preset))
            horizon = f"{min(put_down, _early_hands_horizon(preset)):.2f}-"
        if method == "motion":
            horizon = f"{_early_motion_horizon(preset):.1f}-{release_horizon(method, preset):.1f}"
        worst = max(run["rounds"], key=lambda r: r[0])
        done = np.array(run["complete"])
        waited = lat - done
        slow = waited > round_s + 1e-9
        gone = np.array(run["let_go"])
        known = np.isfinite(gone)
        print(f"{label:8} {len(lat):>7} {horizon:>8} {_spread(done)}  {_spread(lat)}  "
              f"{_spread(done[known] - gone[known])}  {_spread(lat[known] - gone[known])}  "
              f"{int(slow.sum()):>3} {waited.max():>6.2f} s {int((~known).sum()):>6} "
              f"{run['wall'] / args.seconds:>11.3f} {run['wall'] / base:>8.1f} "
              f"{base / args.seconds:>10.4f} "
              f"{run['db'] / run['wall']:>8.0%} {worst[0] * 1e3:>7.1f} ms/{worst[1]:.2f} s")
        if run["at_end"]:
            print(f"         ({run['at_end']} more learned at the end of the stream)")
        if run["out_of_order"] or run["diverged"]:
            print(f"         (out of the learning order: {run['out_of_order']}; "
                  f"extended after learned: {run['diverged']})")
        if known.any():
            print(f"         (let-go minus t_end: median {np.median(gone[known]):.2f} s, "
                  f"max {gone[known].max():.2f} s, min {gone[known].min():.2f} s)")
    print("\nlatency: stream seconds from an action's release (t_end; or from the let-go, the "
          "generator's release of the object, the end of the last true action overlapping it; "
          "'let-go': actions with none, left out there) to the newest sample read when "
          "it was known complete (later samples cannot change it) and when it was printed (learned: "
          "also no other object can still produce a not yet complete action that ends earlier, the "
          "learning order by release); horizon: the least wait that rules out later changes; order "
          f"wait: actions printed more than a round ({round_s:g} s) after they were complete, and "
          "the longest wait from complete to printed.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
