"""The paper's experiment on generated demonstrations (``knowledge evaluate``).

Turns a :class:`~integration.demonstrations.Protocol` into labelled actions
(each demonstration cut at its true grasp and release, as the paper's
sequences were) and runs :func:`knowledge.pipeline.evaluation.leave_one_out`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from integration.demonstrations import Demonstration, Protocol, tracking_protocol, vision_protocol
from knowledge.pipeline.evaluation import EvaluationResult, LabelledAction, leave_one_out
from knowledge.pipeline.extraction import extract_features_batch
from knowledge.pipeline.presets import Preset
from knowledge.records.scene import ObjectSpec, Scene
from knowledge.records.segment import Segment

PROTOCOLS: dict[str, Callable[[int], Protocol]] = {
    "tracking": tracking_protocol,
    "vision": vision_protocol,
}


def paper_preset_name(protocol: str) -> str:
    """The paper preset that holds the parameters of a protocol."""
    return f"paper-{protocol}"


def demonstration_segment(demo: Demonstration) -> Segment:
    """The demonstration as one action, cut at its true grasp and release."""
    t = demo.trajectory.t
    start = int(np.searchsorted(t, demo.grasp_start, side="left"))
    stop = int(np.searchsorted(t, demo.grasp_end, side="right"))
    start = min(start, len(t) - 2)
    stop = max(stop, start + 2)
    return Segment(demo.object, demo.trajectory, start, stop, "grasped")


def protocol_scene(protocol: Protocol) -> Scene:
    """The protocol's scene with each object's class and grasp filled in."""
    objects = {}
    for d in protocol.demonstrations:
        objects.setdefault(d.object, ObjectSpec(d.class_name, d.grasp))
    s = protocol.scene
    return Scene(name=s.name, gravity=s.gravity, surfaces=s.surfaces, objects=objects, hands=s.hands)


def labelled_actions(protocol: Protocol, preset: Preset,
                     progress: Callable[[int], None] | None = None) -> list[LabelledAction]:
    """Extract every demonstration of a protocol with ``preset`` and attach its truth."""
    scene = protocol_scene(protocol)
    demos = protocol.demonstrations
    features = extract_features_batch([demonstration_segment(d) for d in demos], preset, scene)
    if progress:
        progress(len(demos))
    return [LabelledAction(f, rotation=d.rotation, pushed=d.mode == "push",
                           arbitrary=d.path == "arbitrary",
                           start_place=d.start_place, end_place=d.end_place)
            for d, f in zip(demos, features, strict=True)]


def evaluate_protocol(protocol: Protocol, preset: Preset,
                      progress: Callable[[int], None] | None = None) -> EvaluationResult:
    """Run the leave-one-out evaluation on a generated protocol with ``preset``.

    ``progress`` is called with the number of demonstrations extracted, then once per fold.
    """
    examples = labelled_actions(protocol, preset, progress)
    return leave_one_out(examples, preset, protocol.name, progress=progress)
