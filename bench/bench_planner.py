"""The planner in PyBullet (issue 11, section 3): seeded trials per task, memory vs baseline.

The memory is the one ``knowledge demo`` builds (the tracking protocol, seed 0,
replayed into scene ``tracking-lab``). Tasks, each over ``--trials`` seeded trials
(start offset +-2 cm and yaw, mass uniform in the Atlas class's range, friction
0.4-0.8: :func:`integration.sim.world.draw_trial`):

* ``<object>``: each demo object moved from where the memory last saw it to its
  most probable target, with the memory's answer as it stands (after the demo's
  surprises every object is ``empty``: rotation allowed);
* ``<object> filled``: the same task with the answer's handling of the class's
  filled (spoon: loaded) Atlas state, rotation not allowed: the memory's
  answer before the protocol's tilted sequences taught it "empty" (the demo's
  story; the query API answers the current state only);
* ``cup-side push``: the cup pushed from LA1 to LA3 (the edge the protocol pushes
  it on), filled: the pushed object.

Every task runs with the memory planner and with the baseline (the same target).
Goals (objects whose rotation is not allowed): tilt <= 5 deg in >= 95 %, peak
acceleration <= 1.1 x limit in >= 95 %, pushed objects keep contact in >= 95 %,
>= 95 % end in the target area; the baseline violates at least one for the filled
cup and the pushed object; the robot's own traces (the first ``--traced`` trials of
each task), analysed by the project's pipeline (``knowledge analyze``), get the
mode and, where rotation is not allowed, "no rotation".

Run: ``python bench/bench_planner.py [--trials 50] [--jobs 2] [--traced 5]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from atlas import default_atlas  # noqa: E402
from integration.sim.from_memory import PlanSetup, run_trial, setup, with_handling  # noqa: E402
from integration.sim.measurement import write_trace  # noqa: E402

logger = logging.getLogger("bench_planner")

OBJECTS = ("cup-handle", "cup-side", "milk", "spoon", "vase")
FILLED = {"cup": "filled", "milk_carton": "filled", "vase": "filled", "spoon": "loaded"}


def build_memory(folder: Path) -> str:
    """The demo's memory (tracking protocol seed 0 replayed) in a SQLite file; its URL."""
    from integration.cli.analysis_commands import write_protocol_recordings
    from integration.experiment import PROTOCOLS, protocol_scene
    from integration.replay import replay
    from knowledge.pipeline.presets import get_preset
    from knowledge.rotation.classifier import RotationClassifier
    from working_memory.store import WorkingMemory

    protocol = PROTOCOLS["tracking"](0)
    paths = [str(p) for p in write_protocol_recordings(protocol, folder)]
    url = f"sqlite:///{folder / 'demo.db'}"
    with WorkingMemory(url) as memory:
        replay(paths, protocol_scene(protocol), get_preset("default"),
               RotationClassifier.load_packaged("default"), memory)
    return url


def tasks(url: str) -> list[tuple[str, PlanSetup, str | None]]:
    """``(label, setup, to_area)`` of every task."""
    from working_memory.store import WorkingMemory

    atlas = default_atlas()
    out = []
    with WorkingMemory(url, create=False) as memory:
        for obj in OBJECTS:
            ps = setup(memory, "tracking-lab", obj)
            out.append((obj, ps, None))
            cls = ps.scene.objects[obj].class_name
            st = atlas[cls].state(FILLED[cls])
            out.append((f"{obj} {st.name}", PlanSetup(ps.scene, ps.start, with_handling(
                ps.answer, max_acceleration=st.max_acceleration, allow_rotation=False), ps.radii),
                None))
        push = setup(memory, "tracking-lab", "cup-side", to_area="LA3")
        la1 = memory.functionality_map("tracking-lab").nodes["LA1"]["center"]
        st = atlas["cup"].state("filled")
        answer = with_handling(push.answer, mode="push", max_acceleration=st.max_acceleration,
                               allow_rotation=False, from_area="LA1")
        out.append(("cup-side push", PlanSetup(push.scene, np.asarray(la1, float), answer,
                                               push.radii), "LA3"))
    return out


def _analyse(trace: Path, scene_yaml: Path) -> dict | None:
    from integration.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        main(["analyze", str(trace), "--scene", str(scene_yaml), "--json"])
    for line in buf.getvalue().splitlines():
        d = json.loads(line)
        if "t_start" in d and "mode" in d:
            return d
    return None


def _trial(job: tuple) -> dict:
    label, ps, to_area, seed, baseline, trace_dir, scene_yaml = job
    res = run_trial(ps, seed=seed, baseline=baseline, to_area=to_area)
    row = {"task": label, "seed": seed, "planner": "baseline" if baseline else "memory",
           **res.to_json_dict("tracking-lab")}
    if trace_dir is not None:
        path = Path(trace_dir) / f"{label.replace(' ', '_')}-{seed}-{row['planner']}.csv"
        write_trace(path, res.record, ps.answer.object, ps.answer.grasp)
        a = _analyse(path, Path(scene_yaml))
        row["analysed"] = None if a is None else {"mode": a["mode"], "rotation": a["rotation"]}
    return row


def _scene_yaml(ps: PlanSetup, path: Path) -> None:
    import yaml

    sc = ps.scene
    data = {"scene": sc.name,
            "surfaces": [{"name": s.name, "center": s.center.tolist(), "normal": s.normal.tolist(),
                          "size": s.size.tolist()} for s in sc.surfaces],
            "objects": {n: {"class": o.class_name, "grasp": o.grasp} for n, o in sc.objects.items()}}
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def _share(rows: list[dict], key) -> float:
    return 100.0 * float(np.mean([bool(key(r)) for r in rows])) if rows else float("nan")


def report(rows: list[dict]) -> None:
    """Print each task's figures and the goals."""
    labels = list(dict.fromkeys(r["task"] for r in rows))
    print(f"{'task':<20} {'planner':<8} {'mode':<5} {'limit':>6} {'rot':>4} {'peak p95':>8} "
          f"{'<=1.1x':>7} {'tilt p95':>8} {'<=5deg':>7} {'contact':>7} {'in tgt':>7} "
          f"{'dropped':>7} {'success':>7}")
    for label in labels:
        for planner in ("memory", "baseline"):
            rs = [r for r in rows if r["task"] == label and r["planner"] == planner]
            if not rs:
                continue
            peaks = [r["peak_acceleration"] for r in rs]
            tilts = [r["max_tilt_deg"] for r in rs]
            print(f"{label:<20} {planner:<8} {rs[0]['mode']:<5} "
                  f"{rs[0]['max_acceleration_limit']:>6.2f} "
                  f"{'yes' if rs[0]['allow_rotation'] else 'no':>4} "
                  f"{np.percentile(peaks, 95):>8.2f} "
                  f"{_share(rs, lambda r: r['peak_acceleration'] <= 1.1 * r['max_acceleration_limit']):>6.0f}% "
                  f"{np.percentile(tilts, 95):>8.1f} {_share(rs, lambda r: r['max_tilt_deg'] <= 5):>6.0f}% "
                  f"{_share(rs, lambda r: not r['contact_lost']) if rs[0]['mode'] == 'push' else float('nan'):>6.0f}% "
                  f"{_share(rs, lambda r: r['in_target']):>6.0f}% {_share(rs, lambda r: r['dropped']):>6.0f}% "
                  f"{_share(rs, lambda r: r['success']):>6.0f}%  (n={len(rs)})")
    print("\nGoals (memory planner, tasks whose rotation is not allowed):")
    fixed = [r for r in rows if r["planner"] == "memory" and not r["allow_rotation"]]
    pushed = [r for r in fixed if r["mode"] == "push"]
    goals = [
        ("max tilt <= 5 deg in >= 95 %", _share(fixed, lambda r: r["max_tilt_deg"] <= 5.0)),
        ("peak acceleration <= 1.1 x limit in >= 95 %",
         _share(fixed, lambda r: r["peak_acceleration"] <= 1.1 * r["max_acceleration_limit"])),
        ("pushed objects keep contact in >= 95 %", _share(pushed, lambda r: not r["contact_lost"])),
        (">= 95 % end inside the target area", _share(fixed, lambda r: r["in_target"])),
    ]
    for (text, share), n in zip(goals, (len(fixed), len(fixed), len(pushed), len(fixed))):
        print(f"  {text}: {share:.1f} % ({'met' if share >= 95 else 'NOT met'}; n={n})")
    for label in ("cup-handle filled", "cup-side filled", "cup-side push"):
        rs = [r for r in rows if r["task"] == label and r["planner"] == "baseline"]
        if not rs:
            continue
        wanted = "push" if "push" in label else "lift"
        viol = _share(rs, lambda r, wanted=wanted: r["max_tilt_deg"] > 5 or not r["in_target"]
                      or r["peak_acceleration"] > 1.1 * r["max_acceleration_limit"]
                      or r["mode"] != wanted)
        print(f"  baseline violates a goal for {label}: in {viol:.0f} % of trials "
              f"(tilt > 5 deg {_share(rs, lambda r: r['max_tilt_deg'] > 5):.0f} %, peak > 1.1x "
              f"{_share(rs, lambda r: r['peak_acceleration'] > 1.1 * r['max_acceleration_limit']):.0f} %"
              f"{', lifts what should be pushed: no contact kept with the support' if 'push' in label else ''})")
    traced = [r for r in rows if r.get("analysed") and r["planner"] == "memory"]
    if traced:
        mode_ok = _share(traced, lambda r: r["analysed"]["mode"] == r["mode"])
        fixed_tr = [r for r in traced if not r["allow_rotation"]]
        rot_ok = _share(fixed_tr, lambda r: r["analysed"]["rotation"] is False)
        print(f"  robot's traces analysed by the pipeline: mode as asked {mode_ok:.0f} % "
              f"(n={len(traced)}); no rotation where not allowed {rot_ok:.0f} % (n={len(fixed_tr)})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--traced", type=int, default=5, help="trials per task whose trace is analysed")
    ap.add_argument("--json", metavar="FILE", help="also write every trial as a JSON line")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        url = build_memory(folder)
        ts = tasks(url)
        scene_yaml = folder / "tracking-lab.yaml"
        _scene_yaml(ts[0][1], scene_yaml)
        jobs = [(label, ps, to, seed, baseline,
                 str(folder) if seed < args.traced and not baseline else None, str(scene_yaml))
                for label, ps, to in ts for seed in range(args.trials) for baseline in (False, True)]
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            rows = list(pool.map(_trial, jobs, chunksize=4))
    if args.json:
        with open(args.json, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    print(f"{len(rows)} runs ({args.trials} trials x {len(ts)} tasks x 2 planners) in "
          f"{time.perf_counter() - started:.0f} s\n")
    report(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
