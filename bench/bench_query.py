"""Speed of the planner's query API (issue 11, section 1).

Goals: a warm query (the scene already held in the process) at most as slow as
one ``copy.deepcopy`` of its own answer as a dict (about 13 µs here); the first
query after opening a memory that holds 1,000 scenes at most 5 ms.

The memory: the tracking protocol (seed 0) replayed into its scene as
``knowledge demo`` does, with one more object of the scene file never handled
(``cup-new``: answered from class knowledge), then copied under other names
into ``--scenes - 1`` more scenes by SQL inserts of the scene's rows (scene,
surfaces, objects, Location Areas, map edges, recordings, actions without
their trajectories): the query reads only a scene's own rows, so copies are as
good as learned scenes here and take seconds instead of minutes. Timed, in the
same run:

* **warm** -- ``memory.query(scene, object, from_area=...)``, median over
  ``--repeat`` calls, beside ``copy.deepcopy(answer.to_json_dict())`` (the
  goal's yardstick); also warm with ``from_position`` and with ``to_area``;
* **first** -- one query of a scene not yet queried, right after opening the
  memory (``WorkingMemory(url)``; the query module imported beforehand, as a
  planner that has queried once in its life has it), median over ``--first``
  scenes; beside it, in the same run, opening the memory and one trivial
  ``SELECT`` of a scene's revision; also the first ``to_area`` query (it reads
  the scene's action peaks) and the first query of the never-handled object
  (its class knowledge pooled over the other scenes: the baseline, every
  container of the class read and decoded); beside it, in the same memory, the
  never-handled object of a second scene, its scene already read: the class's
  records are held by the memory (checked with one aggregate ``SELECT``), only
  pooled again.

Figures are printed as medians and ratios. Run: ``python bench/bench_query.py
[--scenes 1000] [--repeat 20000] [--first 30] [--db URL] [--json]`` (default:
a temporary SQLite file; a PostgreSQL ``--db`` names the server: the memory is
made in a scratch database ``knowledge_bench_*`` there and dropped at the end).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import logging
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_replay import scratch_postgres  # noqa: E402  (bench/ is the script's folder)
from sqlalchemy import insert, select  # noqa: E402
from sqlalchemy.orm import Session  # noqa: E402

import working_memory.query  # noqa: E402,F401  (imported before the timed first queries)
from integration.cli.analysis_commands import write_protocol_recordings  # noqa: E402
from integration.experiment import PROTOCOLS, protocol_scene  # noqa: E402
from integration.replay import replay  # noqa: E402
from knowledge.pipeline.presets import get_preset  # noqa: E402
from knowledge.records.scene import ObjectSpec  # noqa: E402
from knowledge.rotation.classifier import RotationClassifier  # noqa: E402
from working_memory import models  # noqa: E402
from working_memory.store import WorkingMemory  # noqa: E402

logger = logging.getLogger("bench_query")

WARM_GOAL = 1.0  # x the deep copy of the answer
FIRST_GOAL_MS = 5.0
#: Tables copied per scene, parents first; ``actions`` lose their trajectories.
COPIED = (models.Surface, models.SceneObject, models.AreaRow, models.EdgeRow, models.Recording,
          models.Action)


def _median_us(fn, n: int) -> float:
    """Median of ``n`` timed calls in batches of 100, µs per call."""
    batches = []
    for _ in range(max(n // 100, 1)):
        t0 = time.perf_counter()
        for _ in range(100):
            fn()
        batches.append((time.perf_counter() - t0) / 100 * 1e6)
    return statistics.median(batches)


def build(url: str, n_scenes: int) -> str:
    """The memory: the demo scene learned, then copied into ``n_scenes - 1`` scenes; its name."""
    protocol = PROTOCOLS["tracking"](0)
    scene = protocol_scene(protocol)
    scene = replace(scene, objects={**scene.objects, "cup-new": ObjectSpec("cup", "handle")})
    with tempfile.TemporaryDirectory() as tmp:
        paths = [str(p) for p in write_protocol_recordings(protocol, Path(tmp))]
        with WorkingMemory(url) as memory:
            memory.create_scene(scene)
            replay(paths, scene, get_preset("default"),
                   RotationClassifier.load_packaged("default"), memory)
    t0 = time.perf_counter()
    with WorkingMemory(url) as memory, Session(memory.engine) as s, s.begin():
        src = s.execute(select(models.Scene).where(models.Scene.name == scene.name)).scalar_one()
        scene_cols = {c.key: getattr(src, c.key) for c in models.Scene.__table__.columns
                      if c.key not in ("id", "name", "created_at", "updated_at")}
        rows = {m: [dict(r._mapping) for r in s.execute(
            select(m.__table__).where(m.__table__.c.scene_id == src.id))] for m in COPIED}
        next_id = {m: int(s.execute(select(m.__table__.c.id).order_by(
            m.__table__.c.id.desc()).limit(1)).scalar() or 0) + 1 for m in COPIED}
        for i in range(1, n_scenes):
            new = s.execute(insert(models.Scene).values(name=f"{scene.name}-{i:04d}", **scene_cols)
                            .returning(models.Scene.id)).scalar_one()
            ids: dict[Any, dict[int, int]] = {}
            for m in COPIED:
                ids[m] = {}
                out = []
                for r0 in rows[m]:
                    r = {**r0, "scene_id": new, "id": next_id[m]}
                    ids[m][int(r0["id"])] = next_id[m]
                    next_id[m] += 1
                    if m is models.Action:
                        r.update(trajectory_t=None, trajectory_pose=None,
                                 object_id=ids[models.SceneObject][r["object_id"]],
                                 recording_id=ids[models.Recording][r["recording_id"]])
                    out.append(r)
                if out:
                    s.execute(insert(m.__table__), out)
    logger.info("copied the scene %d times in %.1f s", n_scenes - 1, time.perf_counter() - t0)
    return scene.name


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=20000, help="warm calls timed")
    ap.add_argument("--first", type=int, default=30, help="first queries timed (one scene each)")
    ap.add_argument("--db", metavar="URL", help="a PostgreSQL server (the memory goes in a scratch "
                    "database there, dropped at the end) or an empty database (default: a "
                    "temporary SQLite file)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        url = args.db or f"sqlite:///{Path(tmp) / 'bench-query.db'}"
        if url.startswith("postgres"):
            url = stack.enter_context(scratch_postgres(url))("query")
        t0 = time.perf_counter()
        name = build(url, args.scenes)
        build_s = time.perf_counter() - t0
        out = measure(url, name, args)
    out.update(scenes=args.scenes, build_s=round(build_s, 1),
               backend=url.split(":", 1)[0].split("+")[0])
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"memory: {args.scenes} scenes ({out['backend']}), built in {build_s:.1f} s")
    print(f"warm query (from_area): median {out['warm_us']:.2f} µs; deep copy of its answer: "
          f"{out['deepcopy_us']:.2f} µs; ratio {out['warm_ratio']:.3f} (goal <= {WARM_GOAL:g})")
    print(f"warm query (from_position): {out['warm_position_us']:.2f} µs, ratio "
          f"{out['warm_position_ratio']:.3f}; (to_area): {out['warm_edge_us']:.2f} µs, ratio "
          f"{out['warm_edge_ratio']:.3f}")
    print(f"first query after opening: median {out['first_ms']:.2f} ms (goal <= {FIRST_GOAL_MS:g} "
          f"ms); opening the memory {out['open_ms']:.2f} ms, one trivial SELECT "
          f"{out['select_ms']:.3f} ms; ratios first/open {out['first_open_ratio']:.2f}, "
          f"first/SELECT {out['first_select_ratio']:.1f}")
    print(f"first to_area query (reads the action peaks): {out['first_edge_ms']:.2f} ms; first "
          f"query of an object never handled (class knowledge of {args.scenes - 1} other scenes): "
          f"{out['first_class_ms']:.2f} ms; in another scene, the class's records held by the "
          f"memory: {out['first_class_held_ms']:.2f} ms")
    return 0


def measure(url: str, name: str, args: argparse.Namespace) -> dict[str, Any]:
    """The timings (module docstring)."""
    with WorkingMemory(url) as memory:
        answer = memory.query(name, "cup-handle", from_area="LA1")
        d = answer.to_json_dict()
        center = answer.targets[0].center
        warm = _median_us(lambda: memory.query(name, "cup-handle", from_area="LA1"), args.repeat)
        deep = _median_us(lambda: copy.deepcopy(d), args.repeat)
        memory.query(name, "cup-handle", from_position=center)
        warm_pos = _median_us(lambda: memory.query(name, "cup-handle", from_position=center),
                              args.repeat)
        memory.query(name, "cup-handle", from_area="LA1", to_area="LA2")
        warm_edge = _median_us(lambda: memory.query(name, "cup-handle", from_area="LA1",
                                                    to_area="LA2"), args.repeat)
    first, opening, select_ms, edge, cls, held = [], [], [], [], [], []
    step = max((args.scenes - 1) // max(args.first, 1), 1)
    scenes = [f"{name}-{i:04d}" for i in range(1, args.scenes, step)][:args.first] or [name]
    for scene in scenes:
        t0 = time.perf_counter()
        memory = WorkingMemory(url, create=False)
        t1 = time.perf_counter()
        memory.query(scene, "cup-handle", from_area="LA1")
        t2 = time.perf_counter()
        with Session(memory._reader) as s:
            s.execute(select(models.Scene.revision).where(models.Scene.name == scene)).scalar_one()
        t3 = time.perf_counter()
        memory.query(scene, "milk", from_area="LA1", to_area="LA3")
        t4 = time.perf_counter()
        memory.query(scene, "cup-new", from_area="LA1")
        t5 = time.perf_counter()
        memory.query(name, "cup-handle", from_area="LA1")  # its scene read: only the class timed
        t6 = time.perf_counter()
        memory.query(name, "cup-new", from_area="LA1")
        t7 = time.perf_counter()
        memory.close()
        held.append((t7 - t6) * 1e3)
        opening.append((t1 - t0) * 1e3)
        first.append((t2 - t1) * 1e3)
        select_ms.append((t3 - t2) * 1e3)
        edge.append((t4 - t3) * 1e3)
        cls.append((t5 - t4) * 1e3)
    med = statistics.median
    return {"warm_us": warm, "deepcopy_us": deep, "warm_ratio": warm / deep,
            "warm_position_us": warm_pos, "warm_position_ratio": warm_pos / deep,
            "warm_edge_us": warm_edge, "warm_edge_ratio": warm_edge / deep,
            "first_ms": med(first), "open_ms": med(opening), "select_ms": med(select_ms),
            "first_open_ratio": med(first) / med(opening),
            "first_select_ratio": med(first) / med(select_ms),
            "first_edge_ms": med(edge), "first_class_ms": med(cls),
            "first_class_held_ms": med(held), "first_n": len(scenes)}


if __name__ == "__main__":
    sys.exit(main())
