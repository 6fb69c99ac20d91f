"""From segments to learned knowledge: classification over a batch of actions.

:func:`analyze_segments` runs the whole of Section II-C on a set of segments:
per-action extraction (:mod:`knowledge.pipeline.extraction`), then the decisions that
need several actions or a trained model: the rotation class (HMMs), the
acceleration classes (equal-count boundaries), the Location Areas (clustering
of start and end points, fusion, assignment), and finally the Object
Containers and the Functionality Map.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, replace

import networkx as nx
import numpy as np

from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.areas.batch import LocationAreaModel, assign_areas, learn_location_areas
from knowledge.features.orientation import PerObjectAngleScale
from knowledge.maps.functionality_map import build_functionality_map
from knowledge.maps.object_container import ObjectContainer, build_containers
from knowledge.pipeline.extraction import ActionFeatures, extract_features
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
    objects = [f.object for f in features]
    if scale is None:
        scale = PerObjectAngleScale().fit(seqs, objects)
    return scale.transform(seqs, objects)


def train_rotation_classifier(features: Sequence[ActionFeatures], rotation: Sequence[bool],
                              preset: Preset) -> RotationClassifier:
    """Train the two HMMs of the rotation classification on labelled actions.

    Parameters
    ----------
    features : sequence of ActionFeatures, length N
    rotation : sequence of bool, length N
        Ground truth: the action tilted the object.
    preset : Preset

    Returns
    -------
    RotationClassifier
        Fitted.
    """
    seqs = rotation_sequences(features, preset)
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
    """Everything learned from one batch of actions.

    Attributes
    ----------
    records : list of ActionRecord
        One per action, in time order.
    features : list of ActionFeatures
        The measurements behind each record.
    areas : LocationAreaModel
    acceleration_classes : AccelerationClasses
    containers : dict of str to ObjectContainer
        Per object.
    graph : networkx.MultiDiGraph
        The scene's Functionality Map.
    """

    records: list[ActionRecord]
    features: list[ActionFeatures]
    areas: LocationAreaModel
    acceleration_classes: AccelerationClasses
    containers: dict[str, ObjectContainer]
    graph: nx.MultiDiGraph


def classify_actions(features: Sequence[ActionFeatures], preset: Preset,
                     rotation_model: RotationClassifier) -> list[ActionRecord]:
    """The per-action decisions: one record per measured action, in the given order.

    Decides mode, path and rotation (the rotation HMMs run on every action's
    feature sequence; with a per-object normalising preset the scale is fitted
    over ``features``). Location Areas and acceleration classes need several
    actions or a memory and are left unset (``None``): see
    :func:`classify_features` for a batch, :class:`knowledge.maps.scene_knowledge.SceneKnowledge`
    for learning one action at a time.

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
    return [ActionRecord(
        object=f.object,
        class_name=f.class_name,
        t_start=f.segment.t_start,
        t_end=f.segment.t_end,
        mode=f.support.mode,
        path=f.path.path,
        rotation=bool(rotation[i]),
        max_acceleration=f.max_acceleration,
        pickup_speed=f.pickup_speed,
        start_position=tuple(float(v) for v in f.start_position),
        end_position=tuple(float(v) for v in f.end_position),
        grasp=f.grasp,
    ) for i, f in enumerate(features)]


def classify_features(features: Sequence[ActionFeatures], preset: Preset,
                      rotation_model: RotationClassifier, *, scene: Scene | None = None,
                      areas: LocationAreaModel | None = None,
                      acceleration_classes: AccelerationClasses | None = None) -> Analysis:
    """Decide the learned properties of measured actions and build the knowledge.

    Parameters
    ----------
    features : sequence of ActionFeatures
    preset : Preset
    rotation_model : RotationClassifier
        Fitted.
    scene : Scene, optional
        Names the Functionality Map.
    areas : LocationAreaModel, optional
        Fitted areas to assign to; fitted on these actions' start and end points
        when ``None``.
    acceleration_classes : AccelerationClasses, optional
        Fitted classes; fitted on these actions when ``None``.

    Returns
    -------
    Analysis
    """
    scene = scene if scene is not None else Scene()
    features = sorted(features, key=lambda f: (f.segment.t_start, f.object))
    n = len(features)
    records = classify_actions(features, preset, rotation_model)
    acc = np.array([f.max_acceleration for f in features])
    if acceleration_classes is None:
        acceleration_classes = AccelerationClasses(preset.acceleration.n_classes)
        if n:
            acceleration_classes.fit(acc)
    acc_class = acceleration_classes.predict(acc) if n else np.zeros(0, int)
    records = [replace(r, acceleration_class=int(c)) for r, c in zip(records, acc_class, strict=True)]
    if areas is None:
        areas, records = learn_location_areas(
            records, LocationAreaModel(**preset.location_areas.model_params()), fuse=True)
    else:
        records = assign_areas(areas, records)
    containers = build_containers(records,
                                  n_acceleration_classes=preset.acceleration.n_classes)
    graph = build_functionality_map(scene.name, areas.areas_, records, containers)
    return Analysis(records, list(features), areas, acceleration_classes, containers, graph)


def analyze_segments(segments: Sequence[Segment], preset: Preset, rotation_model: RotationClassifier,
                     scene: Scene | None = None) -> Analysis:
    """Extract, classify and build knowledge from a batch of segments.

    Parameters
    ----------
    segments : sequence of Segment
    preset : Preset
    rotation_model : RotationClassifier
        Fitted (see :meth:`RotationClassifier.load_packaged`).
    scene : Scene, optional

    Returns
    -------
    Analysis
    """
    features = [extract_features(s, preset, scene) for s in segments]
    logger.debug("extracted %d actions", len(features))
    return classify_features(features, preset, rotation_model, scene=scene)
