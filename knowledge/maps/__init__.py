"""The knowledge itself: Object Containers, the Functionality Map, a scene's knowledge.

* :mod:`~knowledge.maps.handling_prior` -- a-priori handling properties (from the Atlas);
* :mod:`~knowledge.maps.object_container` -- :class:`ObjectContainer`: object-centric
  handling properties (maximal acceleration, rotation, acceleration classes);
* :mod:`~knowledge.maps.functionality_map` -- the directed multigraph of Location
  Areas whose edges hold the connection properties per object and grasp, and the
  plain functions that build and query it;
* :mod:`~knowledge.maps.revisions` -- revision change records and the map as of one;
* :mod:`~knowledge.maps.scene_knowledge` -- :class:`SceneKnowledge`: one scene's
  knowledge learned action by action.
"""
