"""Acceleration classes (paper Table III): equal-count classes of maximal accelerations.

Two estimators of one model, as scikit-learn's ``KMeans`` / ``MiniBatchKMeans``:

* :class:`~knowledge.acceleration_classes.batch.AccelerationClasses` -- exact
  quantile boundaries fitted on a batch (the paper's way);
* :class:`~knowledge.acceleration_classes.streaming.StreamingAccelerationClasses`
  -- the same boundaries from a bounded log-histogram sketch
  (:mod:`~knowledge.acceleration_classes.sketch`), learned one value at a time
  (``partial_fit``); what the Working Memory and every command that learns uses
  (see :mod:`knowledge.pipeline.learning`).

All three are plain numpy: the estimators follow scikit-learn's contract
through :class:`knowledge.estimator.Estimator` without importing it.
"""

from knowledge.acceleration_classes.batch import AccelerationClasses
from knowledge.acceleration_classes.sketch import LogHistogram
from knowledge.acceleration_classes.streaming import StreamingAccelerationClasses

__all__ = ["AccelerationClasses", "LogHistogram", "StreamingAccelerationClasses"]
