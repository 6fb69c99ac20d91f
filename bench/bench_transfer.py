"""Transfer to a similar scene (issue 10, section 4): end areas predicted before each action.

For every seed:

1. **Source.** ``--world tracking`` (default): the paper's tracking protocol
   (a table and a box on it, three places, 90 demonstrations of five objects,
   each object's demonstrations one log, as ``knowledge demo`` writes them);
   people there move objects between fixed places, so where an object goes
   from where it stands can be learned. ``--world continuous``: a continuous
   log of ``--objects`` objects in the generator's kitchen (a table and a
   shelf board, five places), whose people pick the next place at random
   (nothing much to predict: a check that transfer does no harm). Learned in
   process as ``knowledge analyze`` learns it (Atlas priors).
2. **Similar target.** Another seed's demonstrations in the same layout
   moved, turned about z by up to 45 degrees either way and scaled by
   0.75-1.3 (:func:`integration.demonstrations.layouts.draw_layout_change`),
   objects renamed: the robot's second lab.
3. **Dissimilar target.** The same objects on other surfaces at other heights
   (:func:`~integration.demonstrations.layouts.dissimilar_scene`): must be refused.

Before each action of a log is learned, the knowledge predicts its end area:
the most probable target from the start area (the surprise predictor's
``unexpected_target`` predictive, :func:`knowledge.surprise.predictive.judge_action`).
A prediction is right when the predicted area's centre is nearest to the
true end place (the generator's places carried through the layout change).
With no known area there is no prediction and the guess is counted as chance
(one in the number of places). Scored, after ``n`` = 0, 1, 5 and 20 of the
target's own actions, on its actions ``n + 1 .. n + 10``:

* **with transfer**: the target starts from the source's transferred map;
* **without transfer**: the target starts from the Atlas alone;
* **source at home**: the source's learned knowledge predicting a new log of
  its own scene (another seed), the bar: the goal is, with transfer after 0
  observations, at least 90 % of it.

Also printed: each target's match score beside the refusal threshold, and
the time of one transfer (the speed goal is measured by
``bench/bench_transfer_speed.py``).

Run: ``python bench/bench_transfer.py [--world tracking|continuous] [--seeds 300,301,...]
[--objects 4] [--duration 300]``.
Seeds 300-309 by default: the transfer's threshold and discount were chosen
on other seeds (``--tune``: 100-104).
"""

from __future__ import annotations

import argparse
import copy
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from integration.demonstrations import continuous_log, continuous_log_scene
from integration.demonstrations.continuous import CONTINUOUS_PLACES, GroundTruthAction
from integration.demonstrations.layouts import (
    LayoutChange,
    dissimilar_scene,
    draw_layout_change,
    moved_actions,
    moved_recording,
    moved_scene,
    renamed_objects,
)
from knowledge.maps.scene_knowledge import SceneKnowledge
from knowledge.pipeline.analysis import classify_actions
from knowledge.pipeline.extraction import extract_features_batch
from knowledge.pipeline.learning import SceneLearner, learning_order
from knowledge.pipeline.presets import Preset, get_preset
from knowledge.records.action import ActionRecord
from knowledge.records.scene import Scene
from knowledge.segmentation import segment_recording
from knowledge.surprise.predictive import judge_action

AFTER = (0, 1, 5, 20)
WINDOW = 10


@dataclass
class Predictions:
    """Per learned action in learning order: whether its end area was predicted right (``None``: no prediction)."""

    right: list[bool | None] = field(default_factory=list)

    def accuracy(self, after: int, chance: float) -> float | None:
        window = self.right[after:after + WINDOW]
        if not window:
            return None
        return float(np.mean([chance if r is None else float(r) for r in window]))


def _records(recording, scene: Scene, preset: Preset, model) -> list[ActionRecord]:
    """Segment, measure and classify a log; the actions in the one learning order."""
    feats = extract_features_batch(segment_recording(recording, scene, preset.segmentation),
                                   preset, scene)
    feats = sorted(feats, key=lambda f: (f.segment.t_start, f.object))
    records = classify_actions(feats, preset, model)
    order = sorted(range(len(records)), key=lambda n: learning_order(records[n], 0, n))
    return [records[n] for n in order]


def _truth_for(record: ActionRecord, truth: list[GroundTruthAction]) -> GroundTruthAction | None:
    """The true action of the same object that overlaps ``record`` most in time."""
    best, overlap = None, 0.0
    for a in truth:
        if a.object != record.object:
            continue
        o = min(a.t_end, record.t_end) - max(a.t_start, record.t_start)
        if o > overlap:
            best, overlap = a, o
    return best


def _predicted_end(k: SceneKnowledge, record: ActionRecord) -> str | None:
    """The most probable end area of ``record`` from its start area, before it is learned."""
    if not k.areas.areas_ or record.object not in k.containers:
        return None
    container = k.hypotheses.expectation(k.containers[record.object])
    judgement = judge_action(record, container, k.areas, k.current_area, k.preset.surprise)
    score = judgement.scores.get("unexpected_target") or judgement.scores.get("unknown_area")
    if score is None:
        return None
    listed = {a: p for a, p in score.expected.items() if a not in ("new", "other")}
    if not listed:
        return None
    return max(sorted(listed), key=lambda a: listed[a])


def _nearest_place(point: np.ndarray, places: dict[str, np.ndarray]) -> str:
    names = sorted(places)
    d = [float(np.linalg.norm(np.asarray(point) - places[n])) for n in names]
    return names[int(np.argmin(d))]


def learn_predicting(learner: SceneLearner, records: list[ActionRecord],
                     truth: list[GroundTruthAction], places: dict[str, np.ndarray]) -> Predictions:
    """Learn ``records`` one by one, predicting each one's end area first."""
    out = Predictions()
    k = learner.knowledge
    for record in records:
        guess = _predicted_end(k, record)
        true = _truth_for(record, truth)
        if true is None:  # a spurious action: learned, not scored
            learner.learn(record)
            continue
        if guess is None:
            out.right.append(None)
        else:
            out.right.append(_nearest_place(k.areas.area(guess).center, places) == true.end_place)
        learner.learn(record)
    return out


def _atlas_priors():
    from atlas import default_atlas

    return default_atlas().registration_prior


def _world(world: str, seed: int, n_objects: int, duration_s: float):
    """(scene, places, per-object recordings, true actions) of one seed's world."""
    if world == "tracking":
        from integration.demonstrations import tracking_protocol
        from integration.demonstrations.protocol_logs import protocol_recordings
        from integration.experiment import protocol_scene

        protocol = tracking_protocol(seed)
        recordings, truth = protocol_recordings(protocol)
        places = {n: np.asarray(p, float) for n, p in protocol.places.items()}
        return protocol_scene(protocol), places, list(recordings.values()), truth
    scene = continuous_log_scene(n_objects)
    places = {n: np.asarray(p, float) for n, p in CONTINUOUS_PLACES.items()}
    recording, truth = continuous_log(seed=seed, n_objects=n_objects, duration_s=duration_s)
    return scene, places, [recording], truth


def _all_records(recordings, scene: Scene, preset: Preset, model) -> list[ActionRecord]:
    """The actions of several recordings in the one learning order (release time first)."""
    per = [_records(r, scene, preset, model) for r in recordings]
    flat = [(learning_order(rec, i, j), rec) for i, recs in enumerate(per)
            for j, rec in enumerate(recs)]
    return [rec for _, rec in sorted(flat, key=lambda x: x[0])]


def run_seed(world: str, seed: int, n_objects: int, duration_s: float, preset: Preset) -> dict:
    from knowledge.rotation.classifier import RotationClassifier
    from knowledge.transfer.scene_transfer import transfer_knowledge
    from knowledge.transfer.surface_matching import match_surfaces

    model = RotationClassifier.load_packaged(preset.rotation_model)
    priors = _atlas_priors()
    scene, places, source_logs, _ = _world(world, seed, n_objects, duration_s)
    source = SceneLearner(scene, preset, priors=priors)
    source.learn_all(_all_records(source_logs, scene, preset, model))

    # the source at home: its knowledge predicting another seed's demonstrations of its own scene
    _, _, home_logs, home_truth = _world(world, seed + 5000, n_objects, duration_s)
    home = SceneLearner(scene, preset, priors=priors, knowledge=copy.deepcopy(source.knowledge))
    at_home = learn_predicting(home, _all_records(home_logs, scene, preset, model), home_truth,
                               places)

    change: LayoutChange = draw_layout_change(seed)
    rename = renamed_objects(scene, "k2-")
    target_scene = moved_scene(scene, change, name="second-lab", rename=rename)
    target_places = {n: change.apply(p) for n, p in places.items()}
    _, _, target_logs, target_truth = _world(world, seed + 1000, n_objects, duration_s)
    moved = [moved_recording(r, change, rename) for r in target_logs]
    truth = moved_actions(target_truth, rename)
    records = _all_records(moved, target_scene, preset, model)

    t0 = time.perf_counter()
    result = transfer_knowledge(source.knowledge, scene, target_scene, preset)
    transfer_s = time.perf_counter() - t0
    with_t = learn_predicting(SceneLearner(target_scene, preset, priors=priors,
                                           knowledge=result.knowledge), records, truth, target_places)
    without = learn_predicting(SceneLearner(target_scene, preset, priors=priors), records, truth,
                               target_places)

    other = dissimilar_scene(scene, name="elsewhere", seed=seed, rename=rename)
    dissimilar_score = match_surfaces(scene.surfaces, other.surfaces).score
    chance = 1.0 / len(places)
    return {
        "seed": seed, "chance": chance,
        "with": {n: with_t.accuracy(n, chance) for n in AFTER},
        "without": {n: without.accuracy(n, chance) for n in AFTER},
        "home": at_home.accuracy(0, chance),
        "match_score": result.match.score, "dissimilar_score": dissimilar_score,
        "yaw_deg": float(np.rad2deg(change.yaw_rad)), "scale": change.scale,
        "transfer_ms": 1e3 * transfer_s, "areas": len(result.areas),
        "edges": result.edges_transferred,
    }


def _mean(values) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--world", choices=("tracking", "continuous"), default="tracking")
    ap.add_argument("--seeds", default="300,301,302,303,304,305,306,307,308,309")
    ap.add_argument("--tune", action="store_true", help="seeds 100-104 (where choices are made)")
    ap.add_argument("--objects", type=int, default=4)
    ap.add_argument("--duration", type=float, default=300.0, help="seconds per log")
    ap.add_argument("--preset", default="default")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    seeds = list(range(100, 105)) if args.tune else [int(s) for s in args.seeds.split(",")]
    preset = get_preset(args.preset)
    from knowledge.transfer.params import TransferParams

    threshold = (getattr(preset, "transfer", None) or TransferParams()).min_match_score
    rows = [run_seed(args.world, s, args.objects, args.duration, preset) for s in seeds]

    what = ("the tracking protocol (90 demonstrations, 5 objects)" if args.world == "tracking"
            else f"a continuous log of {args.objects} objects, {args.duration:.0f} s")
    print(f"seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}), {what}, "
          f"preset {args.preset}; end area predicted before each "
          f"action, actions n+1..n+{WINDOW} after n of the target's own; chance "
          f"{_pct(rows[0]['chance'])}\n")
    print("| after n target actions | with transfer | without (Atlas only) | source at home |")
    print("|---|---|---|---|")
    home = _mean(r["home"] for r in rows)
    for n in AFTER:
        print(f"| {n} | {_pct(_mean(r['with'][n] for r in rows))} | "
              f"{_pct(_mean(r['without'][n] for r in rows))} | {_pct(home) if n == 0 else ''} |")
    w0 = _mean(r["with"][0] for r in rows)
    ratio = (w0 / home) if (w0 is not None and home) else None
    print(f"\nwith transfer after 0 observations / source at home: "
          f"{'-' if ratio is None else f'{100 * ratio:.0f} %'} (goal >= 90 %: "
          f"{'met' if ratio is not None and ratio >= 0.9 else 'MISSED'})")
    sim = [r["match_score"] for r in rows]
    dis = [r["dissimilar_score"] for r in rows]
    print(f"match score, threshold {threshold:.3f}: similar targets {min(sim):.3f}-{max(sim):.3f} "
          f"(lowest {min(sim) - threshold:+.3f} from the threshold); dissimilar "
          f"{min(dis):.3f}-{max(dis):.3f} (highest {max(dis) - threshold:+.3f}); "
          f"refused: {sum(d < threshold for d in dis)}/{len(dis)}, similar accepted "
          f"{sum(s >= threshold for s in sim)}/{len(sim)}")
    print(f"one transfer: median {np.median([r['transfer_ms'] for r in rows]):.2f} ms "
          f"({np.median([r['areas'] for r in rows]):.0f} areas, "
          f"{np.median([r['edges'] for r in rows]):.0f} edges)")
    print("\n| seed | yaw | scale | match | with @0 | without @0 | home |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['seed']} | {r['yaw_deg']:+.0f} deg | {r['scale']:.2f} | {r['match_score']:.3f} | "
              f"{_pct(r['with'][0])} | {_pct(r['without'][0])} | {_pct(r['home'])} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
