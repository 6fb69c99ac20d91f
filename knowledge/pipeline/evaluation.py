"""The paper's experiment: leave-one-out evaluation against ground truth (Section III).

Given labelled actions (features measured by :func:`knowledge.pipeline.extraction.extract_features`
plus the truth), :func:`leave_one_out` reproduces the protocol behind the paper's
Table II (accuracy, true positive rate, true negative rate for rotation, pushed
object and arbitrary trajectory), Table III (acceleration classes per rotation
class and object) and the Location Area assignment rate:

* rotation: for each action, the codebook and both HMMs are trained on all
  other actions and the held-out one is classified;
* Location Areas: the areas are clustered from all other actions' start and end
  points, each area is named after the true place most of its points came from,
  and the held-out action's two points are assigned (an unassigned point or a
  wrongly named area is an error);
* pushed and arbitrary use fixed thresholds (nothing is trained), so the
  held-out classification is the plain one.

Positive classes: rotation = with rotation, pushed = pushed, arbitrary =
arbitrary movement, as the paper's rates imply.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.areas.batch import LocationAreaModel
from knowledge.features.orientation import PerObjectAngleScale
from knowledge.pipeline.analysis import location_area_points
from knowledge.pipeline.extraction import ActionFeatures
from knowledge.pipeline.presets import Preset
from knowledge.rotation.classifier import RotationClassifier

logger = logging.getLogger(__name__)

PROPERTIES = ("rotation", "pushed", "arbitrary", "location_area")

#: Table II of the paper: (accuracy, TPR, TNR) per (protocol, property); None = not given.
PAPER_TABLE_II: dict[tuple[str, str], tuple[float | None, float | None, float | None]] = {
    ("tracking", "rotation"): (0.800, 0.667, 0.933),
    ("tracking", "pushed"): (0.989, 1.000, 0.875),
    ("tracking", "arbitrary"): (0.944, 0.800, 0.963),
    ("tracking", "location_area"): (None, None, None),
    ("vision", "rotation"): (0.775, 0.938, 0.667),
    ("vision", "pushed"): (0.950, 0.875, 0.969),
    ("vision", "arbitrary"): (0.806, 1.000, 0.786),
    ("vision", "location_area"): (0.963, None, None),
}

#: Table III of the paper: per object, counts per acceleration class 1..3 as (no R, R).
PAPER_TABLE_III: dict[str, dict[str, list[tuple[int, int]]]] = {
    "tracking": {
        "milk": [(3, 3), (6, 3), (3, 0)],
        "spoon": [(3, 1), (3, 4), (4, 3)],
        "cup-handle": [(2, 4), (3, 8), (1, 0)],
        "cup-side": [(5, 2), (8, 1), (2, 0)],
        "vase": [(10, 4), (4, 0), (0, 0)],
    },
    "vision": {
        "object-1": [(1, 1), (0, 1), (2, 5)],
        "object-2": [(3, 0), (0, 0), (4, 3)],
        "object-3": [(2, 1), (1, 1), (1, 4)],
        "object-4": [(0, 2), (2, 2), (1, 3)],
    },
}


@dataclass(frozen=True)
class LabelledAction:
    """One action of an experiment with its ground truth.

    Attributes
    ----------
    features : ActionFeatures
    rotation, pushed, arbitrary : bool
        Truth of the three classified properties.
    start_place, end_place : str
        Names of the true places.
    """

    features: ActionFeatures
    rotation: bool
    pushed: bool
    arbitrary: bool
    start_place: str
    end_place: str

    @property
    def object(self) -> str:
        """Name of the manipulated object."""
        return self.features.object


@dataclass(frozen=True)
class BinaryScore:
    """Accuracy, true positive rate and true negative rate of a binary decision.

    Attributes
    ----------
    accuracy, tpr, tnr : float or None
        ``None`` where there are no positives (tpr) or negatives (tnr).
    n, n_positive : int
    """

    accuracy: float
    tpr: float | None
    tnr: float | None
    n: int
    n_positive: int


def binary_score(truth, predicted) -> BinaryScore:
    """Score predictions against truth.

    Parameters
    ----------
    truth, predicted : array_like of bool, shape (N,)
    """
    y = np.asarray(truth, dtype=bool)
    p = np.asarray(predicted, dtype=bool)
    if y.shape != p.shape or y.size == 0:
        raise ValueError(f"truth and prediction must have the same non-empty shape, got {y.shape} and {p.shape}")
    pos = y.sum()
    neg = (~y).sum()
    return BinaryScore(
        accuracy=float((y == p).mean()),
        tpr=float((p & y).sum() / pos) if pos else None,
        tnr=float((~p & ~y).sum() / neg) if neg else None,
        n=int(y.size),
        n_positive=int(pos),
    )


@dataclass
class EvaluationResult:
    """Outcome of :func:`leave_one_out`.

    Attributes
    ----------
    protocol, preset : str
    scores : dict of str to BinaryScore
        Per property of :data:`PROPERTIES` (``location_area``: accuracy only,
        over 2N points).
    predicted_rotation, predicted_pushed, predicted_arbitrary : ndarray of bool, shape (N,)
    location_correct : ndarray of bool, shape (2N,)
        Starts then ends.
    acceleration_table : dict of str to ndarray, shape (n_classes, 2)
        Per object, counts per acceleration class and predicted rotation (no R, R).
    """

    protocol: str
    preset: str
    scores: dict[str, BinaryScore]
    predicted_rotation: np.ndarray
    predicted_pushed: np.ndarray
    predicted_arbitrary: np.ndarray
    location_correct: np.ndarray
    acceleration_table: dict[str, np.ndarray]

    def rows(self) -> list[dict]:
        """One JSON-ready row per property with the paper's figures beside ours."""
        out = []
        for prop in PROPERTIES:
            s = self.scores[prop]
            pa, pt, pn = PAPER_TABLE_II.get((self.protocol, prop), (None, None, None))
            out.append({
                "protocol": self.protocol, "preset": self.preset, "property": prop,
                "accuracy": s.accuracy, "tpr": s.tpr, "tnr": s.tnr, "n": s.n,
                "paper_accuracy": pa, "paper_tpr": pt, "paper_tnr": pn,
            })
        return out


def _loo_rotation(examples: Sequence[LabelledAction], preset: Preset,
                  progress: Callable[[int], None] | None) -> np.ndarray:
    """Per action: train codebook and HMMs on all other actions, classify this one."""
    raw = [e.features.orientation_features for e in examples]
    truth = np.array([e.rotation for e in examples])
    objects = [e.object for e in examples]
    params = preset.orientation.classifier_params()
    pred = np.zeros(len(examples), dtype=bool)
    for i in range(len(examples)):
        train = [j for j in range(len(examples)) if j != i]
        train_seqs = [raw[j] for j in train]
        test_seq = [raw[i]]
        if preset.orientation.normalize_per_object:
            train_objects = [objects[j] for j in train]
            scale = PerObjectAngleScale().fit(train_seqs, train_objects)
            train_seqs = scale.transform(train_seqs, train_objects)
            test_seq = scale.transform(test_seq, [objects[i]])
        clf = RotationClassifier(**params).fit(train_seqs, truth[train])
        pred[i] = bool(clf.predict(test_seq)[0])
        if progress:
            progress(1)
    return pred


def _loo_location_areas(examples: Sequence[LabelledAction], preset: Preset) -> np.ndarray:
    feats = [e.features for e in examples]
    n = len(examples)
    points = location_area_points(feats)
    places = np.array([e.start_place for e in examples] + [e.end_place for e in examples])
    owner = np.concatenate([np.arange(n), np.arange(n)])
    correct = np.zeros(2 * n, dtype=bool)
    for i in range(n):
        train = owner != i
        model = LocationAreaModel(**preset.location_areas.model_params()).fit(points[train])
        train_labels = model.predict(points[train])
        names = {}
        for area in set(train_labels.tolist()) - {-1}:
            names[area] = Counter(places[train][train_labels == area].tolist()).most_common(1)[0][0]
        test_idx = np.flatnonzero(~train)
        test_labels = model.predict(points[test_idx])
        for k, lab in zip(test_idx, test_labels):
            correct[k] = lab != -1 and names.get(int(lab)) == places[k]
    return correct


def leave_one_out(examples: Sequence[LabelledAction], preset: Preset, protocol: str, *,
                  progress: Callable[[int], None] | None = None) -> EvaluationResult:
    """Run the paper's evaluation on labelled actions.

    Parameters
    ----------
    examples : sequence of LabelledAction
        Features must have been extracted with ``preset``.
    preset : Preset
    protocol : str
        Name used for the paper's figures (``"tracking"`` or ``"vision"``).
    progress : callable, optional
        Called with the number of finished folds (the rotation folds: N calls).

    Returns
    -------
    EvaluationResult
    """
    if len(examples) < 3:
        raise ValueError(f"leave-one-out needs at least 3 labelled actions, got {len(examples)}")
    pred_rot = _loo_rotation(examples, preset, progress)
    pred_push = np.array([e.features.support.mode == "push" for e in examples])
    pred_arb = np.array([e.features.path.path == "arbitrary" for e in examples])
    loc = _loo_location_areas(examples, preset)
    scores = {
        "rotation": binary_score([e.rotation for e in examples], pred_rot),
        "pushed": binary_score([e.pushed for e in examples], pred_push),
        "arbitrary": binary_score([e.arbitrary for e in examples], pred_arb),
        "location_area": BinaryScore(float(loc.mean()), None, None, int(loc.size), int(loc.size)),
    }
    acc = np.array([e.features.max_acceleration for e in examples])
    classes = AccelerationClasses(preset.acceleration.n_classes).fit(acc).predict(acc)
    table: dict[str, np.ndarray] = {}
    for e, c, r in zip(examples, classes, pred_rot):
        t = table.setdefault(e.object, np.zeros((preset.acceleration.n_classes, 2), dtype=int))
        t[c - 1, int(r)] += 1
    return EvaluationResult(protocol, preset.name, scores, pred_rot, pred_push, pred_arb, loc, table)


__all__ = [
    "PAPER_TABLE_II",
    "PAPER_TABLE_III",
    "BinaryScore",
    "EvaluationResult",
    "LabelledAction",
    "binary_score",
    "leave_one_out",
]
