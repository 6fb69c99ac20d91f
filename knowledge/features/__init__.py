"""What one action's samples say, measured: the paper's Section II-C extractors.

Each module measures one property of an action's trajectory and holds its
parameters as a frozen dataclass:

* :mod:`~knowledge.features.preprocessing` -- repeated samples dropped, moving average;
* :mod:`~knowledge.features.acceleration` -- the maximal acceleration (m/s^2);
* :mod:`~knowledge.features.orientation` -- the rotation feature sequences the
  HMMs read (tilt against gravity, or the paper's axis angles);
* :mod:`~knowledge.features.support` -- pushed or lifted (contact with the surface);
* :mod:`~knowledge.features.path_shape` -- constrained or arbitrary path;
* :mod:`~knowledge.features.pickup` -- the speed of the pick-up phase (m/s).

:func:`knowledge.pipeline.extraction.extract_features` runs them all on a segment.
Each module also has a ``*_batch`` version that measures many actions at once,
their samples stored end to end (:mod:`~knowledge.features.ragged`: segment-wise
reductions, order statistics and moving averages); it gives the per-action
results, which :func:`knowledge.pipeline.extraction.extract_features_batch` uses.
"""
