"""Speed of one transfer to a similar scene (issue 10, section 4: <= 50 ms for 50 Location Areas).

A source kitchen of six surfaces (a floor, two tables, a shelf board above
one, a counter, a wall shelf) with ``--areas`` places (default 50) spread over
its bounded surfaces, learned in process from ``--actions`` actions of five
objects of three classes (seeded). The target is the same layout moved,
turned by 120 degrees and scaled by 0.8 with 5 mm noise, its objects renamed
(so they are matched by class). Timed, in the same run:

* **transfer** -- :func:`knowledge.transfer.scene_transfer.transfer_knowledge`
  (matching, transform, areas, containers, edges, the new knowledge);
* **baseline** -- one ``copy.deepcopy`` of the source knowledge's state (the
  records :meth:`SceneKnowledge.from_state` reads: areas, acceleration
  classes, Object Containers, edges): a machine-independent yardstick.

Printed: the medians over ``--repeat`` runs in milliseconds, their ratio, and
the goal. Run: ``python bench/bench_transfer_speed.py [--areas 50] [--actions 400]
[--repeat 30] [--seed 0] [--json]``.
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from atlas import default_atlas  # noqa: E402
from knowledge.maps.scene_knowledge import SceneKnowledge  # noqa: E402
from knowledge.pipeline.learning import register_object  # noqa: E402
from knowledge.pipeline.presets import get_preset  # noqa: E402
from knowledge.records.action import ActionRecord  # noqa: E402
from knowledge.records.scene import ObjectSpec, Scene, Surface  # noqa: E402
from knowledge.transfer.scene_transfer import transfer_knowledge  # noqa: E402
from knowledge.transfer.similarity import SimilarityTransform  # noqa: E402

logger = logging.getLogger("bench_transfer_speed")

GOAL_MS = 50.0
UP = np.array([0.0, 0.0, 1.0])
SURFACES = (
    Surface("floor", [1.0, 0.0, 0.0], UP, [math.inf, math.inf]),
    Surface("table", [0.0, 0.0, 0.75], UP, [2.4, 1.2]),
    Surface("shelf", [0.8, 0.35, 0.95], UP, [0.6, 0.3]),
    Surface("side-table", [2.8, 1.5, 0.70], UP, [1.2, 1.2]),
    Surface("counter", [3.0, -1.5, 0.92], UP, [2.4, 0.6]),
    Surface("wall-shelf", [-1.5, 1.8, 1.45], UP, [1.8, 0.3]),
)
OBJECTS = {"cup-1": ("cup", "handle"), "cup-2": ("cup", "handle"), "plate-1": ("plate", None),
           "plate-2": ("plate", None), "bowl-1": ("bowl", None)}


def _places(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` places at least 0.3 m apart on the bounded surfaces (the shelf board's top counts)."""
    bounded = [s for s in SURFACES if np.isfinite(s.size).all()]
    area = np.array([s.size.prod() for s in bounded])
    out: list[np.ndarray] = []
    while len(out) < n:
        s = bounded[int(rng.choice(len(bounded), p=area / area.sum()))]
        p = s.center + np.r_[rng.uniform(-0.45, 0.45, 2) * s.size, 0.0]
        # not on the table under the shelf board, and apart from the others
        if s.name == "table" and SURFACES[2].contains_projection(p[None], margin=0.05)[0]:
            continue
        if all(np.linalg.norm(p - q) >= 0.3 for q in out):
            out.append(p)
    return np.array(out)


def source_knowledge(n_areas: int, n_actions: int, seed: int) -> tuple[SceneKnowledge, Scene]:
    """The source scene's knowledge, learned from seeded actions between its places."""
    rng = np.random.default_rng(seed)
    places = _places(n_areas, rng)
    preset = get_preset("default")
    scene = Scene("kitchen", surfaces=SURFACES, objects={o: ObjectSpec(c, g) for o, (c, g) in OBJECTS.items()})
    k = SceneKnowledge(scene.name, preset)
    atlas = default_atlas()
    for name, spec in scene.objects.items():
        register_object(k, name, spec.class_name, spec.grasp, atlas.registration_prior)
    at = {o: int(rng.integers(n_areas)) for o in OBJECTS}
    order = [*(i % n_areas for i in range(n_areas)), *rng.integers(n_areas, size=n_actions)]
    for i, goal in enumerate(order[:n_actions]):
        obj = list(OBJECTS)[i % len(OBJECTS)]
        start, end = at[obj], int(goal) if int(goal) != at[obj] else (at[obj] + 1) % n_areas
        jitter = rng.normal(0.0, 0.008, (2, 3)) * [1, 1, 0]
        k.learn(ActionRecord(obj, None, 5.0 * i, 5.0 * i + 3.0, "lift", "constrained", False,
                             float(rng.uniform(1.0, 3.0)), float(rng.uniform(0.1, 0.3)),
                             tuple(map(float, places[start] + jitter[0])),
                             tuple(map(float, places[end] + jitter[1])), grasp=OBJECTS[obj][1]))
        at[obj] = end
    return k, scene


def target_scene(rng: np.random.Generator) -> Scene:
    """The layout moved, turned by 120 degrees, scaled by 0.8, 5 mm noise; objects renamed."""
    t = SimilarityTransform(0.8, math.radians(120.0), np.array([2.0, -1.0, 0.05]))
    surfaces = tuple(Surface("t-" + s.name, t.apply(s.center) + rng.normal(0, 0.005, 3), t.turn(s.normal),
                             np.where(np.isfinite(s.size), s.size * t.scale, s.size)) for s in SURFACES)
    return Scene("kitchen-2", surfaces=surfaces,
                 objects={f"k2-{o}": ObjectSpec(c, g) for o, (c, g) in OBJECTS.items()})


def _state(k: SceneKnowledge) -> dict:
    """The records :meth:`SceneKnowledge.from_state` reads."""
    return {"areas": k.areas.to_dict(), "acceleration": k.acceleration.to_dict(),
            "containers": [c.to_dict() for c in k.containers.values()],
            "edges": [dict(d) for _, _, d in k.graph.edges(data=True)]}


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--areas", type=int, default=50)
    ap.add_argument("--actions", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    k, scene = source_knowledge(args.areas, args.actions, args.seed)
    target = target_scene(np.random.default_rng([args.seed, 1]))
    atlas = default_atlas()
    result = transfer_knowledge(k, scene, target, k.preset, atlas=atlas)  # warm-up, and the figures
    state = _state(k)
    transfer_ms = _median_ms(lambda: transfer_knowledge(k, scene, target, k.preset, atlas=atlas),
                             args.repeat)
    baseline_ms = _median_ms(lambda: copy.deepcopy(state), args.repeat)
    out = {"source_areas": len(k.areas.areas_), "source_edges": k.graph.number_of_edges(),
           "areas_transferred": len(result.areas), "edges_transferred": result.edges_transferred,
           "match_score": round(result.match.score, 4), "transfer_ms": round(transfer_ms, 3),
           "baseline_deepcopy_ms": round(baseline_ms, 3),
           "ratio": round(transfer_ms / baseline_ms, 2), "goal_ms": GOAL_MS}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"source: {out['source_areas']} Location Areas, {out['source_edges']} edges; "
          f"transferred {out['areas_transferred']} areas, {out['edges_transferred']} edges "
          f"(match score {out['match_score']:.3f})")
    print(f"transfer: median {transfer_ms:.2f} ms over {args.repeat} runs "
          f"(goal <= {GOAL_MS:.0f} ms for 50 areas)")
    print(f"baseline (one deep copy of the source knowledge's state): median {baseline_ms:.2f} ms")
    print(f"ratio transfer / baseline: {transfer_ms / baseline_ms:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
