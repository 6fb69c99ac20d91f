"""The paper's experiment: leave-one-out evaluation against ground truth (Section III).

Given labelled actions (features measured by :func:`knowledge.pipeline.extraction.extract_features`
plus the truth), :func:`leave_one_out` reproduces the protocol behind the paper's
Table II (accuracy, true positive rate, true negative rate for rotation, pushed
object and arbitrary trajectory), Table III (acceleration classes per rotation
class and object) and the Location Area assignment rate:

* rotation: for each action, the codebook and both HMMs are trained on all
  other actions (the training ``knowledge train-rotation`` runs) and the
  held-out one is classified;
* Location Areas: all other actions are learned by the one learner that every
  command uses (:class:`~knowledge.pipeline.learning.SceneLearner`: online
  areas, fusion and splits, as ``replay`` learns them), each area is named after
  the true place most of its points came from, and the held-out action's two
  points are assigned (an unassigned point or a wrongly named area is an error);
* Table III: all actions, with their held-out rotation class, are learned by
  the same learner and its Object Containers' acceleration tables are printed;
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

from knowledge.pipeline.analysis import (
    fit_rotation_scale,
    record_of,
    rotation_sequences,
    train_rotation_classifier,
)
from knowledge.pipeline.extraction import ActionFeatures
from knowledge.pipeline.learning import SceneLearner
from knowledge.pipeline.presets import Preset
from knowledge.records.scene import Scene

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
    """Per action: train codebook and HMMs on all other actions, classify this one.

    The training is :func:`~knowledge.pipeline.analysis.train_rotation_classifier`
    (what ``knowledge train-rotation`` runs); with a normalising preset the
    per-object scale is fitted on the training actions and applied to the
    held-out one.
    """
    features = [e.features for e in examples]
    truth = np.array([e.rotation for e in examples])
    pred = np.zeros(len(examples), dtype=bool)
    for i in range(len(examples)):
        train = [features[j] for j in range(len(examples)) if j != i]
        scale = fit_rotation_scale(train, preset)
        clf = train_rotation_classifier(train, np.delete(truth, i), preset, scale)
        pred[i] = bool(clf.predict(rotation_sequences([features[i]], preset, scale))[0])
        if progress:
            progress(1)
    return pred


def _learned(examples: Sequence[LabelledAction], rotation: np.ndarray, preset: Preset,
             skip: int | None = None) -> SceneLearner:
    """The one learner (:mod:`knowledge.pipeline.learning`) over the examples in protocol order.

    Each demonstration is a recording of its own, so the learning order is the
    protocol's; ``skip`` leaves one example out.
    """
    learner = SceneLearner(Scene(name="evaluation"), preset)
    learner.learn_all([record_of(e.features, bool(rotation[i])) for i, e in enumerate(examples)
                       if i != skip])
    return learner


def _loo_location_areas(examples: Sequence[LabelledAction], preset: Preset,
                        rotation: np.ndarray) -> np.ndarray:
    """Per action: learn all other actions, assign this one's start and end to the areas.

    Each learned area is named after the true place most of its learned points
    came from; a held-out point in no area, or in an area named after another
    place, is an error.
    """
    n = len(examples)
    correct = np.zeros(2 * n, dtype=bool)
    for i in range(n):
        learner = _learned(examples, rotation, preset, skip=i)
        k = learner.knowledge
        votes: dict[str, Counter] = {}
        others = [e for j, e in enumerate(examples) if j != i]
        for e, r in zip(others, learner.history.records(), strict=True):
            for area, place in ((r.start_area, e.start_place), (r.end_area, e.end_place)):
                area = k.current_area(area)
                if area is not None:
                    votes.setdefault(area, Counter())[place] += 1
        names = {a: c.most_common(1)[0][0] for a, c in votes.items()}
        e = examples[i]
        for slot, point, place in ((i, e.features.start_position, e.start_place),
                                   (n + i, e.features.end_position, e.end_place)):
            area = k.areas.assign(np.asarray(point, dtype=float))
            correct[slot] = area is not None and names.get(area) == place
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
    loc = _loo_location_areas(examples, preset, pred_rot)
    scores = {
        "rotation": binary_score([e.rotation for e in examples], pred_rot),
        "pushed": binary_score([e.pushed for e in examples], pred_push),
        "arbitrary": binary_score([e.arbitrary for e in examples], pred_arb),
        "location_area": BinaryScore(float(loc.mean()), None, None, int(loc.size), int(loc.size)),
    }
    containers = _learned(examples, pred_rot, preset).knowledge.containers
    table = {name: c.acceleration_table() for name, c in containers.items()}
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
