"""Inputs several commands read: the rotation model, the scene's Atlas classes, recordings.

Heavy libraries (scikit-learn behind the rotation model, pandas and rosbags
behind the readers) are imported inside the function that needs them, so a
command that reads none of these inputs does not pay for them at start-up.
"""

from __future__ import annotations

import argparse
import difflib
import logging
from collections.abc import Sequence
from typing import TYPE_CHECKING

from knowledge.errors import ConfigurationError, RecordingError
from knowledge.records.scene import Scene

if TYPE_CHECKING:
    from atlas import Atlas
    from knowledge.pipeline.presets import Preset
    from knowledge.records.segment import Segment
    from knowledge.rotation.classifier import RotationClassifier
    from knowledge.trajectories.recording import Recording

logger = logging.getLogger(__name__)


def rotation_model(args: argparse.Namespace, preset: Preset) -> RotationClassifier:
    """The model of ``--rotation-model FILE``, else the preset's packaged one.

    Raises
    ------
    ConfigurationError
        The file is not a rotation model (not UTF-8 text, not JSON, wrong fields).
    """
    from knowledge.rotation.classifier import RotationClassifier  # scikit-learn

    path = getattr(args, "rotation_model", None)
    if path:
        try:
            return RotationClassifier.load(path)
        except UnicodeDecodeError as exc:
            raise ConfigurationError(f"{path}: expected a JSON rotation model, but the file is "
                                     f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return RotationClassifier.load_packaged(preset.rotation_model)


def scene_class_problems(scene: Scene, atlas: Atlas, source: str) -> list[RecordingError]:
    """One error per object whose scene-file class is no Atlas class.

    Parameters
    ----------
    scene : Scene
    atlas : Atlas
    source : str
        The scene file, named by each error.

    Returns
    -------
    list of RecordingError
        Each naming the file, the key path and the nearest known classes.
    """
    problems = []
    for name, spec in scene.objects.items():
        if spec.class_name is not None and spec.class_name not in atlas:
            near = difflib.get_close_matches(spec.class_name, list(atlas.names()), n=3)
            hint = f" (did you mean {', '.join(near)}?)" if near else \
                " (add it to a folder on $KNOWLEDGE_ATLAS_PATH; `knowledge atlas list` shows the known ones)"
            problems.append(RecordingError(
                f"objects.{name}.class: {spec.class_name!r} is no Atlas class{hint}", source=source))
    return problems


def check_scene_classes(scene: Scene, atlas: Atlas, source: str) -> None:
    """Every class the scene file names must be an Atlas class (``replay``).

    Raises
    ------
    RecordingError
        The first of :func:`scene_class_problems`.
    """
    problems = scene_class_problems(scene, atlas, source)
    if problems:
        raise problems[0]


def warn_scene_classes(scene: Scene, atlas: Atlas, source: str) -> None:
    """Log each of :func:`scene_class_problems` as a warning and go on (``analyze``)."""
    for problem in scene_class_problems(scene, atlas, source):
        logger.warning("%s", problem)


def read_recordings(paths: Sequence[str], strict: bool) -> list[Recording]:
    """Read CSV logs and ROS bags; each skipped record is logged at INFO level.

    Raises
    ------
    RecordingError
        A recording cannot be read (or, with ``strict``, has a bad record).
    """
    from integration.readers import read_recording  # pandas, rosbags

    recordings = []
    for path in paths:
        rec = read_recording(path, strict=strict)
        for issue in rec.issues:  # the reader already warned with a summary
            logger.info("skipped %s", issue)
        recordings.append(rec)
    return recordings


def segments_of(recordings: Sequence[Recording], scene: Scene, preset: Preset) -> list[Segment]:
    """Every action of the recordings, recording after recording."""
    from knowledge.segmentation import segment_recording

    segments = []
    for rec in recordings:
        segments.extend(segment_recording(rec, scene, preset.segmentation))
    return segments
