"""Replay recordings into the Working Memory (``knowledge replay``).

Steps:

1. Every recording is identified by the SHA-256 digest of its content
   (:func:`content_digest`; a ROS 2 bag folder by the digests of its files).
   A recording the scene already holds completely is not even read again.
2. The others are read, segmented, measured and classified -- all of them,
   before anything is written, so a bad recording fails the replay with a clear
   error and the store untouched.
3. Each recording is registered with its number of actions; its actions get
   indices in the learning order (by release time, then object).
4. The actions of all recordings are fed in the one learning order
   (:func:`knowledge.pipeline.learning.learning_order`), ``batch_size`` per
   transaction (1 by default: one action, one transaction). An action the
   recording's progress already covers is skipped, so a replay that was
   interrupted resumes where it stopped when run again.

:func:`analyze_recordings` (``knowledge analyze``) runs steps 2 and 4 without a
store: it learns what a replay into a new scene learns
(:mod:`knowledge.pipeline.learning`).
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from atlas import Atlas
from integration.readers import read_recording
from knowledge.errors import RecordingError
from knowledge.pipeline.analysis import Analysis, classify_actions, learn_features
from knowledge.pipeline.extraction import ActionFeatures, extract_features_batch
from knowledge.pipeline.learning import learning_order
from knowledge.pipeline.presets import Preset
from knowledge.records.scene import Scene
from knowledge.rotation.classifier import RotationClassifier
from knowledge.segmentation import segment_recording

if TYPE_CHECKING:
    from integration.novelty import NoveltyTransfer
    from working_memory.store import LearnedAction, ObservedAction, WorkingMemory

logger = logging.getLogger(__name__)

_CHUNK = 1 << 20


def _file_digest(path: Path) -> bytes:
    h = hashlib.sha256()
    with path.open("rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.digest()


def content_digest(path: str | Path) -> str:
    """SHA-256 (hex) of a recording's content, independent of its name and location.

    A file: the digest of its bytes. A folder (ROS 2 bag): the digest of the
    sorted relative paths and digests of the files in it.

    Raises
    ------
    RecordingError
        The path does not exist or cannot be read.
    """
    p = Path(path)
    try:
        if p.is_dir():
            h = hashlib.sha256(b"folder\0")
            for f in sorted(q for q in p.rglob("*") if q.is_file()):
                h.update(f.relative_to(p).as_posix().encode() + b"\0" + _file_digest(f))
            return h.hexdigest()
        return _file_digest(p).hex()
    except FileNotFoundError:
        raise RecordingError("no such file or directory", source=str(path)) from None
    except OSError as exc:
        raise RecordingError(f"cannot read: {exc.strerror or exc}", source=str(path)) from None


@dataclass
class PlannedRecording:
    """A recording to replay: its identity and its classified actions in learning order."""

    source: str
    digest: str
    format: str
    t_start: float | None
    t_end: float | None
    actions: list[ObservedAction] = field(default_factory=list)
    recording_id: int | None = None


@dataclass
class ReplaySummary:
    """What a replay did.

    Attributes
    ----------
    learned : list of LearnedAction
        Actions learned now, in the order they were fed.
    already_in_memory : list of str
        Recordings skipped because the scene holds them completely.
    resumed : list of str
        Recordings that were partly in memory.
    revision : int
        The scene's head revision afterwards.
    transfer : NoveltyTransfer or None
        What the first look at a new scene found (and whether it was seeded,
        :func:`integration.novelty.seed_new_scene`).
    """

    learned: list[LearnedAction] = field(default_factory=list)
    already_in_memory: list[str] = field(default_factory=list)
    resumed: list[str] = field(default_factory=list)
    revision: int = 0
    transfer: NoveltyTransfer | None = None


def _format_of(path: Path) -> str:
    return "rosbag2" if path.is_dir() else (path.suffix.lower().lstrip(".") or "unknown")


def measure_recordings(paths: Sequence[str], scene: Scene, preset: Preset,
                       memory: WorkingMemory | None = None, *, strict: bool = False
                       ) -> tuple[list[PlannedRecording], list[list[ActionFeatures]], list[str]]:
    """Read, segment and measure the recordings the scene does not hold completely.

    A recording given twice (the same content) is read once. ``memory``
    ``None`` (no database, or ``analyze``) holds nothing.

    Returns
    -------
    planned : list of PlannedRecording
        Without actions yet (``recording_id`` unset).
    features : list of list of ActionFeatures
        Per planned recording, its actions in learning order (by release
        time ``t_end``, then object; see
        :func:`~knowledge.pipeline.learning.learning_order`).
    complete : list of str
        Paths skipped because their content is completely in memory already.

    Raises
    ------
    RecordingError
        A recording cannot be read (nothing has been written).
    """
    planned: list[PlannedRecording] = []
    features: list[list[ActionFeatures]] = []
    complete: list[str] = []
    seen: dict[str, str] = {}
    for path in paths:
        digest = content_digest(path)
        if digest in seen:
            logger.warning("%s has the same content as %s: read once", path, seen[digest])
            continue
        seen[digest] = path
        status = memory.recording(scene.name, digest) if memory is not None else None
        if status is not None and status.complete:
            logger.info("%s is already in the memory of scene %s: nothing to add", path, scene.name)
            complete.append(path)
            continue
        rec = read_recording(path, strict=strict)
        times = [float(b.trajectory.t[i]) for b in rec.bodies.values() if len(b.trajectory.t)
                 for i in (0, -1)]
        planned.append(PlannedRecording(str(path), digest, _format_of(Path(path)),
                                        min(times) if times else None,
                                        max(times) if times else None))
        segments = segment_recording(rec, scene, preset.segmentation)
        feats = extract_features_batch(segments, preset, scene)
        # indices in the learning order: by release, then object (the store takes a
        # recording's actions in index order)
        feats.sort(key=lambda f: (f.segment.t_end, f.object))
        features.append(feats)
    return planned, features, complete


def plan_recordings(paths: Sequence[str], scene: Scene, preset: Preset,
                    rotation_model: RotationClassifier, memory: WorkingMemory | None, *,
                    strict: bool = False) -> tuple[list[PlannedRecording], list[str]]:
    """Read, segment, measure and classify the recordings the scene does not hold completely.

    The actions of all recordings read together are classified together
    (:func:`knowledge.pipeline.analysis.classify_actions`), as ``analyze`` does.

    Returns
    -------
    planned : list of PlannedRecording
        With ``actions`` in learning order (``recording_id`` still unset).
    complete : list of str
        Paths skipped because their content is completely in memory already.

    Raises
    ------
    RecordingError
        A recording cannot be read (nothing has been written).
    """
    from working_memory.store import ObservedAction  # the store is imported where it is used

    planned, features, complete = measure_recordings(paths, scene, preset, memory, strict=strict)
    records = classify_actions([f for feats in features for f in feats], preset, rotation_model)
    i = 0
    for pr, feats in zip(planned, features, strict=True):
        for index, f in enumerate(feats):
            pr.actions.append(ObservedAction(-1, index, records[i], f.segment.trajectory))
            i += 1
    return planned, complete


def analyze_recordings(paths: Sequence[str], scene: Scene, preset: Preset,
                       rotation_model: RotationClassifier, *, atlas: Atlas | None = None,
                       strict: bool = False) -> Analysis:
    """``knowledge analyze``: what ``replay`` would learn into a new scene, held in process.

    The same reading, measuring, classification, learning order, registration
    and learning as :func:`replay` into a scene that does not exist yet
    (:mod:`knowledge.pipeline.learning`), without a store.

    Parameters
    ----------
    paths : sequence of str
        CSV logs and ROS bags.
    scene : Scene
    preset, rotation_model
        How actions are measured and classified.
    atlas : Atlas, optional
        Registers objects with their class's priors, as the Working Memory does;
        ``None``: containers hold evidence only.
    strict : bool
        Reject a recording with any bad record.

    Returns
    -------
    Analysis
    """
    _, features, _ = measure_recordings(paths, scene, preset, None, strict=strict)
    priors = atlas.registration_prior if atlas is not None else None
    return learn_features(features, preset, rotation_model, scene, priors=priors)


def _batches(items: list[ObservedAction], size: int) -> Iterator[list[ObservedAction]]:
    for start in range(0, len(items), size):
        yield items[start:start + size]


def replay(paths: Sequence[str], scene: Scene, preset: Preset, rotation_model: RotationClassifier,
           memory: WorkingMemory, *, strict: bool = False, batch_size: int = 1,
           on_learned: Callable[[LearnedAction], None] | None = None,
           on_progress: Callable[[int, int], None] | None = None, transfer: bool = True,
           on_transfer: Callable[[NoveltyTransfer], None] | None = None) -> ReplaySummary:
    """Feed the actions of recordings into a scene's memory in the one learning order.

    Parameters
    ----------
    paths : sequence of str
        CSV logs and ROS bags.
    scene : Scene
        Created in the memory when it is new.
    preset, rotation_model
        How actions are measured and classified.
    memory : WorkingMemory
    strict : bool
        Reject a recording with any bad record.
    batch_size : int
        Actions per transaction (>= 1).
    on_learned : callable, optional
        Called with each :class:`LearnedAction` as soon as its transaction committed.
    on_progress : callable, optional
        Called with ``(done, total)`` after each batch.
    transfer : bool
        A scene new to the memory is first seeded from the most similar scene
        in memory when its layout matches (:func:`integration.novelty.open_scene`).
    on_transfer : callable, optional
        Called with what that look found, before anything is learned.

    Returns
    -------
    ReplaySummary
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    planned, complete = plan_recordings(paths, scene, preset, rotation_model, memory, strict=strict)
    return learn_planned(planned, complete, scene, preset, memory, batch_size=batch_size,
                         on_learned=on_learned, on_progress=on_progress, transfer=transfer,
                         on_transfer=on_transfer)


def learn_planned(planned: Sequence[PlannedRecording], complete: Sequence[str], scene: Scene,
                  preset: Preset, memory: WorkingMemory, *, batch_size: int = 1,
                  on_learned: Callable[[LearnedAction], None] | None = None,
                  on_progress: Callable[[int, int], None] | None = None, transfer: bool = True,
                  on_transfer: Callable[[NoveltyTransfer], None] | None = None) -> ReplaySummary:
    """The writing half of :func:`replay`: register the planned recordings, feed their actions.

    Parameters are those of :func:`replay`; ``planned`` and ``complete`` come
    from :func:`plan_recordings`.
    """
    from integration.novelty import open_scene

    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    # only once every recording has been read: a new scene seeded first
    found = open_scene(scene, preset, memory, transfer=transfer, on_transfer=on_transfer)
    summary = ReplaySummary(already_in_memory=list(complete), transfer=found)
    from working_memory.store import ObservedAction

    todo: list[tuple[tuple, ObservedAction]] = []
    for position, pr in enumerate(planned):
        status = memory.add_recording(scene.name, pr.digest, source=pr.source, format=pr.format,
                                      n_actions=len(pr.actions), t_start=pr.t_start, t_end=pr.t_end)
        pr.recording_id = status.id
        if status.actions_done:
            logger.info("%s: resuming after %d of %d actions", pr.source, status.actions_done,
                        len(pr.actions))
            summary.resumed.append(pr.source)
        todo.extend((learning_order(a.record, position, a.index),
                     ObservedAction(status.id, a.index, a.record, a.trajectory))
                    for a in pr.actions[status.actions_done:])
    todo.sort(key=lambda item: item[0])
    feed = [a for _, a in todo]
    done = 0
    for batch in _batches(feed, batch_size):
        for learned in memory.learn(scene.name, batch):
            if not learned.skipped:
                summary.learned.append(learned)
                if on_learned is not None:
                    on_learned(learned)
        done += len(batch)
        if on_progress is not None:
            on_progress(done, len(feed))
    summary.revision = memory.scene_info(scene.name)["revision"]
    return summary
