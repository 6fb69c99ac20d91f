"""Segmentation of a whole recording: per object, the method its evidence allows.

The paper (Section II-C-2-a) splits the trajectories into single sequences: "a
sequence starts as soon as the human grasps the object" and ends "when the hand
and the object are not in contact any more". A log says so in one of three ways,
tried in this order by :func:`segment_body`:

1. ``"grasped"`` -- the log's grasp flag
   (:func:`~knowledge.segmentation.grasp_flag.segment_by_grasp_flag`);
2. ``"hands"`` -- tracked hands: the object is held while a hand and the object
   move together rigidly, whatever the distance of their markers
   (:func:`~knowledge.segmentation.hands.segment_by_hands`);
3. ``"motion"`` -- the object's own motion, rest -> motion -> rest
   (:func:`~knowledge.segmentation.motion.segment_by_motion`).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import replace

from knowledge.records.scene import Scene, Surface
from knowledge.records.segment import Segment
from knowledge.segmentation.grasp_flag import segment_by_grasp_flag
from knowledge.segmentation.hands import segment_by_hands
from knowledge.segmentation.motion import segment_by_motion
from knowledge.segmentation.params import SegmentationParams, resolve_params
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory

logger = logging.getLogger(__name__)

__all__ = ["segment_body", "segment_recording"]


def segment_body(body: TrackedBody, hands: Sequence[Trajectory] = (),
                 params: SegmentationParams | None = None,
                 surfaces: Sequence[Surface] = ()) -> list[Segment]:
    """Segment one object by the best evidence it has.

    The grasp flag when ``body.grasped`` is set; else the tracked ``hands`` when
    any are given; else the object's own motion. Each segment carries the grasp
    type the recording names most often during it (``body.grasp_type``).

    Parameters
    ----------
    body : TrackedBody
        The object.
    hands : sequence of Trajectory
        Tracked hands (world frame, metres); may be empty.
    params : SegmentationParams, optional
    surfaces : sequence of Surface
        The scene's support surfaces: the object's motion goes on across a
        rest in mid-air (:func:`~knowledge.segmentation.motion.segment_by_motion`).

    Returns
    -------
    list of Segment
        In time order.
    """
    if body.grasped is not None:
        found = segment_by_grasp_flag(body, params)
    elif hands:
        found = segment_by_hands(body, hands, params, surfaces)
    else:
        found = segment_by_motion(body, params, surfaces)
    if body.grasp_type is not None:
        found = [replace(s, grasp=body.grasp_during(s.start, s.stop)) for s in found]
    return found


def segment_recording(recording: Recording, scene: Scene | None = None,
                      params: SegmentationParams | None = None) -> list[Segment]:
    """All actions of all objects of a recording, sorted by start time.

    Parameters
    ----------
    recording : Recording
    scene : Scene, optional
        Says which bodies are objects (:meth:`Scene.is_object`; hands never are)
        and names the tracked hands. Without a scene every body is an object and
        no hand is known.
    params : SegmentationParams, optional

    Returns
    -------
    list of Segment
        Sorted by ``t_start`` (then object name). Per object, the method is the
        grasp flag when the body has one; else the scene's hands present in the
        recording; else the object's motion (across rests in mid-air above the
        scene's surfaces).
    """
    p = resolve_params(params)
    scene = scene if scene is not None else Scene()
    hands = []
    for name in scene.hands:
        hb = recording.bodies.get(name)
        if hb is not None:
            h = hb.trajectory
            if h.name != name:
                h = Trajectory.trusted(h.t, h.position, h.orientation, name)
            hands.append(h)
    segments: list[Segment] = []
    for name, body in recording.bodies.items():
        if not scene.is_object(name):
            continue
        found = segment_body(body, hands, p, scene.surfaces)
        logger.debug("%s: %d action(s) by %s", name, len(found),
                     found[0].method if found else "-")
        segments.extend(found)
    segments.sort(key=lambda s: (s.t_start, s.object))
    return segments
