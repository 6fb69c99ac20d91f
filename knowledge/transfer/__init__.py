"""Transfer of a scene's knowledge to a similar scene (issue 10).

* :mod:`knowledge.transfer.params` -- :class:`~knowledge.transfer.params.TransferParams`
  (the threshold, the discount, the tolerances of the matching);
* :mod:`knowledge.transfer.similarity` -- the similarity transform
  ``x' = s Rz(yaw) x + t`` and its weighted least-squares estimate;
* :mod:`knowledge.transfer.surface_matching` -- the target's support surfaces
  matched to the source's by geometry alone, and the match score;
* :mod:`knowledge.transfer.evidence` -- evidence discounted into integer
  pseudo-counts (edges, Object Containers);
* :mod:`knowledge.transfer.scene_transfer` -- a source scene's knowledge
  seeded into a target scene.

Pure: NumPy and networkx only, no store, no file format. The package import
itself imports nothing (presets import :mod:`knowledge.transfer.params`).
See ``docs/transfer.md``.
"""
