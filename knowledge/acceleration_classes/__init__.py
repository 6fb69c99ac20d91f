"""Acceleration classes (paper Table III): equal-count classes of maximal accelerations.

Two estimators of one model, as scikit-learn's ``KMeans`` / ``MiniBatchKMeans``:

* :class:`~knowledge.acceleration_classes.batch.AccelerationClasses` -- exact
  quantile boundaries fitted on a batch (the paper's way);
* :class:`~knowledge.acceleration_classes.streaming.StreamingAccelerationClasses`
  -- the same boundaries from a bounded log-histogram sketch
  (:mod:`~knowledge.acceleration_classes.sketch`), learned one value at a time
  (``partial_fit``); what the Working Memory and every command that learns uses
  (see :mod:`knowledge.pipeline.learning`).

The estimators import scikit-learn; the sketch does not. So that the Object
Container (which keeps a sketch) stays free of it, the estimators are imported
from here on first use of their names (PEP 562).
"""

from knowledge.acceleration_classes.sketch import LogHistogram

__all__ = ["AccelerationClasses", "LogHistogram", "StreamingAccelerationClasses"]

_LAZY = {"AccelerationClasses": "knowledge.acceleration_classes.batch",
         "StreamingAccelerationClasses": "knowledge.acceleration_classes.streaming"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
