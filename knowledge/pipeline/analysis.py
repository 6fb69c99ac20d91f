"""From measured actions to learned knowledge: classification, then the one learning path.

:func:`classify_actions` makes the per-action decisions (mode, path, rotation by
the HMMs); :func:`learn_features` classifies the actions of recordings read
together and learns them in the one learning order
(:mod:`knowledge.pipeline.learning`): Location Areas, acceleration classes,
Object Containers and the Functionality Map, exactly as the Working Memory
learns them. :func:`analyze_segments` is the same from segments.
:func:`train_rotation_classifier` trains the rotation HMMs on labelled actions.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import networkx as nx
import numpy as np

from knowledge.acceleration_classes.streaming import StreamingAccelerationClasses
from knowledge.areas.online import OnlineLocationAreas
from knowledge.features.orientation import PerObjectAngleScale
from knowledge.maps.object_container import ObjectContainer
from knowledge.maps.scene_knowledge import SceneKnowledge
from knowledge.pipeline.extraction import ActionFeatures, extract_features_batch
from knowledge.pipeline.learning import PriorLookup, SceneLearner, learning_order
from knowledge.pipeline.presets import Preset
from knowledge.records.action import ActionRecord
from knowledge.records.scene import Scene
from knowledge.records.segment import Segment
from knowledge.rotation.classifier import RotationClassifier

logger = logging.getLogger(__name__)


def rotation_sequences(features: Sequence[ActionFeatures], preset: Preset,
                       scale: PerObjectAngleScale | None = None) -> list[np.ndarray]:
    """The rotation feature sequences, normalised per object when the preset says so.

    Parameters
    ----------
    features : sequence of ActionFeatures
    preset : Preset
    scale : PerObjectAngleScale, optional
        A fitted per-object scale; fitted on ``features`` when the preset
        normalises and none is given.

    Returns
    -------
    list of ndarray, each shape (W_i, d)
    """
    seqs = [f.orientation_features for f in features]
    if not preset.orientation.normalize_per_object:
        return seqs
    if scale is None:
        scale = fit_rotation_scale(features, preset)
    return scale.transform(seqs, [f.object for f in features])


def fit_rotation_scale(features: Sequence[ActionFeatures],
                       preset: Preset) -> PerObjectAngleScale | None:
    """The per-object angle scale of a normalising preset, fitted on ``features``; else ``None``."""
    if not preset.orientation.normalize_per_object:
        return None
    return PerObjectAngleScale().fit([f.orientation_features for f in features],
                                     [f.object for f in features])


def train_rotation_classifier(features: Sequence[ActionFeatures], rotation: Sequence[bool],
                              preset: Preset,
                              scale: PerObjectAngleScale | None = None) -> RotationClassifier:
    """Train the two HMMs of the rotation classification on labelled actions.

    Parameters
    ----------
    features : sequence of ActionFeatures, length N
    rotation : sequence of bool, length N
        Ground truth: the action tilted the object.
    preset : Preset
    scale : PerObjectAngleScale, optional
        With a normalising preset, the scale to use (fitted on ``features`` when ``None``).

    Returns
    -------
    RotationClassifier
        Fitted.
    """
    seqs = rotation_sequences(features, preset, scale)
    clf = RotationClassifier(**preset.orientation.classifier_params())
    return clf.fit(seqs, np.asarray(rotation, dtype=bool))


def location_area_points(features: Sequence[ActionFeatures]) -> np.ndarray:
    """Start points then end points of the actions, shape (2N, 3), metres."""
    if not features:
        return np.zeros((0, 3))
    return np.vstack([np.array([f.start_position for f in features]),
                      np.array([f.end_position for f in features])])


@dataclass
class Analysis:
    """Everything learned from one batch of actions, through the one learning path.

    Attributes
    ----------
    records : list of ActionRecord
        One per action, in learning order (:func:`~knowledge.pipeline.learning.learning_order`),
        as learned: areas and acceleration class as they were decided when the
        action was learned (what ``knowledge replay`` prints for it).
    features : list of ActionFeatures
        The measurements behind each record, same order.
    knowledge : SceneKnowledge
        The scene's knowledge after the last action.
    scene : Scene
        The scene the actions were learned in (its surfaces go into :attr:`graph`).
    stored : list of ActionRecord
        The same records as the knowledge holds them now: with the areas a later
        split moved them to (what a Working Memory's action rows hold).
    """

    records: list[ActionRecord]
    features: list[ActionFeatures]
    knowledge: SceneKnowledge
    scene: Scene = field(default_factory=Scene)
    stored: list[ActionRecord] = field(default_factory=list)

    def records_now(self) -> list[ActionRecord]:
        """The records with the areas they are counted in now (after later fusions and splits).

        :attr:`records` keep the areas decided when each action was learned (what
        ``replay`` printed for it); here each is the area that holds it in the
        final map.
        """
        k = self.knowledge
        return [replace(r, start_area=k.current_area(s.start_area), end_area=k.current_area(s.end_area))
                for r, s in zip(self.records, self.stored, strict=True)]

    @property
    def containers(self) -> dict[str, ObjectContainer]:
        """Object Container per object."""
        return self.knowledge.containers

    @property
    def graph(self) -> nx.MultiDiGraph:
        """The scene's Functionality Map (a copy, with the contract's graph attributes).

        Graph attribute ``surfaces``: the scene's support surfaces as
        :meth:`Surface.to_dict <knowledge.records.scene.Surface.to_dict>` records,
        as the Working Memory's map carries them.
        """
        G = self.knowledge.functionality_map()
        G.graph["surfaces"] = [s.to_dict() for s in self.scene.surfaces]
        return G

    @property
    def acceleration_classes(self) -> StreamingAccelerationClasses:
        """The scene's acceleration classes (boundaries as of the last action)."""
        return self.knowledge.acceleration

    @property
    def areas(self) -> OnlineLocationAreas:
        """The scene's Location Areas."""
        return self.knowledge.areas


def classify_actions(features: Sequence[ActionFeatures], preset: Preset,
                     rotation_model: RotationClassifier) -> list[ActionRecord]:
    """The per-action decisions: one record per measured action, in the given order.

    Decides mode, path and rotation (the rotation HMMs run on every action's
    feature sequence; with a per-object normalising preset the scale is fitted
    over ``features``, the one batch step of the method). Location Areas and
    acceleration classes are decided when the action is learned
    (:mod:`knowledge.pipeline.learning`) and are left unset (``None``) here.

    Parameters
    ----------
    features : sequence of ActionFeatures, length N
    preset : Preset
    rotation_model : RotationClassifier
        Fitted.

    Returns
    -------
    list of ActionRecord, length N
    """
    if features:
        rotation = rotation_model.predict(rotation_sequences(features, preset))
    else:
        rotation = np.zeros(0, dtype=bool)
    return [record_of(f, bool(r)) for f, r in zip(features, rotation, strict=True)]


def record_of(features: ActionFeatures, rotation: bool) -> ActionRecord:
    """The action record of one measured action whose rotation class is decided.

    Mode and path come from the measurement; areas and acceleration class are
    left unset (decided when the action is learned).
    """
    f = features
    return ActionRecord(
        object=f.object,
        class_name=f.class_name,
        t_start=f.segment.t_start,
        t_end=f.segment.t_end,
        mode=f.support.mode,
        path=f.path.path,
        rotation=bool(rotation),
        max_acceleration=f.max_acceleration,
        pickup_speed=f.pickup_speed,
        start_position=tuple(float(v) for v in f.start_position),
        end_position=tuple(float(v) for v in f.end_position),
        grasp=f.grasp,
    )


def learn_features(features: Sequence[Sequence[ActionFeatures]], preset: Preset,
                   rotation_model: RotationClassifier, scene: Scene | None = None, *,
                   priors: PriorLookup | None = None) -> Analysis:
    """Classify measured actions together and learn them in the one learning order.

    Parameters
    ----------
    features : sequence of sequences of ActionFeatures
        Per recording (in the order the recordings were given), its actions in
        time order.
    preset : Preset
    rotation_model : RotationClassifier
        Fitted.
    scene : Scene, optional
        Names the knowledge; its objects are registered first.
    priors : callable, optional
        ``(class_name, grasp) -> HandlingPrior or None``, e.g. the Atlas's
        ``registration_prior``; ``None``: containers hold evidence only.

    Returns
    -------
    Analysis
    """
    scene = scene if scene is not None else Scene()
    flat = [f for feats in features for f in feats]
    records = classify_actions(flat, preset, rotation_model)
    where = [(i, j) for i, feats in enumerate(features) for j in range(len(feats))]
    order = sorted(range(len(flat)), key=lambda n: learning_order(records[n], *where[n]))
    learner = SceneLearner(scene, preset, priors=priors)
    learned = learner.learn_all([records[n] for n in order])
    return Analysis(learned, [flat[n] for n in order], learner.knowledge, scene,
                    learner.history.records())


def analyze_segments(segments: Sequence[Segment], preset: Preset, rotation_model: RotationClassifier,
                     scene: Scene | None = None, *, priors: PriorLookup | None = None) -> Analysis:
    """Extract, classify and learn a batch of segments (one recording's worth).

    Parameters
    ----------
    segments : sequence of Segment
    preset : Preset
    rotation_model : RotationClassifier
        Fitted (see :meth:`RotationClassifier.load_packaged`).
    scene : Scene, optional
    priors : callable, optional
        See :func:`learn_features`.

    Returns
    -------
    Analysis
    """
    features = extract_features_batch(segments, preset, scene)
    features.sort(key=lambda f: (f.segment.t_start, f.object))
    logger.debug("extracted %d actions", len(features))
    return learn_features([features], preset, rotation_model, scene, priors=priors)
