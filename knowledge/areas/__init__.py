"""Location Areas (paper Section II-B, II-C-2a): the places where actions start and end.

* :mod:`~knowledge.areas.geometry` -- what both models share, written once: the
  :class:`~knowledge.areas.geometry.LocationArea` record, moments and their exact
  union, the membership test and the grouping of areas that fuse;
* :mod:`~knowledge.areas.batch` -- :class:`LocationAreaModel`, clustered over a
  batch of start and end points;
* :mod:`~knowledge.areas.online` -- :class:`OnlineLocationAreas`, learned one point
  at a time (created, moved, fused, split), as the Working Memory learns.
"""
