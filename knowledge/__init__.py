"""Manipulation knowledge: how and where objects are handled, learned from observation.

The domain core: trajectories, extraction of handling properties, classifiers,
Location Areas, Object Container and Functionality Map. Depends on numpy,
scikit-learn, hmmlearn and networkx only; scikit-learn and hmmlearn are imported
where a model is trained (``RotationClassifier.fit``, ``LocationAreaModel.fit``)
or a :class:`NotFittedError` is raised, not by loading a model, classifying or
learning online (``tests/test_import_cost.py``).
"""

from knowledge.errors import (
    ConfigurationError,
    KnowledgeError,
    RecordingError,
    TrajectoryError,
    UnknownNameError,
)
from knowledge.records.scene import ObjectSpec, Scene, Surface
from knowledge.records.segment import Segment
from knowledge.trajectories.recording import Recording, RecordingIssue, TrackedBody
from knowledge.trajectories.trajectory import Trajectory, check_trajectory

__all__ = [
    "ConfigurationError",
    "KnowledgeError",
    "NotFittedError",
    "ObjectSpec",
    "Recording",
    "RecordingError",
    "RecordingIssue",
    "Scene",
    "Segment",
    "Surface",
    "TrackedBody",
    "Trajectory",
    "TrajectoryError",
    "UnknownNameError",
    "check_trajectory",
]


def __getattr__(name: str):  # NotFittedError is made on first use: it imports scikit-learn
    if name == "NotFittedError":
        from knowledge.errors import NotFittedError
        return NotFittedError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
