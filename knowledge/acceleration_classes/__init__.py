"""Acceleration classes (paper Table III): equal-count classes of maximal accelerations.

Two estimators of one model, as scikit-learn's ``KMeans`` / ``MiniBatchKMeans``:

* :class:`~knowledge.acceleration_classes.batch.AccelerationClasses` -- exact
  quantile boundaries fitted on a batch (the paper's way);
* :class:`~knowledge.acceleration_classes.streaming.StreamingAccelerationClasses`
  -- the same boundaries from a bounded log-histogram sketch, learned one value
  at a time (``partial_fit``); what the Working Memory and every command that
  learns uses (see :mod:`knowledge.pipeline.learning`).
"""

from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.acceleration_classes.streaming import LogHistogram, StreamingAccelerationClasses

__all__ = ["AccelerationClasses", "LogHistogram", "StreamingAccelerationClasses"]
