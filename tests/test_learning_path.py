"""One learning path: what the robot learns from recordings does not depend on the command.

``knowledge replay`` learns into the Working Memory (a store, transactions of
any size); ``knowledge analyze`` learns the same in process
(:func:`integration.replay.analyze_recordings`); ``evaluate``'s folds run the
same in-process learner. Here the same recordings go through both and
everything that was learned is compared field by field: every action's
fields, every Object Container, every Location Area and every map edge.
"""

from __future__ import annotations

import json
import random

import pytest

from atlas import default_atlas
from integration.cli.analysis_commands import write_protocol_recordings
from integration.demonstrations import continuous_log, continuous_log_scene, tracking_protocol
from integration.experiment import protocol_scene
from integration.readers.csv_log import write_csv_log
from integration.replay import analyze_recordings, replay
from knowledge.pipeline.learning import SceneLearner
from knowledge.pipeline.presets import get_preset
from knowledge.records.scene import Scene
from knowledge.rotation.classifier import RotationClassifier
from tests.test_memory_consistency import drifting_actions, observed
from working_memory.store import WorkingMemory


def _actions(records) -> list[dict]:
    out = []
    for r in records:
        d = r.to_json_dict()
        d.pop("revision")  # a store numbers revisions (of the action and of its hypotheses)
        d["hypotheses"] = [{k: v for k, v in h.items() if k != "revision"} for h in d["hypotheses"]]
        out.append(d)
    return out


def _nodes(G) -> dict:
    return {n: json.dumps(d, sort_keys=True) for n, d in G.nodes(data=True)}


def _edges(G) -> dict:
    return {(u, v, k): json.dumps(d, sort_keys=True) for u, v, k, d in G.edges(keys=True, data=True)}


def _assert_same_knowledge(G_replay, G_analyze) -> None:
    assert G_replay.graph["objects"] == G_analyze.graph["objects"]
    assert _nodes(G_replay) == _nodes(G_analyze)
    assert _edges(G_replay) == _edges(G_analyze)
    assert G_replay.graph["actions"] == G_analyze.graph["actions"]


@pytest.fixture(scope="module")
def protocol_logs(tmp_path_factory):
    """The demo's recordings: the paper's tracking protocol, one CSV log per object."""
    out = tmp_path_factory.mktemp("protocol")
    protocol = tracking_protocol(0)
    paths = [str(p) for p in write_protocol_recordings(protocol, out)]
    return paths, protocol_scene(protocol)


@pytest.mark.parametrize("preset_name", ["default", "paper-tracking"])
@pytest.mark.parametrize("batch_size", [1, 7])
def test_analyze_learns_what_replay_learns(tmp_path, protocol_logs, preset_name, batch_size):
    paths, scene = protocol_logs
    preset = get_preset(preset_name)
    model = RotationClassifier.load_packaged(preset.rotation_model)
    with WorkingMemory(f"sqlite:///{tmp_path / 'k.db'}", atlas=default_atlas()) as memory:
        summary = replay(paths, scene, preset, model, memory, batch_size=batch_size)
        G_replay = memory.functionality_map(scene.name)
    analysis = analyze_recordings(paths, scene, preset, model, atlas=default_atlas())
    assert len(summary.learned) == 90
    assert _actions(a.record for a in summary.learned) == _actions(analysis.records)
    _assert_same_knowledge(G_replay, analysis.graph)
    # The learned knowledge is not trivial: several areas, every object, Atlas priors in.
    assert G_replay.number_of_nodes() >= 3
    assert all(d["prior"] is not None for d in G_replay.graph["objects"].values())


def test_reading_the_map_equals_the_learner_rebuilt(tmp_path, protocol_logs):
    """``show`` reads the map from the stored parts without rebuilding the learner: the same map."""
    paths, scene = protocol_logs
    preset = get_preset("default")
    model = RotationClassifier.load_packaged("default")
    with WorkingMemory(f"sqlite:///{tmp_path / 'k.db'}", atlas=default_atlas()) as memory:
        replay(paths[:2], scene, preset, model, memory, batch_size=5)
        head = memory.scene_info(scene.name)["revision"]
        read = memory.functionality_map(scene.name)
        rebuilt = memory.knowledge(scene.name).functionality_map(revision=head)
        n, boundaries = memory.acceleration_boundaries(scene.name)
        learner_classes = memory.knowledge(scene.name).acceleration
    assert read.graph["revision"] == head and read.graph["actions"] == rebuilt.graph["actions"]
    assert read.graph["objects"] == rebuilt.graph["objects"]
    assert read.graph["unassigned_actions"] == rebuilt.graph["unassigned_actions"]
    assert _nodes(read) == _nodes(rebuilt) and list(read.nodes) == list(rebuilt.nodes)
    assert _edges(read) == _edges(rebuilt)
    assert n == learner_classes.n_classes
    assert boundaries == [float(b) for b in learner_classes.boundaries_] and len(boundaries) == n - 1


@pytest.mark.parametrize("how", ["motion", "hands"])
def test_one_path_without_a_grasp_column(tmp_path, how):
    """Segmented from motion or hands, with several objects interleaved in one log."""
    rec, _ = continuous_log(4, 3, 120.0, with_grasp_flag=False, with_hands=how == "hands")
    scene = continuous_log_scene(3, with_hands=how == "hands")
    path = tmp_path / "log.csv"
    write_csv_log(path, rec)
    preset = get_preset("default")
    model = RotationClassifier.load_packaged("default")
    with WorkingMemory(f"sqlite:///{tmp_path / 'k.db'}", atlas=default_atlas()) as memory:
        summary = replay([str(path)], scene, preset, model, memory)
        G_replay = memory.functionality_map(scene.name)
    analysis = analyze_recordings([str(path)], scene, preset, model, atlas=default_atlas())
    assert len(summary.learned) >= 10
    assert _actions(a.record for a in summary.learned) == _actions(analysis.records)
    _assert_same_knowledge(G_replay, analysis.graph)


@pytest.mark.parametrize("seed", [6, 14])
def test_in_process_learner_equals_the_store_through_splits_and_fusions(db_url, seed):
    """Drifting places make areas fuse and split; a split looks back on the history.

    The store answers that look-back from its action rows, the in-process learner
    from its own history: both must end with the same areas, edges and stored
    action areas, whatever the transaction sizes.
    """
    n = 160
    actions = drifting_actions(seed, n)
    with WorkingMemory(db_url) as memory:
        memory.create_scene(Scene(name="s"))
        st = memory.add_recording("s", f"{seed:064x}", source="synthetic", format="synthetic",
                                  n_actions=n)
        items = observed(actions, st.id)
        rng = random.Random(seed)
        learned = []
        i = 0
        while i < n:
            b = rng.randint(1, 6)
            learned += [x.record for x in memory.learn("s", items[i:i + b])]
            i += b
        kinds = {r["kind"] for r in memory.revisions("s")}
        G_store = memory.knowledge("s").functionality_map()
        stored_areas = [(a["start_area"], a["end_area"]) for a in memory.iter_actions("s")]
    assert {"area_fused", "area_split"} <= kinds  # the stream did restructure both ways
    learner = SceneLearner(Scene(name="s"), get_preset("default"))
    records = learner.learn_all(actions)
    assert _actions(learned) == _actions(records)
    assert _nodes(G_store) == _nodes(learner.knowledge.functionality_map())
    assert _edges(G_store) == _edges(learner.knowledge.functionality_map())
    assert stored_areas == [(r.start_area, r.end_area) for r in learner.history.records()]


def test_a_learner_goes_on_learning_into_the_knowledge_it_is_given():
    """SceneLearner(knowledge=k) learns into k (a seeded knowledge, e.g. transferred) and
    registers only the scene's objects k does not know yet."""
    from integration.demonstrations import continuous_log, continuous_log_scene
    from knowledge.pipeline.analysis import classify_actions
    from knowledge.pipeline.extraction import extract_features_batch
    from knowledge.pipeline.learning import SceneLearner
    from knowledge.pipeline.presets import get_preset
    from knowledge.rotation.classifier import RotationClassifier
    from knowledge.segmentation import segment_recording

    preset = get_preset("default")
    scene = continuous_log_scene(2)
    recording, _ = continuous_log(seed=3, n_objects=2, duration_s=60.0)
    feats = sorted(extract_features_batch(segment_recording(recording, scene, preset.segmentation),
                                          preset, scene), key=lambda f: (f.segment.t_end, f.object))
    records = classify_actions(feats, preset, RotationClassifier.load_packaged("default"))
    assert len(records) >= 4
    first = SceneLearner(scene, preset)
    first.learn_all(records[:2])
    k = first.knowledge
    before = {n: c.n_actions for n, c in k.containers.items()}
    second = SceneLearner(scene, preset, knowledge=k)
    assert second.knowledge is k and {n: c.n_actions for n, c in k.containers.items()} == before
    second.learn_all(records[2:])
    assert k.n_actions == len(records)
    assert sum(k.actions_of(n) for n in k.containers) == len(records)
