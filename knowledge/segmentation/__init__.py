"""Segmentation: a tracked body's log cut into actions (grasp .. release).

Three ways, chosen per object by what the recording has: the log's ``grasped``
flag, tracked hands (scene ``hands:``), or the object's own motion.

Modules: :mod:`~knowledge.segmentation.params` (:class:`SegmentationParams`),
:mod:`~knowledge.segmentation.smoothing` (the smoothed positions, velocities
and speeds all methods share), :mod:`~knowledge.segmentation.runs` (runs of
samples: finding, bridging, splitting, the duration / excursion tests),
:mod:`~knowledge.segmentation.grasp_flag`, :mod:`~knowledge.segmentation.hands`
and :mod:`~knowledge.segmentation.motion` (the three methods) and
:mod:`~knowledge.segmentation.recording` (per object the method its evidence
allows, and a whole recording).
"""

from knowledge.segmentation.grasp_flag import segment_by_grasp_flag
from knowledge.segmentation.hands import segment_by_hands
from knowledge.segmentation.motion import segment_by_motion
from knowledge.segmentation.params import SegmentationParams
from knowledge.segmentation.recording import segment_body, segment_recording

__all__ = ["SegmentationParams", "segment_body", "segment_by_grasp_flag", "segment_by_hands",
           "segment_by_motion", "segment_recording"]
