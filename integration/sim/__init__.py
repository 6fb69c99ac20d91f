"""A PyBullet simulation in which a robot handles objects as the Working Memory says.

* :mod:`~integration.sim.world`: a world built from a scene (support surfaces as
  static boxes, objects as the simple shapes of their Atlas classes, a Franka Panda
  at the table's edge);
* :mod:`~integration.sim.planner`: "move object O": the memory-guided planner
  (lift or push, the learned acceleration limit as a jerk-limited ``ruckig``
  profile, orientation-constrained IK when rotation is not allowed) and a baseline
  planner without memory;
* :mod:`~integration.sim.measurement`: what the simulation measured (peak
  acceleration filtered as the extraction filters human demonstrations, tilt,
  contact, drops, where the object ended) and the trace as an observation log.

PyBullet runs in DIRECT mode unless a person asks for the window (``gui=True``);
everything random is drawn from a seeded generator. See ``docs/planner.md``.
"""
