"""Trajectories and recordings: validated 6-DoF samples of tracked bodies.

* :mod:`knowledge.trajectories.trajectory` -- :class:`Trajectory` (``t (T,)``,
  ``position (T, 3)`` m, ``orientation (T, 4)`` unit quaternions xyzw) and
  :func:`check_trajectory`;
* :mod:`knowledge.trajectories.recording` -- a :class:`Recording` of several
  :class:`TrackedBody` objects, with the issues found while reading it;
* :mod:`knowledge.trajectories.quaternion` -- the few quaternion operations the
  hot paths need, vectorised over ``(..., 4)`` arrays.
"""

from knowledge.trajectories.recording import Recording, RecordingIssue, TrackedBody
from knowledge.trajectories.trajectory import Trajectory, check_trajectory

__all__ = ["Recording", "RecordingIssue", "TrackedBody", "Trajectory", "check_trajectory"]
