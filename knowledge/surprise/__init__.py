"""Surprise: what the scene's knowledge expects of an action, and what it does when wrong.

* :mod:`~knowledge.surprise.events`: the records (surprise events, hypotheses);
* :mod:`~knowledge.surprise.predictive`: the posterior predictive of an action
  before it is learned, and the surprise events of the observed action under it;
* :mod:`~knowledge.surprise.hypotheses`: hypotheses opened by surprises,
  confirmed or refuted by the object's later actions.
"""
