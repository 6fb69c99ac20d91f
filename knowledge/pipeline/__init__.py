"""From recordings to knowledge: presets, extraction, classification, learning, evaluation.

* :mod:`~knowledge.pipeline.presets` -- named parameter sets (``default``,
  ``paper-tracking``, ``paper-vision``);
* :mod:`~knowledge.pipeline.extraction` -- one segment's measured properties;
* :mod:`~knowledge.pipeline.analysis` -- the per-action decisions (mode, path, rotation);
* :mod:`~knowledge.pipeline.evaluation` -- the paper's leave-one-out experiment.
"""
