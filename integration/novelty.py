"""Novelty triggers transfer (issue 10, section 2): a new scene seeded from the most similar one.

A scene the memory has never seen is itself a surprise. Before the first
``replay`` or ``monitor`` of a new scene learns anything, :func:`seed_new_scene`
looks for the scene in memory whose layout matches the new one best
(:meth:`working_memory.store.WorkingMemory.most_similar_scene`, the matching of
``knowledge transfer``) and, when its match score reaches the threshold
(``TransferParams.min_match_score``), seeds the new scene from it
(:meth:`~working_memory.store.WorkingMemory.transfer`): its first actions are
then predicted from the transferred map, and surprises there are judged
against it. Both commands call it at the same place of the one learning path
(right before the scene is created in the memory), so replay and the monitor
learn the same.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from knowledge.pipeline.presets import Preset
    from knowledge.records.scene import Scene
    from knowledge.transfer.params import TransferParams
    from knowledge.transfer.scene_transfer import TransferResult
    from working_memory.store import WorkingMemory

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class NoveltyTransfer:
    """What the first look at a new scene found.

    Attributes
    ----------
    scene : str
        The new scene.
    source : str
        The most similar scene in memory.
    score : float
        Its match score.
    threshold : float
        The score a transfer needs.
    result : TransferResult or None
        The transfer, ``None`` when the score was below the threshold.
    """

    scene: str
    source: str
    score: float
    threshold: float
    result: TransferResult | None = None

    @property
    def transferred(self) -> bool:
        """Whether the new scene was seeded."""
        return self.result is not None

    def to_json_dict(self) -> dict[str, Any]:
        """The ``--json`` line's ``transfer`` object.

        Keys: ``scene``, ``source``, ``score``, ``threshold``, ``transferred``
        and, when transferred, ``areas`` and ``edges`` (how many came along).
        """
        out: dict[str, Any] = {"scene": self.scene, "source": self.source,
                               "score": float(self.score), "threshold": float(self.threshold),
                               "transferred": self.transferred}
        if self.result is not None:
            out["areas"] = len(self.result.areas)
            out["edges"] = int(self.result.edges_transferred)
        return out

    def text(self) -> str:
        """One line for stderr."""
        if self.result is None:
            return (f"scene {self.scene} is new; the most similar scene in memory, {self.source}, "
                    f"matches with score {self.score:.2f} < {self.threshold:.2f}: nothing "
                    f"transferred")
        return (f"scene {self.scene} is new: seeded from {self.source} (match score "
                f"{self.score:.2f} >= {self.threshold:.2f}; {len(self.result.areas)} Location "
                f"Areas and {int(self.result.edges_transferred)} map edges came along)")


def seed_new_scene(scene: Scene, preset: Preset, memory: WorkingMemory, *,
                   params: TransferParams | None = None) -> NoveltyTransfer | None:
    """Seed a scene the memory has never seen from its most similar scene, above the threshold.

    Parameters
    ----------
    scene : Scene
    preset : Preset
        The new scene's preset (its ``transfer`` parameters unless ``params``).
    memory : WorkingMemory
    params : TransferParams, optional

    Returns
    -------
    NoveltyTransfer or None
        ``None`` when the scene is already in memory or no other scene with
        surfaces is; else what was found (and done).
    """
    from knowledge.errors import TransferRefusedError
    from working_memory.transfer import transfer_params

    if scene.name in memory.scene_names():
        return None
    if params is None:
        params = transfer_params(preset)
    best = memory.most_similar_scene(scene, params=params)
    if best is None:
        logger.info("scene %s is new and the memory holds no other scene: nothing to transfer",
                    scene.name)
        return None
    source, match = best
    threshold = float(params.min_match_score)
    found = NoveltyTransfer(scene.name, source, float(match.score), threshold)
    if match.score < threshold:
        return found
    try:
        result = memory.transfer(source, scene, preset=preset, params=params)
    except TransferRefusedError as exc:  # the transfer's own check (the same threshold)
        logger.info("scene %s: %s", scene.name, exc)
        return found
    return NoveltyTransfer(scene.name, source, float(result.match.score), threshold, result)


def open_scene(scene: Scene, preset: Preset, memory: WorkingMemory, *, transfer: bool = True,
               on_transfer: Callable[[NoveltyTransfer], None] | None = None) -> NoveltyTransfer | None:
    """Create the scene in the memory (or check it), seeding a new one first: the one place both learners start.

    ``replay`` and ``monitor`` call this right before they learn, so a new
    scene is seeded alike by both.

    Parameters
    ----------
    scene : Scene
    preset : Preset
    memory : WorkingMemory
    transfer : bool
        Look for a similar scene when ``scene`` is new (``--no-transfer``: no).
    on_transfer : callable, optional
        Called with what the look found (before anything is learned).

    Returns
    -------
    NoveltyTransfer or None
        See :func:`seed_new_scene` (``None`` also with ``transfer=False``).
    """
    found = seed_new_scene(scene, preset, memory) if transfer else None
    if found is not None and on_transfer is not None:
        on_transfer(found)
    memory.create_scene(scene, preset.name)
    return found
