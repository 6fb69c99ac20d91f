"""The records that flow between the steps: a scene's description, segments, actions.

* :mod:`knowledge.records.scene` -- :class:`Scene` (surfaces, objects with their
  Atlas class and grasp, tracked hands), as a scene file describes it;
* :mod:`knowledge.records.segment` -- a :class:`Segment`: one action's samples
  cut out of a tracked body's trajectory;
* :mod:`knowledge.records.action` -- an :class:`ActionRecord`: one action's
  learned properties (the contract's "one action" fields).
"""

from knowledge.records.action import MODES, PATHS, ActionRecord
from knowledge.records.scene import ObjectSpec, Scene, Surface
from knowledge.records.segment import Segment

__all__ = ["MODES", "PATHS", "ActionRecord", "ObjectSpec", "Scene", "Segment", "Surface"]
