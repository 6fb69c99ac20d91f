"""Segmentation: a tracked body's log cut into actions (grasp .. release).

Three ways, chosen per object by what the recording has: the log's ``grasped``
flag, tracked hands (scene ``hands:``), or the object's own motion.
"""

from knowledge.segmentation.segmenters import (
    SegmentationParams,
    segment_body,
    segment_by_grasp_flag,
    segment_by_hands,
    segment_by_motion,
    segment_recording,
)

__all__ = ["SegmentationParams", "segment_body", "segment_by_grasp_flag", "segment_by_hands",
           "segment_by_motion", "segment_recording"]
