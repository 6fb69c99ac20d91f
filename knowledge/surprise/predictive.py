"""What the scene's knowledge expects of an action, and how surprising the observed one is.

Before an action is learned, :func:`judge_action` predicts it from the
object's Object Container in its current state (its connections, rotation and
acceleration statistics, its Atlas prior) and from the Location Areas of the
Functionality Map, and scores every observed property against the prediction:
the **surprisal** ``-log2 P(observed)`` in bits. A property whose surprisal
reaches its threshold (:class:`SurpriseParams`) is a surprise event.

Every prediction is a posterior predictive: counts plus pseudo-counts, so thin
evidence gives wide predictions and no surprise.

* **Where it goes.** Two Dirichlet levels: the object's targets from any
  start are a Dirichlet process over the ``K`` known areas and "a place in no
  known area" (concentration ``alpha = new_place_weight``, base uniform over
  the ``K + 1``), and its targets from the start area ``s`` are a Dirichlet
  with that as their prior (weight ``beta = known_place_weight``):
  ``P(a | s) = (c_sa + beta (n_a + alpha/(K+1)) / (n + alpha)) / (c_s + beta)``.
  A known area the object has not used is as probable as a new place. The
  start is scored by ``alpha / (n + alpha + beta)`` (``unknown_area`` for a
  start in no known area).
* **Mode, path, rotation.** Beta-Bernoulli predictives. The Atlas states of the
  object's class give the pseudo-counts: each state ``k`` is a Beta prior of
  weight ``w`` (the class's ``prior_weight``) with mean ``pi_k``
  (``allowed_rotation_rate`` / ``forbidden_rotation_rate`` for rotation,
  ``usual_mode_rate`` for the state's mode), and the state itself is not
  known: the predictive is the mixture over the states weighted by how well
  each explains the object's evidence (their Beta-binomial marginal
  likelihoods; the container's labelled state starts at half of the weight).
  A cup that was carried upright ten times is then predicted like a filled
  cup, whatever state it was registered in. Without an Atlas class,
  Jeffreys' ``Beta(1/2, 1/2)``. Path is a connection property: on a
  connection the object has used, its counts there come first, with the
  object-level predictive as a prior of weight ``edge_weight``.
* **Mode: the scene above the object** (:func:`push_probability`). Three
  Beta-binomial levels, connection within object within scene, counting only
  the actions that could have been pushes (along one surface to another
  place, :func:`~knowledge.maps.object_container.is_level`; any other is
  predicted a lift): the other objects' pushes with a concentration learned
  from how alike they are pushed (:func:`scene_push_prior`, robust: with
  probability ``own_habit_weight`` the object is handled its own way) are
  pseudo-counts of the object's rate, and the object's rate is the prior of
  each connection's with a concentration learned from how alike each
  object's connections are pushed (:func:`connection_concentration`). And
  runs (:func:`mode_score`): the same unusual mode on consecutive actions is
  scored by the surprisal of the run.
* **Rotation: the scene above the object** (:func:`rotation_probability`,
  :func:`rotation_score`). The same robust scene level as the mode's on the
  other objects' tilts (``own_rotation_weight``), and runs of two: a tilt
  after a tilt, each the less probable value, is scored by the pair's summed
  surprisal less one bit (``rotation_run``).
* **Peak acceleration and duration: the transport's tempo** (:func:`acceleration_score`).
  A hierarchical model of ``ln(max_acceleration)`` (:func:`peak_predictive`):
  the object's level per mode (Normal-Inverse-Gamma), the path shape's offset
  shared by the scene's objects (:func:`path_offsets`), and people's
  variation with the path shape's scale pooled over the scene
  (:func:`pooled_scale`); and of ``ln(duration)``, the grasp-to-release time,
  per mode, path shape and rotation (:class:`DurationExpectation`, the
  object's Normal-Inverse-Gamma with the scene's pooled scale): a faster
  transport peaks higher *and* takes less time. One action alone is scored by
  heavy-tailed Student-t tails (``peak_dof``), runs of the last
  ``sequence_actions`` actions by the predictive of their summed residual
  from the actions before them; the peak's and the duration's tails are
  combined into one (:func:`combine_tails`, Stouffer with the correlation
  ``duration_correlation``); a run's sum is uncertain by each action's noise
  and by the error of each mean it is expected from (one per mode for the
  peaks, one per mode, path shape and rotation for the durations:
  ``run_mean_by_key``); the score is the surprisal of the upper tail of
  the most surprising of them, Bonferroni-bounded (a gentler action than
  expected scores at most 1 bit: no hazard, no surprise).
  The durations they are predicted from are **robust** (``learn_clip``): an
  action's duration is learned into the expectation at most ``learn_clip``
  predictive scales from what was expected of it, so one strongly unusual
  trip under the threshold does not widen the spread; the peaks can be too
  (``peak_learn_clip``, off by default:
  :meth:`~knowledge.surprise.hypotheses.HypothesisTracker.robust_view`).

The thresholds were chosen on generated streams of seeds 100-104 (and one look
at 200-209), the model's own parameters on seeds 100-104, 200-209 and 300-309;
they are reported on held-out seeds (400-409, 500-509, 600-609, 700-709, 800-809 in
turn: ``bench/bench_surprise.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from statistics import NormalDist
from typing import TYPE_CHECKING, Any

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.maps.handling_prior import HandlingPrior
from knowledge.maps.object_container import MIN_ACCELERATION, ObjectContainer, is_level, level_count
from knowledge.records.action import ActionRecord
from knowledge.statistics import log_beta, student_t_sf
from knowledge.surprise.events import SurpriseEvent

if TYPE_CHECKING:
    from knowledge.areas.online import OnlineLocationAreas

#: Probabilities in ``expected`` are rounded to this many digits.
DIGITS = 4
#: Which surprise of one action names its hypothesis: the cause before its effects
#: (a push is also gentler; a new place is also an unexpected target).
PRIORITY = ("unknown_area", "mode_change", "rotation_change", "unexpected_target",
            "acceleration_change", "path_change")
#: At most this many areas are listed in a target's ``expected`` (the rest is ``"other"``).
MAX_LISTED_AREAS = 5
#: Running moments ``(n, mean, m2)`` of log peaks.
Moments = tuple[float, float, float]
_NORMAL = NormalDist()


@dataclass(frozen=True)
class SurpriseParams:
    """Hyper-parameters of the expectation and of the confirmation of hypotheses.

    Attributes
    ----------
    enabled : bool
        Judge actions at all (``False``: no surprise, no hypothesis).
    unknown_area_bits, target_bits, mode_bits, path_bits, rotation_bits, acceleration_bits : float
        Surprisal (bits) from which each kind of property is a surprise event.
    new_place_weight : float
        ``alpha``: pseudo-count of "a place in no known area".
    known_place_weight : float
        ``beta``: weight of the object's overall targets as the prior of the
        targets from one start area.
    edge_weight : float
        Weight of the object-level predictive as the prior of a connection's
        path (and of its mode where no container of the scene has evidence to
        learn that concentration from).
    allowed_rotation_rate, forbidden_rotation_rate : float
        Prior mean of "tilted" in a state that allows / forbids rotation.
    usual_mode_rate : float
        Prior mean of a state's own mode (the other mode has ``1 - usual_mode_rate``).
    acceleration_prior_scale : float
        Prior scale of ``ln(max_acceleration)`` (natural-log units).
    acceleration_prior_dof : float
        Prior degrees of freedom of the Student-t predictive (``2 alpha_0``).
    confirm_support : int
        Supporting actions (the opening one included) that confirm a hypothesis.
    confirm_window : int
        Actions of the object (the opening one included) within which it must
        be confirmed; otherwise it is refuted.
    sequence_actions : int
        Longest run of an object's consecutive actions judged together (the
        sustained evidence of mode and peak acceleration; 1: each action alone).
    scene_scale_dof : float
        Largest weight (degrees of freedom) of the scene's pooled scale of
        people's peaks as the prior of one object's scale.
    run_clip : float
        In a run of peaks, an action counts at most this many predictive
        scales above its expectation (one extreme peak is no sustained shift).
    peak_dof : float
        At most this many degrees of freedom in the Student-t of one action's
        peak alone: people's peaks have heavy tails (a hurried grab, a knock),
        so one extreme peak is less news than a Normal says; runs are judged
        with the predictive's own degrees of freedom.
    own_habit_weight : float
        Prior probability that an object is not pushed like the scene's
        other objects (:func:`scene_push_prior`; 0: always like them).
    own_rotation_weight : float
        Prior probability that an object is not tilted like the scene's other
        objects (:func:`rotation_probability`; 1: the object alone).
    rotation_run : int
        1: each action's rotation alone; 2: also the run of it and the
        previous action (:func:`rotation_score`).
    use_duration : bool
        Judge a transport's tempo by its duration too, not only by its peak
        acceleration (:func:`acceleration_score`; the same distance in less
        time is a faster transport).
    duration_prior_scale : float
        Prior scale of ``ln(duration)`` within one object, mode and path
        shape (natural-log units), pooled with the scene's like the peaks'.
    duration_correlation : float
        Assumed correlation of an action's peak and duration evidence
        (``-1 < rho < 1``) when the two are combined (Stouffer,
        ``(z_peak + z_duration) / sqrt(2 + 2 rho)``): a hurried action is both.
    learn_clip : float
        Robust moments of the duration: an action learned into its object's
        expectation counts its ``ln`` duration at most this many predictive
        scales from what was expected of it (winsorized;
        :class:`~knowledge.surprise.hypotheses.HypothesisTracker`): one
        strongly unusual trip under the threshold (a first hurried one, a
        dawdle) does not widen the spread that the next trips are judged
        by. A large value (``1e9``) learns every duration as it is.
    peak_learn_clip : float
        The same for the ``ln`` peak (default ``1e9``: off; at 3 the tighter
        spread let a run of ordinary peaks open an acceleration hypothesis at
        a first tilt on the tuning streams, and the tilt was not seen).
    run_mean_by_key : bool
        In a run of peaks and durations, the error of the expectation's mean
        is shared by the run's actions of one mode (a peak's level) and of one
        duration key (mode, path shape, rotation), and independent between
        them (``True``): their contributions add in variance. ``False``: one
        error shared by every action of the run (before the eighth round),
        which overstates the sum's uncertainty when a run mixes ways of moving.
    run_correction : {"bonferroni", "nested"}
        How the most surprising of the ``R`` runs looked at is corrected for
        looking: ``"bonferroni"`` by ``R`` times its tail (an upper bound),
        ``"nested"`` by the chance that any of the nested runs of the last
        ``1 .. R`` actions reaches its deviate when nothing changed
        (:func:`run_multiplicity`: about 2.9 times the tail for four runs at
        7-9 bits). Measured on the tuning streams and not kept: ``"nested"``
        raised one more false acceleration surprise on the marker rig and
        opened one camera "faster" hypothesis a trip earlier with one
        support, which the next trips refuted (21 instead of 22 of 25
        confirmed within 3).
    """

    enabled: bool = True
    unknown_area_bits: float = 3.0
    target_bits: float = 7.0
    mode_bits: float = 7.0
    path_bits: float = 7.0
    rotation_bits: float = 5.0
    acceleration_bits: float = 7.0
    new_place_weight: float = 1.0
    known_place_weight: float = 2.0
    edge_weight: float = 2.0
    allowed_rotation_rate: float = 0.5
    forbidden_rotation_rate: float = 0.03
    usual_mode_rate: float = 0.95
    acceleration_prior_scale: float = 0.5
    acceleration_prior_dof: float = 2.0
    confirm_support: int = 2
    confirm_window: int = 3
    sequence_actions: int = 4
    scene_scale_dof: float = 8.0
    peak_dof: float = 4.0
    run_clip: float = 3.0
    own_habit_weight: float = 0.2
    own_rotation_weight: float = 0.2
    rotation_run: int = 2
    use_duration: bool = True
    duration_prior_scale: float = 0.3
    duration_correlation: float = 0.5
    learn_clip: float = 3.0
    peak_learn_clip: float = 1e9
    run_mean_by_key: bool = True
    run_correction: str = "bonferroni"

    def __post_init__(self):
        for name in ("unknown_area_bits", "target_bits", "mode_bits", "path_bits",
                     "rotation_bits", "acceleration_bits", "new_place_weight",
                     "known_place_weight", "edge_weight",
                     "acceleration_prior_scale", "acceleration_prior_dof", "scene_scale_dof",
                     "run_clip", "peak_dof", "duration_prior_scale", "learn_clip", "peak_learn_clip"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ConfigurationError(f"surprise parameter {name} must be a number > 0, got {v!r}")
        for name in ("allowed_rotation_rate", "forbidden_rotation_rate", "usual_mode_rate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 < v < 1.0:
                raise ConfigurationError(f"surprise parameter {name} must be in (0, 1), got {v!r}")
        if not isinstance(self.confirm_support, int) or not isinstance(self.confirm_window, int) \
                or not 1 <= self.confirm_support <= self.confirm_window:
            raise ConfigurationError(
                f"surprise parameters: expected integers 1 <= confirm_support <= confirm_window, "
                f"got {self.confirm_support!r} and {self.confirm_window!r}")
        v = self.own_habit_weight
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v < 1.0:
            raise ConfigurationError(f"surprise parameter own_habit_weight must be in [0, 1), got {v!r}")
        v = self.own_rotation_weight
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 < v <= 1.0:
            raise ConfigurationError(f"surprise parameter own_rotation_weight must be in (0, 1], got {v!r}")
        v = self.duration_correlation
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not -1.0 < v < 1.0:
            raise ConfigurationError(f"surprise parameter duration_correlation must be in (-1, 1), got {v!r}")
        if self.run_correction not in ("nested", "bonferroni"):
            raise ConfigurationError(f"surprise parameter run_correction must be 'nested' or 'bonferroni', "
                                     f"got {self.run_correction!r}")
        if self.rotation_run not in (1, 2) or isinstance(self.rotation_run, bool):
            raise ConfigurationError(f"surprise parameter rotation_run must be 1 or 2, got {self.rotation_run!r}")
        if isinstance(self.sequence_actions, bool) or not isinstance(self.sequence_actions, int) \
                or self.sequence_actions < 1:
            raise ConfigurationError(f"surprise parameter sequence_actions must be an integer >= 1, "
                                     f"got {self.sequence_actions!r}")

    def threshold(self, kind: str) -> float:
        """Bits from which a property of ``kind`` is a surprise."""
        return float({"unknown_area": self.unknown_area_bits, "unexpected_target": self.target_bits,
                      "mode_change": self.mode_bits, "path_change": self.path_bits,
                      "rotation_change": self.rotation_bits,
                      "acceleration_change": self.acceleration_bits}[kind])


@dataclass(frozen=True)
class PropertyScore:
    """The prediction of one property of an action and the observed value's surprisal.

    Attributes
    ----------
    kind : str
        The surprise kind it would raise (:data:`~knowledge.surprise.events.SURPRISE_KINDS`).
    score : float
        Surprisal of the observed value, bits.
    expected : dict
        The predictive (JSON-safe).
    observed : Any
    direction : str or None
        ``acceleration_change`` only: ``"faster"`` or ``"slower"`` (the tail it is in).
    support : int
        Actions of the object the evidence rests on that show the observed
        value (this one and, for a run, earlier ones): what a hypothesis it
        opens starts with.
    single : float or None
        Surprisal of this action alone, bits, where the score is of a run.
    """

    kind: str
    score: float
    expected: dict[str, Any]
    observed: Any
    direction: str | None = None
    support: int = 1
    single: float | None = None


@dataclass
class ActionJudgement:
    """Every property of one action scored against what was expected before it was learned.

    Attributes
    ----------
    object : str
    start_area, end_area : str or None
        The known areas the ends lay in before the action was learned (``None``:
        in no known area).
    scores : dict of str to PropertyScore
        By kind; ``unknown_area`` for an end in no known area, else
        ``unexpected_target``; ``start`` for the start's own ``unknown_area``.
    state_weights : dict of str to float
        How well each Atlas state of the class explains the object's evidence
        before this action (posterior weights, sum 1; empty without a class).
    """

    object: str
    start_area: str | None
    end_area: str | None
    scores: dict[str, PropertyScore] = field(default_factory=dict)
    state_weights: dict[str, float] = field(default_factory=dict)

    def surprises(self, params: SurpriseParams) -> list[PropertyScore]:
        """The scores that reach their threshold, most surprising first."""
        out = [s for s in self.scores.values() if s.score >= params.threshold(s.kind)]
        return sorted(out, key=lambda s: (PRIORITY.index(s.kind), -s.score))

    def events(self, params: SurpriseParams) -> list[SurpriseEvent]:
        """:meth:`surprises` as events (without hypotheses)."""
        return [SurpriseEvent(s.kind, self.object, s.score, s.expected, s.observed)
                for s in self.surprises(params)]


def _bits(p: float) -> float:
    return -math.log2(max(p, 1e-300))


def _round(p: float) -> float:
    return round(float(p), DIGITS)


def _beta_binomial_log(k: int, n: int, a: float, b: float) -> float:
    """Log marginal likelihood of one sequence with ``k`` successes in ``n`` under ``Beta(a, b)``."""
    return log_beta(a + k, b + n - k) - log_beta(a, b)


# ------------------------------------------------------------------- states
def rotation_rate(prior: HandlingPrior, params: SurpriseParams) -> float:
    """Prior mean of "tilted" in a state."""
    return params.allowed_rotation_rate if prior.allow_rotation else params.forbidden_rotation_rate


def push_rate(prior: HandlingPrior, params: SurpriseParams) -> float:
    """Prior mean of "pushed" in a state."""
    return params.usual_mode_rate if prior.mode == "push" else 1.0 - params.usual_mode_rate


def mode_counts(container: ObjectContainer) -> tuple[int, int]:
    """``(pushed, could have been pushed)`` of the container's counted connections.

    The second is the actions that started and ended at one height
    (:func:`~knowledge.maps.object_container.level_count`): a trip to a
    shelf is lifted whatever the object's habit, so only level actions say
    how often it is pushed.
    """
    push = n = 0
    for c in container.connections.values():
        push += int(c["push"])
        n += level_count(c)
    return push, n


def _not_level(container: ObjectContainer) -> tuple[int, int]:
    """``(pushed, actions)`` of the container's actions that did not start and end at one height."""
    push = n = 0
    for c in container.connections.values():
        lv = level_count(c)
        n += int(c["count"]) - lv
        push += max(int(c["push"]) - lv, 0)
    return push, n


def state_weights(container: ObjectContainer, params: SurpriseParams, *,
                  without_tilts: int = 0) -> dict[str, float]:
    """Posterior weight of each Atlas state of the container's class given its evidence.

    ``without_tilts`` leaves that many of its tilted actions out (the earlier
    actions of a run of tilts: what explained the object before the run).

    Returns
    -------
    dict of str to float
        State name -> weight (sum 1), the container's labelled state first;
        empty without an Atlas prior.
    """
    if container.prior is None:
        return {}
    states = container.prior.states()
    w = container.prior.weight
    n, k_rot = int(container.n_actions), int(container.rotation_count)
    drop = max(0, min(int(without_tilts), k_rot))
    n, k_rot = n - drop, k_rot - drop
    k_push, n_mode = mode_counts(container)
    logs: dict[str, float] = {}
    others = max(len(states) - 1, 1)
    for name, st in states.items():
        prior_log = math.log(0.5 if name == container.state or len(states) == 1 else 0.5 / others)
        if w > 0:
            r, m = rotation_rate(st, params), push_rate(st, params)
            prior_log += _beta_binomial_log(k_rot, n, w * r, w * (1 - r))
            prior_log += _beta_binomial_log(k_push, n_mode, w * m, w * (1 - m))
        logs[name] = prior_log
    top = max(logs.values())
    z = sum(math.exp(v - top) for v in logs.values())
    return {name: math.exp(v - top) / z for name, v in logs.items()}


def _mixture_rate(k: int, n: int, weights: Mapping[str, float], states: Mapping[str, HandlingPrior],
                  rate: Callable[[HandlingPrior], float], w: float) -> float:
    """``sum_s weight_s (k + w pi_s) / (n + w)``; Jeffreys ``(k + 1/2) / (n + 1)`` without states."""
    if not weights or w <= 0:
        return (k + 0.5) / (n + 1.0)
    return sum(weights[s] * (k + w * rate(states[s])) / (n + w) for s in weights)


#: Concentrations the scene level of the mode may have (pseudo-actions, log-spaced;
#: the prior over them is uniform in the logarithm).
CONCENTRATIONS = tuple(0.5 * 2.0 ** i for i in range(11))  # 0.5 .. 512


def scene_push_prior(container: ObjectContainer, scene: Sequence[ObjectContainer],
                     own: tuple[float, float] = (0.5, 0.5),
                     own_weight: float = 0.0) -> list[tuple[float, float, float]]:
    """What the scene's other objects say of how often this object is pushed.

    A Beta-binomial level above the object: each object's push rate is drawn
    from ``Beta(c m, c (1 - m))`` around the scene's rate ``m`` (the other
    objects' pushes, ``(K + 1/2) / (N + 1)``), with a concentration ``c`` that
    is learned: its posterior over :data:`CONCENTRATIONS` (uniform prior in
    ``ln c``) from the Beta-binomial likelihood of the other objects' counts.
    Objects pushed alike give a large ``c``: a first push of an object that
    happened not to be pushed yet is not improbable where pushes are common.

    The level is robust: with prior probability ``own_weight`` the object is
    handled its own way, not like the others (its rate drawn from its own
    prior ``own`` alone). Each component is weighted by how well it explains
    the object's own counts (their Beta-binomial marginal likelihood under
    ``own`` plus the component's pseudo-counts), so an object never pushed in
    a dozen actions where the others are pushed a quarter of the time is
    mostly its own, and its first pushes are news; one pushed like the others
    is predicted like them.

    Parameters
    ----------
    container : ObjectContainer
    scene : sequence of ObjectContainer
    own : (float, float)
        The object's own prior pseudo-counts ``(pushes, lifts)``.
    own_weight : float
        Prior probability (0 <= ... < 1) that the object is not pushed like the others.

    Returns
    -------
    list of (float, float, float)
        ``(weight, pseudo-pushes, pseudo-lifts)`` per component (weights sum
        to 1; the object's own one has no pseudo-counts); ``[(1, 0, 0)]``
        without other objects with evidence.
    """
    k, n = mode_counts(container)
    others = [mode_counts(c) for c in scene if c.object != container.object]
    return robust_scene_prior(k, n, others, own, own_weight)


def robust_scene_prior(k: int, n: int, others: Sequence[tuple[int, int]], own: tuple[float, float],
                       own_weight: float) -> list[tuple[float, float, float]]:
    """The robust Beta-binomial scene level of one Bernoulli property (:func:`scene_push_prior`).

    ``k`` of ``n`` are the object's own counts, ``others`` the other objects'
    ``(k, n)``; the scene's rate and its learned concentration give the
    pseudo-counts, and with prior probability ``own_weight`` the object is its
    own (no pseudo-counts), each component weighted by how well it explains
    ``k`` of ``n`` under ``own`` plus its pseudo-counts.

    Returns
    -------
    list of (float, float, float)
        ``(weight, pseudo-successes, pseudo-failures)``; ``[(1, 0, 0)]``
        without other objects with evidence.
    """
    others = [(ko, no) for ko, no in others if no > 0]
    if not others:
        return [(1.0, 0.0, 0.0)]
    big_k, big_n = sum(ko for ko, _ in others), sum(no for _, no in others)
    m = (big_k + 0.5) / (big_n + 1.0)
    a0, b0 = own
    logs, comps = [], []
    for c in CONCENTRATIONS:
        a, b = c * m, c * (1.0 - m)
        fit = sum(_beta_binomial_log(ko, no, a, b) for ko, no in others)
        logs.append(fit)
        comps.append((a, b))
    top = max(logs)
    z = sum(math.exp(v - top) for v in logs)
    out_logs = [math.log(max(1.0 - own_weight, 1e-300)) + (v - top) - math.log(z)
                + _beta_binomial_log(k, n, a0 + a, b0 + b) for v, (a, b) in zip(logs, comps, strict=True)]
    if own_weight > 0:
        out_logs.append(math.log(own_weight) + _beta_binomial_log(k, n, a0, b0))
        comps.append((0.0, 0.0))
    top = max(out_logs)
    z = sum(math.exp(v - top) for v in out_logs)
    return [(math.exp(v - top) / z, a, b) for v, (a, b) in zip(out_logs, comps, strict=True)]


def rotation_probability(container: ObjectContainer, weights: Mapping[str, float], params: SurpriseParams,
                         scene: Sequence[ObjectContainer] = ()) -> float:
    """Predictive probability that the object's next action tilts it.

    The Atlas states' mixture on the object's counts (:func:`_mixture_rate`)
    below a robust scene level (:func:`robust_scene_prior` on the other
    objects' tilts; with prior probability ``own_rotation_weight`` the object
    is its own; 1: the object alone).
    """
    states = container.prior.states() if container.prior is not None else {}
    w = container.prior.weight if container.prior is not None else 0.0
    k, n = int(container.rotation_count), int(container.n_actions)
    if params.own_rotation_weight >= 1.0 or not scene:
        return _mixture_rate(k, n, weights, states, lambda s: rotation_rate(s, params), w)
    if weights and w > 0:
        rate = sum(weights[s] * rotation_rate(states[s], params) for s in weights)
        own = (w * rate, w * (1.0 - rate))
    else:
        own = (0.5, 0.5)
    others = [(int(c.rotation_count), int(c.n_actions)) for c in scene if c.object != container.object]
    p = 0.0
    for cw, a, b in robust_scene_prior(k, n, others, own, params.own_rotation_weight):
        if weights and w > 0:
            p += cw * sum(weights[s] * (k + w * rotation_rate(states[s], params) + a) / (n + w + a + b)
                          for s in weights)
        else:
            p += cw * (k + 0.5 + a) / (n + 1.0 + a + b)
    return p


def push_probability(container: ObjectContainer, connection: Mapping[str, int] | None,
                     weights: Mapping[str, float], params: SurpriseParams,
                     scene: Sequence[ObjectContainer] = (), *, level: bool = True) -> float:
    """Predictive probability that the object's next action on ``connection`` is a push.

    Three levels: the scene (:func:`scene_push_prior`), the object (its pushes
    over all its level connections, with the Atlas states' pseudo-counts ``w pi_s``
    mixed by ``weights`` and the scene's ``c m`` as priors), and the
    connection (its own level counts, the object's predictive as their prior
    with a learned concentration, :func:`connection_concentration`). All
    count only the actions that started and ended at one height
    (:func:`mode_counts`). An action that does not (``level=False``: from the
    table to a shelf) is predicted a lift: Jeffreys' ``(k + 1/2) / (n + 1)``
    on the object's other such actions.
    """
    if not level:
        k_up, n_up = _not_level(container)
        return (k_up + 0.5) / (n_up + 1.0)
    states = container.prior.states() if container.prior is not None else {}
    w = container.prior.weight if container.prior is not None else 0.0
    k, n = mode_counts(container)
    if weights and w > 0:
        rate = sum(weights[s] * push_rate(states[s], params) for s in weights)
        own = (w * rate, w * (1.0 - rate))
    else:
        own = (0.5, 0.5)
    p = 0.0
    for cw, a, b in scene_push_prior(container, scene, own, params.own_habit_weight):
        if weights and w > 0:
            p += cw * sum(weights[s] * (k + w * push_rate(states[s], params) + a) / (n + w + a + b)
                          for s in weights)
        else:
            p += cw * (k + 0.5 + a) / (n + 1.0 + a + b)
    if connection is not None and level_count(connection) > 0:
        p = sum(cw * (connection["push"] + c * p) / (level_count(connection) + c)
                for cw, c in connection_concentration(scene, params))
    return p


def rotation_score(action: ActionRecord, container: ObjectContainer, weights: Mapping[str, float],
                   params: SurpriseParams, *, scene: Sequence[ObjectContainer] = (),
                   recent: Sequence[RecentAction] = ()) -> PropertyScore:
    """The rotation of an action under :func:`rotation_probability`, alone and as the second of a run.

    With ``rotation_run`` 2, where the observed rotation was the less probable
    one (above 1 bit) and so was the object's previous action's, below the
    threshold (one that was a surprise itself opened its hypothesis already), the
    run of the two is scored by the sum of their surprisals; the score is the larger of
    the action alone and the run, less ``log2`` of the two looked at
    (Bonferroni). A first tilt of an object never tilted, where the others are
    tilted, is little news; a second in a row is.
    """
    p_rot = rotation_probability(container, weights, params, scene)
    rotated = bool(action.rotation)
    single = _bits(p_rot if rotated else 1 - p_rot)
    score, support = single, 1
    if params.rotation_run > 1 and single > 1.0 and recent:
        last = recent[-1]
        if last.rotated == rotated and 1.0 < last.rotation_bits < params.rotation_bits:
            run = single + last.rotation_bits
            if run > single:
                score, support = run, 2
            score -= 1.0
    return PropertyScore("rotation_change", score, {"true": _round(p_rot), "false": _round(1 - p_rot)},
                         rotated, support=support, single=single)


def connection_concentration(scene: Sequence[ObjectContainer],
                             params: SurpriseParams) -> list[tuple[float, float]]:
    """How alike one object's connections are pushed: the posterior of their concentration.

    Each connection's push rate is ``Beta(c q, c (1 - q))`` around its object's
    rate ``q`` (``(k + 1/2) / (n + 1)``); the posterior of ``c`` over
    :data:`CONCENTRATIONS` (uniform in ``ln c``) from the Beta-binomial
    likelihood of every connection of the scene's objects. Connections pushed
    unlike each other (a counter is pushed along, a shelf is reached by
    lifting) give a small ``c``: the connection's own counts count.
    Without any evidence, ``[(1, edge_weight)]``.

    Returns
    -------
    list of (float, float)
        ``(weight, c)``.
    """
    groups = []
    for cont in scene:
        k, n = mode_counts(cont)
        if n == 0:
            continue
        q = (k + 0.5) / (n + 1.0)
        groups.append((q, [(int(c["push"]), level_count(c)) for c in cont.connections.values()
                           if level_count(c) > 0]))
    if not groups:
        return [(1.0, params.edge_weight)]
    logs = []
    for c in CONCENTRATIONS:
        total = 0.0
        for q, conns in groups:
            a, b = c * q, c * (1.0 - q)
            total += sum(_beta_binomial_log(k, n, a, b) for k, n in conns)
        logs.append(total)
    top = max(logs)
    z = sum(math.exp(v - top) for v in logs)
    return [(math.exp(v - top) / z, c) for v, c in zip(logs, CONCENTRATIONS, strict=True)]


def mode_score(action: ActionRecord, container: ObjectContainer, connection: Mapping[str, int] | None,
               weights: Mapping[str, float], params: SurpriseParams, *,
               scene: Sequence[ObjectContainer] = (),
               recent: Sequence[RecentAction] = ()) -> PropertyScore:
    """The mode of an action, alone and as the last of a run of the same unusual mode.

    Alone: the surprisal of the observed mode under :func:`push_probability`.
    Where the mode was the less probable one (below 1/2), the object's last
    actions that showed it too, each the less probable one when it was judged
    (up to ``sequence_actions - 1`` of them, consecutive), count with it: the
    score is the surprisal of the whole run, the sum of their surprisals (the
    chain rule of the sequential predictive). A first push of an object where
    pushes are common is little news; the second and third in a row of an
    object that was never pushed are.
    """
    p_push = push_probability(container, connection, weights, params, scene, level=is_level(action))
    pushed = action.mode == "push"
    single = _bits(p_push if pushed else 1 - p_push)
    score, support = single, 1
    if single > 1.0:
        for r in reversed(list(recent)[-(params.sequence_actions - 1):] if params.sequence_actions > 1 else []):
            if r.mode != action.mode or r.mode_bits <= 1.0:
                break
            score += r.mode_bits
            support += 1
    return PropertyScore("mode_change", score, {"lift": _round(1 - p_push), "push": _round(p_push)},
                         action.mode, support=support, single=single)


# ------------------------------------------------------------------ targets
def _target_distribution(container: ObjectContainer, start: str | None, known: list[str],
                         area_of: Callable[[str], str | None],
                         params: SurpriseParams) -> tuple[dict[str, float], float]:
    """Predictive of the end area: ``({area: p}, p_new)`` (probabilities sum to 1).

    Two levels: the object's targets from any start are a Dirichlet process
    over the known areas and "a new place" (concentration ``alpha``, the base
    uniform over the ``K`` known areas and a new one); the targets from
    ``start`` are a Dirichlet with that as their prior (weight ``beta``). A
    known area the object has not used is then as probable as a new place.
    """
    if not known:
        return {}, 1.0
    alpha, beta = params.new_place_weight, params.known_place_weight
    base = alpha / (len(known) + 1)
    overall = dict.fromkeys(known, 0.0)
    from_start = dict.fromkeys(known, 0.0)
    for (s, t), c in container.connection_counts(area_of).items():
        if t in overall:
            overall[t] += c["count"]
            if s == start:
                from_start[t] += c["count"]
    n = sum(overall.values())
    c_s = sum(from_start.values())
    dist = {a: (from_start[a] + beta * (overall[a] + base) / (n + alpha)) / (c_s + beta)
            for a in known}
    p_new = beta * base / (n + alpha) / (c_s + beta)
    return dist, p_new


def _new_start(container: ObjectContainer, params: SurpriseParams) -> float:
    """Probability that the object's next action starts in no known area.

    ``alpha / (n + alpha + beta)``: ``n`` actions of the object in this state,
    ``alpha = new_place_weight``, ``beta = known_place_weight``.
    """
    alpha = params.new_place_weight
    return alpha / (int(container.n_actions) + alpha + params.known_place_weight)


def _listed(dist: Mapping[str, float], p_new: float) -> dict[str, float]:
    top = sorted(dist.items(), key=lambda kv: (-kv[1], kv[0]))
    out = {a: _round(p) for a, p in top[:MAX_LISTED_AREAS]}
    rest = sum(p for _, p in top[MAX_LISTED_AREAS:])
    if rest > 0:
        out["other"] = _round(rest)
    out["new"] = _round(p_new)
    return out


# ------------------------------------------------------------- acceleration
@dataclass(frozen=True)
class StudentT:
    """A Student-t predictive of ``ln(max_acceleration)``: ``dof``, ``loc``, ``scale`` (ln units)."""

    dof: float
    loc: float
    scale: float

    def tail(self, x: float) -> tuple[float, str]:
        """Probability of the tail beyond ``x`` and which one (``"faster"`` or ``"slower"``)."""
        z = (x - self.loc) / self.scale
        if z >= 0:
            return student_t_sf(z, self.dof), "faster"
        return student_t_sf(-z, self.dof), "slower"

    def quantile(self, q: float) -> float:
        """``ln`` acceleration at quantile ``q`` (bisection on the survival function)."""
        lo, hi = -60.0, 60.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if 1.0 - student_t_sf(mid, self.dof) < q:
                lo = mid
            else:
                hi = mid
        return self.loc + self.scale * 0.5 * (lo + hi)


def _unwelford(moments: tuple[float, float, float], x: float) -> tuple[float, float, float]:
    """Running moments ``(n, mean, m2)`` with the value ``x`` taken out again (Welford backwards)."""
    n, mean, m2 = moments
    if n <= 1:
        return 0.0, 0.0, 0.0
    rest = (n * mean - x) / (n - 1)
    return n - 1, rest, max(m2 - (x - rest) * (x - mean), 0.0)


def _moments(container: ObjectContainer, mode: str | None,
             remove: Sequence[tuple[str, float]] = ()) -> tuple[tuple[float, float, float],
                                                                 tuple[float, float, float]]:
    """The object's log-peak moments of ``mode`` (all modes for ``None``) and of all its actions.

    ``remove``: ``(mode, ln peak)`` of actions to take out (the ones judged with
    the action as one run).
    """
    every = container.log_acceleration
    by_mode = dict(container.log_acceleration_by_mode)
    for m, x in remove:
        every = _unwelford(every, x)
        if m in by_mode:
            by_mode[m] = _unwelford(by_mode[m], x)
    mine = every if mode is None else by_mode.get(mode, (0.0, 0.0, 0.0))
    return mine, every


def pooled_scale(containers: Iterable[ObjectContainer], mode: str | None,
                 params: SurpriseParams) -> tuple[float, float]:
    """People's variation of ``ln(max_acceleration)`` in the scene: a pooled scale and its weight.

    The within-object sums of squares of ``mode`` (all modes for ``None``) of
    ``containers`` (the scene's objects, in every state) are pooled with the
    Atlas-level prior (``acceleration_prior_scale`` with
    ``acceleration_prior_dof`` degrees of freedom): the variance
    ``(sum m2 + d0 s0^2) / (sum (n - 1) + d0)``. Its weight as one object's
    prior is that many degrees of freedom, at most ``scene_scale_dof``.

    Returns
    -------
    (float, float)
        The scale (ln units) and the degrees of freedom it counts for.
    """
    groups: list[Moments] = []
    for c in containers:
        if mode is None:
            groups.extend(c.log_acceleration_by_mode.values())
        else:
            groups.append(c.log_acceleration_by_mode.get(mode, (0.0, 0.0, 0.0)))
    return _pooled(groups, params)


def _combine(a: Moments, b: Moments) -> Moments:
    """``(n, mean, m2)`` of the union of two samples (Chan et al.)."""
    n = a[0] + b[0]
    if n <= 0:
        return (0.0, 0.0, 0.0)
    delta = b[1] - a[1]
    return (n, a[1] + delta * b[0] / n, a[2] + b[2] + delta * delta * a[0] * b[0] / n)


def _without(total: Moments, part: Moments) -> Moments:
    """``(n, mean, m2)`` of ``total`` with the sample ``part`` taken out (inverse of :func:`_combine`)."""
    n = total[0] - part[0]
    if n < 0.5:
        return (0.0, 0.0, 0.0)
    mean = (total[0] * total[1] - part[0] * part[1]) / n
    return (n, mean, max(total[2] - part[2] - (part[1] - mean) ** 2 * part[0] * n / total[0], 0.0))


def path_groups(container: ObjectContainer, mode: str,
                remove: Sequence[tuple[str, str | None, float]] = ()) -> dict[str | None, Moments]:
    """The object's log-peak moments of ``mode`` per path shape.

    ``None`` holds the actions of the mode whose path the container does not
    know (a record written before the per-path moments were kept).
    ``remove``: ``(mode, path, ln peak)`` of actions to take out.
    """
    groups: dict[str | None, Moments] = {}
    for key, m in container.log_acceleration_by_path.items():
        mm, _, path = key.partition(" ")
        if mm == mode and m[0] > 0:
            groups[path] = m
    known: Moments = (0.0, 0.0, 0.0)
    for m in groups.values():
        known = _combine(known, m)
    rest = _without(container.log_acceleration_by_mode.get(mode, (0.0, 0.0, 0.0)), known)
    if rest[0] > 0:
        groups[None] = rest
    for m, path, x in remove:
        if m != mode:
            continue
        key = path if path in groups else None
        if key in groups:
            groups[key] = _unwelford(groups[key], x)
    return {k: v for k, v in groups.items() if v[0] > 0}


def path_offsets(scene: Iterable[ObjectContainer], mode: str) -> dict[str, float]:
    """How much higher each path shape peaks than a constrained one, ``ln`` units, pooled over the scene.

    Per object, the difference of its mean log peaks of the path and of its
    constrained actions of ``mode``, weighted ``n_p n_c / (n_p + n_c)`` (the
    precision of the difference) and shrunk towards 0 by one such weight:
    people move arbitrarily with more verve, by the same factor for every object.

    Returns
    -------
    dict of str to float
        Path -> offset (``"constrained"``: 0); a path no object shows both ways is missing (0).
    """
    num: dict[str, float] = {}
    den: dict[str, float] = {}
    for c in scene:
        groups = path_groups(c, mode)
        base = groups.get("constrained")
        if base is None:
            continue
        for path, m in groups.items():
            if path is None or path == "constrained":
                continue
            w = m[0] * base[0] / (m[0] + base[0])
            num[path] = num.get(path, 0.0) + w * (m[1] - base[1])
            den[path] = den.get(path, 0.0) + w
    out = {path: num[path] / (den[path] + 1.0) for path in num}
    out["constrained"] = 0.0
    return out


def _pooled(groups: Iterable[Moments], params: SurpriseParams, *,
            prior_scale: float | None = None) -> tuple[float, float]:
    """The within-group scale of ``groups`` pooled with the Atlas-level prior, and its weight (dof).

    ``prior_scale``: the prior's scale (default ``acceleration_prior_scale``).
    """
    d0 = params.acceleration_prior_dof
    s0 = params.acceleration_prior_scale if prior_scale is None else prior_scale
    ss, dof = d0 * s0 * s0, d0
    for n, _, m2 in groups:
        if n >= 2:
            ss += m2
            dof += n - 1
    return math.sqrt(ss / dof), min(dof, max(params.scene_scale_dof, d0))


def _nig(moments: Moments, centre: float, scale_prior: tuple[float, float]) -> StudentT:
    """Normal-Inverse-Gamma posterior predictive: ``kappa_0 = 1`` at ``centre``, scale ``(s, nu)``."""
    n, mean, m2 = moments
    kappa0, a0 = 1.0, 0.5 * scale_prior[1]
    b0 = a0 * scale_prior[0] ** 2
    kappa = kappa0 + n
    mu = (kappa0 * centre + n * mean) / kappa
    a = a0 + 0.5 * n
    b = b0 + 0.5 * m2 + kappa0 * n * (mean - centre) ** 2 / (2 * kappa)
    return StudentT(dof=2 * a, loc=mu, scale=math.sqrt(b * (kappa + 1) / (a * kappa)))


def _centre(container: ObjectContainer, n: float, mean: float, n_all: float, mean_all: float) -> float:
    if n > 0:
        return mean
    if n_all > 0:
        return mean_all
    if container.prior is not None:
        return math.log(container.prior.max_acceleration / 2.0)
    return math.log(2.0)


def acceleration_predictive(container: ObjectContainer, params: SurpriseParams,
                            mode: str | None = None, *,
                            scale_prior: tuple[float, float] | None = None,
                            remove: Sequence[tuple[str, float]] = ()) -> StudentT:
    """Normal-Inverse-Gamma posterior predictive of the next ``ln(max_acceleration)``.

    Prior: ``kappa_0 = 1``; the scale ``s`` with ``nu`` degrees of freedom
    (``2 alpha_0 = nu``, ``beta_0 = alpha_0 s^2``): the scene's pooled scale of
    people's peaks (:func:`pooled_scale`) where given, else
    ``acceleration_prior_scale`` with ``acceleration_prior_dof``; centred on
    the evidence's mean (on ``ln(prior.max_acceleration / 2)`` before any
    evidence, else ``ln 2``). :func:`peak_predictive` is the same per path shape.

    Parameters
    ----------
    mode : {"lift", "push"}, optional
        Predict an action of this mode from the actions of that mode (a push
        is gentler than a lift); the prior is centred on all the actions' mean.
    scale_prior : (float, float), optional
        ``(s, nu)``.
    remove : sequence of (str, float)
        ``(mode, ln peak)`` of actions of the container to leave out.
    """
    (n, mean, m2), (n_all, mean_all, _) = _moments(container, mode, remove)
    if scale_prior is None:
        scale_prior = (params.acceleration_prior_scale, params.acceleration_prior_dof)
    return _nig((n, mean, m2), _centre(container, n, mean, n_all, mean_all), scale_prior)


def peak_prior(scene: Sequence[ObjectContainer], mode: str, path: str | None,
               params: SurpriseParams) -> tuple[dict[str, float], tuple[float, float]]:
    """What the scene says of a peak of ``mode`` and ``path``: the path offsets and the pooled scale.

    Returns
    -------
    (dict of str to float, (float, float))
        :func:`path_offsets` and the scale ``(s, nu)`` of the path shape pooled over
        the scene's objects (of the mode for ``path=None``; the Atlas-level prior
        without a scene).
    """
    if not scene:
        return {"constrained": 0.0}, (params.acceleration_prior_scale, params.acceleration_prior_dof)
    if path is None:
        scale = pooled_scale(scene, mode, params)
    else:
        scale = _pooled((path_groups(c, mode).get(path, (0.0, 0.0, 0.0)) for c in scene), params)
    return path_offsets(scene, mode), scale


def peak_predictive(container: ObjectContainer, params: SurpriseParams, mode: str, path: str | None,
                    scene: Sequence[ObjectContainer], *,
                    remove: Sequence[tuple[str, str | None, float]] = (),
                    prior: tuple[dict[str, float], tuple[float, float]] | None = None) -> StudentT:
    """The predictive of the next ``ln(max_acceleration)`` of an action of ``mode`` and ``path``.

    A hierarchical model: an action's log peak is the object's level for the
    mode, plus the path shape's offset shared by the scene's objects
    (:func:`path_offsets`: arbitrary movements peak higher), plus people's
    variation with the scale of that path shape pooled over the scene's
    objects (within object and path, :func:`pooled_scale` per path). The
    object's level is the Normal-Inverse-Gamma posterior of its actions of the
    mode with their offsets taken off, so a constrained carry is predicted by
    the object's constrained carries and its arbitrary movements alike, and
    neither widens the other's spread.

    Parameters
    ----------
    container : ObjectContainer
    params : SurpriseParams
    mode : {"lift", "push"}
    path : {"constrained", "arbitrary"} or None
        ``None``: a path the offsets do not know (offset 0, the mode's scale).
    scene : sequence of ObjectContainer
        The scene's containers (every object and state).
    remove : sequence of (str, str or None, float)
        ``(mode, path, ln peak)`` of actions of the container to leave out.
    prior : optional
        :func:`peak_prior` of ``scene``, ``mode`` and ``path``, where known already.

    Returns
    -------
    StudentT
    """
    offsets, scale = prior if prior is not None else peak_prior(scene, mode, path, params)
    level: Moments = (0.0, 0.0, 0.0)
    for p, (n_p, mean_p, m2_p) in path_groups(container, mode, remove).items():
        level = _combine(level, (n_p, mean_p - offsets.get(p, 0.0) if p is not None else mean_p, m2_p))
    every = container.log_acceleration
    for _, _, x in remove:
        every = _unwelford(every, x)
    t = _nig(level, _centre(container, level[0], level[1], every[0], every[1]), scale)
    return StudentT(t.dof, t.loc + offsets.get(path, 0.0), t.scale) if path is not None else t


@dataclass(frozen=True)
class RecentAction:
    """What a run of an object's consecutive actions is judged on: one of them.

    Attributes
    ----------
    mode : str
    log_acceleration : float
        ``ln(max(max_acceleration, MIN_ACCELERATION))``, as its container counts it.
    mode_bits : float
        Surprisal of its mode when it was judged (alone).
    path : str or None
        Its path shape (``None``: kept before paths were, judged without one).
    rotated : bool
        Whether it tilted the object.
    rotation_bits : float
        Surprisal of its rotation when it was judged (alone; 0: kept before
        rotations were, never part of a run).
    log_duration : float or None
        ``ln`` of its grasp-to-release time (:func:`log_duration`; ``None``:
        kept before durations were, its run is judged by the peaks alone).
    counted_peak, counted_duration : float or None
        Its ``ln`` peak and ``ln`` duration as the object's expectation counts
        them, where winsorized (``peak_learn_clip``, ``learn_clip``; ``None``: as they were): what
        a run leaves out of the expectation to predict it from the actions
        before it.
    """

    mode: str
    log_acceleration: float
    mode_bits: float
    path: str | None = None
    rotated: bool = False
    rotation_bits: float = 0.0
    log_duration: float | None = None
    counted_peak: float | None = None
    counted_duration: float | None = None

    @property
    def counted_x(self) -> float:
        """``ln`` peak as the expectation counts it."""
        return self.log_acceleration if self.counted_peak is None else self.counted_peak

    @property
    def counted_d(self) -> float | None:
        """``ln`` duration as the expectation counts it."""
        return self.log_duration if self.counted_duration is None else self.counted_duration

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe, exact."""
        return {"mode": self.mode, "x": float(self.log_acceleration), "mode_bits": float(self.mode_bits),
                "path": self.path, "rotated": bool(self.rotated), "rotation_bits": float(self.rotation_bits),
                "duration": None if self.log_duration is None else float(self.log_duration),
                **({} if self.counted_peak is None else {"counted_x": float(self.counted_peak)}),
                **({} if self.counted_duration is None else {"counted_duration": float(self.counted_duration)})}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RecentAction:
        """Inverse of :meth:`to_dict` (an older record without a duration loads with ``None``)."""
        path = d.get("path")
        duration = d.get("duration")
        cx, cd = d.get("counted_x"), d.get("counted_duration")
        return cls(str(d["mode"]), float(d["x"]), float(d["mode_bits"]), None if path is None else str(path),
                   bool(d.get("rotated", False)), float(d.get("rotation_bits", 0.0)),
                   None if duration is None else float(duration),
                   None if cx is None else float(cx), None if cd is None else float(cd))


#: Shortest grasp-to-release time a duration is counted with, s.
MIN_DURATION = 0.2


def log_duration(action: ActionRecord) -> float:
    """``ln`` of the action's grasp-to-release time, s (at least :data:`MIN_DURATION`)."""
    return math.log(max(float(action.t_end) - float(action.t_start), MIN_DURATION))


def duration_key(mode: str, path: str | None, rotated: bool) -> str:
    """Key of an object's duration moments: ``"lift constrained upright"`` (a tilt takes longer)."""
    return f"{mode} {path} {'tilted' if rotated else 'upright'}"


@dataclass(frozen=True)
class DurationExpectation:
    """What the scene knows of how long an object's actions take: ``ln(duration)`` moments.

    The Object Container keeps the peaks; the durations are kept beside it by
    the hypothesis tracker, per object in its current state
    (:class:`~knowledge.surprise.hypotheses.HypothesisTracker`).

    Attributes
    ----------
    own : dict of str to (float, float, float)
        The object's moments ``(n, mean, m2)`` of ``ln(duration)`` per
        :func:`duration_key` (its expectation: with the actions an open
        hypothesis holds, for a detection; without them, for a verdict).
    scene : sequence of dict of str to (float, float, float)
        Every object's (this one's included), for the pooled scale.
    """

    own: Mapping[str, Moments]
    scene: Sequence[Mapping[str, Moments]] = ()

    def predictive(self, mode: str, path: str | None, rotated: bool, params: SurpriseParams,
                   remove: Sequence[float] = ()) -> StudentT | None:
        """The Student-t of the next ``ln(duration)`` of ``mode``, ``path`` and rotation (``None``: no evidence).

        A Normal-Inverse-Gamma posterior of the object's actions of the key,
        ``remove`` (their ``ln`` durations) left out, centred on their mean,
        with people's variation pooled over the scene's objects
        (``duration_prior_scale`` with ``acceleration_prior_dof`` degrees of
        freedom as the prior, at most ``scene_scale_dof`` as one object's).
        """
        key = duration_key(mode, path, rotated)
        m = tuple(self.own.get(key, (0.0, 0.0, 0.0)))
        for x in remove:
            m = _unwelford(m, x)
        if m[0] < 1:
            return None
        scale = _pooled((g.get(key, (0.0, 0.0, 0.0)) for g in self.scene), params,
                        prior_scale=params.duration_prior_scale)
        return _nig(m, m[1], scale)


def log_peak(action: ActionRecord) -> float:
    """``ln`` of the action's peak acceleration, floored as the Object Container floors it."""
    return math.log(max(float(action.max_acceleration), MIN_ACCELERATION))


def _normal_score(p: float) -> float:
    """The standard normal deviate whose upper tail is ``p`` (``0 < p < 1``, clipped)."""
    p = min(max(p, 1e-300), 1.0 - 1e-16)
    return -_NORMAL.inv_cdf(p)


def _normal_sf(z: float) -> float:
    """Upper tail of the standard normal beyond ``z``."""
    return 0.5 * math.erfc(z / math.sqrt(2.0))


#: Grid step (standard deviations) of :func:`nested_run_tail`'s densities.
_NESTED_STEP = 0.025
#: Normal deviates at which :func:`run_multiplicity` tabulates its factor (interpolated between).
_NESTED_Z = tuple(0.1 * i for i in range(91))  # 0 .. 9


def nested_run_tail(z: float, runs: int) -> float:
    """``P(max_{r=1..runs} S_r / sqrt(r) >= z)``, ``S_r`` the sum of ``r`` independent standard normals.

    The probability that any of the nested runs of one action and its
    ``r - 1`` predecessors reaches the standard deviate ``z``, when nothing
    changed: the runs share their actions (a run of three is a run of two
    and one more), so it is well below ``runs`` times the one run's tail
    (Bonferroni). Deterministic: the density of the surviving partial sums
    is propagated on a grid (step :data:`_NESTED_STEP`), and the first
    crossing at each ``r`` summed (no difference of nearly equal numbers).

    Parameters
    ----------
    z : float
        The deviate (>= 0).
    runs : int
        Number of nested runs (>= 1).

    Returns
    -------
    float
        The tail probability, between ``P(Z >= z)`` and ``runs`` times it.
    """
    h = _NESTED_STEP
    total = _normal_sf(z)
    if runs <= 1:
        return total
    lo = -8.0 * math.sqrt(runs)
    grid = np.arange(lo, z * math.sqrt(runs) + h, h)  # shape (n,)
    kernel = np.exp(-0.5 * (np.arange(-8.0, 8.0 + h / 2, h)) ** 2) / math.sqrt(2 * math.pi)  # shape (k,)
    dens = np.where(grid < z, np.exp(-0.5 * grid ** 2) / math.sqrt(2 * math.pi), 0.0)  # S_1, below z
    erfc = np.frompyfunc(math.erfc, 1, 1)
    for r in range(2, runs + 1):
        bound = z * math.sqrt(r)
        # crossing at r: the survivors' next step takes them to the bound or above
        up = erfc((bound - grid) / math.sqrt(2.0)).astype(float) * 0.5  # shape (n,)
        total += h * float(np.dot(dens, up))
        if r < runs:
            half = (len(kernel) - 1) // 2
            dens = h * np.convolve(dens, kernel)[half:half + len(grid)]  # S_r on the grid
            dens[grid >= bound] = 0.0
    return min(total, runs * _normal_sf(z))


@cache
def _nested_table(runs: int) -> np.ndarray:
    """``ln(nested_run_tail(z, runs) / P(Z >= z))`` at :data:`_NESTED_Z`, shape ``(91,)``."""
    return np.array([math.log(nested_run_tail(z, runs) / _normal_sf(z)) for z in _NESTED_Z])


def run_multiplicity(p: float, runs: int) -> float:
    """The probability that the most surprising of ``runs`` nested runs is as surprising as ``p``.

    ``p`` is the smallest upper-tail probability among the runs of the last
    ``r = 1 .. runs`` actions; under "nothing changed" their deviates are
    nested sums (:func:`nested_run_tail`), so the chance that the smallest is
    at most ``p`` is ``nested_run_tail(z, runs)`` with ``P(Z >= z) = p``: at
    7-9 bits about 2.9 times ``p`` for four runs, where the Bonferroni bound
    says 4. The common uncertainty of the expectation only correlates the
    runs more, so this is still an upper bound (Slepian; the grid's error
    is under 1 %). Tabulated in ``z`` and interpolated. Used with
    ``run_correction`` ``"nested"`` (not the default).

    Parameters
    ----------
    p : float
        In ``(0, 1]``.
    runs : int

    Returns
    -------
    float
        ``p`` times a factor between 1 and ``runs`` (at most 1).
    """
    if runs <= 1 or p >= 0.5:
        return min(1.0, runs * p) if runs > 1 else p
    z = _normal_score(p)
    table = _nested_table(int(runs))
    factor = math.exp(float(np.interp(z, _NESTED_Z, table)))
    return min(1.0, factor * p)


def combine_tails(peak: float, duration: float | None, params: SurpriseParams) -> float:
    """One upper-tail probability of a faster transport from its peak's and its duration's (Stouffer).

    Each tail (the peak's upper one, the duration's lower one: less time is
    faster) is turned into a normal deviate, and the two are summed with the
    assumed correlation ``rho = duration_correlation``:
    ``z = (z_peak + z_duration) / sqrt(2 + 2 rho)``. Without a duration the
    peak's tail itself.
    """
    if duration is None:
        return peak
    z = (_normal_score(peak) + _normal_score(duration)) / math.sqrt(2.0 + 2.0 * params.duration_correlation)
    return _normal_sf(z)


def _upper(t: StudentT, x: float, *, sign: float = 1.0) -> float:
    """Tail probability of ``sign * (X - loc)`` beyond ``sign * (x - loc)`` (the upper one for ``sign`` 1)."""
    return student_t_sf(sign * (x - t.loc) / t.scale, t.dof)


def acceleration_score(action: ActionRecord, container: ObjectContainer, params: SurpriseParams, *,
                       scene: Sequence[ObjectContainer] = (),
                       recent: Sequence[RecentAction] = (),
                       durations: DurationExpectation | None = None) -> PropertyScore:
    """The tempo of an action (peak acceleration and duration), alone and with the object's last actions.

    Each run of the last ``r = 1 .. sequence_actions`` actions (this one last)
    is predicted from the object's actions before the run: every action of it
    by the Student-t predictive of its mode and path shape (:func:`peak_predictive`:
    the path's offset and scale pooled over the scene's objects), and their summed
    residual by the predictive of a sum (the noise of each plus the
    uncertainty of the means it is expected from: shared by the run's actions
    of one mode, independent between modes; ``run_mean_by_key``). Where the object's durations are known
    (``durations``, ``use_duration``), the run's durations are judged the same
    way (:meth:`DurationExpectation.predictive`; shorter is faster), and the
    two upper tails are combined into one (:func:`combine_tails`): the same
    distance in less time is a faster transport, and a measured peak alone is
    noisy (a camera's more than a marker rig's); a duration's mean is one per
    mode, path shape and rotation. The score is the surprisal of the chance
    that the most surprising of the ``R`` runs looked at is as surprising as
    it is when nothing changed, bounded by Bonferroni: ``-log2(R min_r p_r)``
    (``run_correction`` ``"nested"``: the nested runs' tail ``F_R(min_r p_r)``,
    :func:`run_multiplicity`): a moderate speed-up over two or three actions is as much
    news as one extreme peak, and one peak is not more news because runs were
    looked at too. Only a faster action than
    expected can be a surprise (a gentler one scores at most 1 bit).

    Parameters
    ----------
    action : ActionRecord
    container : ObjectContainer
        The object's expectation (its container in its current state, with
        the actions an open hypothesis holds); ``recent`` are in it.
    scene : sequence of ObjectContainer
        The scene's containers (every object, every state) for the pooled scale.
    recent : sequence of RecentAction
        The object's last actions before this one, oldest first.
    durations : DurationExpectation, optional
        The object's durations as expected (``None``: the peaks alone).

    Returns
    -------
    PropertyScore
        ``support``: the actions of the most surprising run that are each in the
        upper tail by at least half the threshold (this one included).
    """
    priors: dict[tuple[str, str | None], tuple[dict[str, float], tuple[float, float]]] = {}

    def predict(m: str, path: str | None, removed: Sequence[tuple[str, str | None, float]] = ()) -> StudentT:
        if (m, path) not in priors:  # the scene's part does not change within one judgement
            priors[m, path] = peak_prior(scene, m, path, params)
        return peak_predictive(container, params, m, path, scene, remove=removed, prior=priors[m, path])

    timed = durations if params.use_duration else None

    def predict_duration(m: str, path: str | None, rot: bool,
                         removed: Sequence[tuple[str, str | None, bool, float]] = ()) -> StudentT | None:
        if timed is None:
            return None
        key = duration_key(m, path, rot)
        return timed.predictive(m, path, rot, params, [d for rm, rp, rr, d in removed
                                                       if duration_key(rm, rp, rr) == key])

    x = log_peak(action)
    d = log_duration(action)
    single = predict(action.mode, action.path)
    single = StudentT(min(single.dof, params.peak_dof), single.loc, single.scale)  # people's peaks vary
    rotated = bool(action.rotation)
    single_d = predict_duration(action.mode, action.path, rotated)
    if single_d is not None:
        single_d = StudentT(min(single_d.dof, params.peak_dof), single_d.loc, single_d.scale)
    up = combine_tails(_upper(single, x), None if single_d is None else _upper(single_d, d, sign=-1.0), params)
    direction = "faster" if up <= 0.5 else "slower"
    tail = up if up <= 0.5 else 1.0 - up
    support = 1
    runs = 1
    if direction == "slower":  # gentler than expected is no hazard and no news: never a surprise
        best = max(tail, 0.5)
    else:
        best, best_r = tail, 1
        earlier = list(recent)[-(params.sequence_actions - 1):] if params.sequence_actions > 1 else []
        for r in range(2, len(earlier) + 2):
            window = earlier[len(earlier) - (r - 1):]
            removed = [(w.mode, w.path, w.counted_x) for w in window]  # as the expectation counts them
            with_d = timed is not None and all(w.log_duration is not None for w in window)
            removed_d = [(w.mode, w.path, w.rotated, float(w.counted_d)) for w in window] if with_d else []
            resid, noise, dof = 0.0, 0.0, math.inf
            resid_d, noise_d, dof_d = 0.0, 0.0, math.inf
            # the mean's error is common to the run's actions of one mode (a peak's level)
            # and of one duration key; those of different ones are independent
            common: dict[str, float] = {}
            common_d: dict[str, float] = {}
            singles = []
            members = [(w.mode, w.path, w.rotated, w.log_acceleration, w.log_duration) for w in window]
            for m, path, rot, xi, di in [*members, (action.mode, action.path, rotated, x, d)]:
                t = predict(m, path, removed)
                kappa = 1.0 + _moments(container, m, [(rm, rx) for rm, _, rx in removed])[0][0]
                sigma = t.scale / math.sqrt(1.0 + 1.0 / kappa)  # the noise; the rest is the mean's
                resid += min(xi - t.loc, params.run_clip * t.scale)  # one peak is no sustained shift
                noise += sigma * sigma
                g = m if params.run_mean_by_key else ""
                common[g] = common.get(g, 0.0) + sigma / math.sqrt(kappa)
                dof = min(dof, t.dof)
                tail_d = None
                if with_d:
                    td = predict_duration(m, path, rot, removed_d)
                    if td is None:
                        with_d = False
                    else:
                        key = duration_key(m, path, rot)
                        n_d = sum(1 for rm, rp, rr, _ in removed_d if duration_key(rm, rp, rr) == key)
                        kappa_d = 1.0 + timed.own.get(key, (0.0,))[0] - n_d
                        sigma_d = td.scale / math.sqrt(1.0 + 1.0 / kappa_d)
                        resid_d += min(td.loc - float(di), params.run_clip * td.scale)  # shorter: faster
                        noise_d += sigma_d * sigma_d
                        g = key if params.run_mean_by_key else ""
                        common_d[g] = common_d.get(g, 0.0) + sigma_d / math.sqrt(kappa_d)
                        dof_d = min(dof_d, td.dof)
                        tail_d = _upper(td, float(di), sign=-1.0)
                singles.append(combine_tails(_upper(t, xi), tail_d, params))
            runs += 1
            var_mean = sum(c * c for c in common.values())
            var_mean_d = sum(c * c for c in common_d.values())
            p_d = student_t_sf(resid_d / math.sqrt(noise_d + var_mean_d), dof_d) if with_d else None
            p = combine_tails(student_t_sf(resid / math.sqrt(noise + var_mean), dof), p_d, params)
            if p < best:
                best, best_r = p, r
                support = 1 + sum(1 for tl in singles[:-1]
                                  if tl < 0.5 and _bits(tl) >= 0.5 * params.acceleration_bits)
        best = min(1.0, run_multiplicity(best, runs) if params.run_correction == "nested" else runs * best)
        if best_r == 1:
            support = 1
    score = _bits(best)
    expected: dict[str, Any] = {"median": round(math.exp(single.loc), 3)}
    if score >= params.acceleration_bits:  # the quantiles cost: only for a surprise
        expected = {"p05": round(math.exp(single.quantile(0.05)), 3), **expected,
                    "p95": round(math.exp(single.quantile(0.95)), 3)}
        if direction == "faster" and best_r > 1:
            expected["actions"] = best_r
    expected["classes"] = _class_distribution(container)
    return PropertyScore("acceleration_change", score, expected, round(float(action.max_acceleration), 6),
                         direction, support=support, single=_bits(tail))


def _class_distribution(container: ObjectContainer) -> dict[str, float]:
    table = container.acceleration_table().sum(axis=1)
    alpha = table + 0.5
    return {str(i + 1): _round(v / alpha.sum()) for i, v in enumerate(alpha)}


# --------------------------------------------------------------- judgement
def judge_action(action: ActionRecord, container: ObjectContainer | None,
                 areas: OnlineLocationAreas, area_of: Callable[[str], str | None],
                 params: SurpriseParams, *, scene: Sequence[ObjectContainer] = (),
                 recent: Sequence[RecentAction] = ()) -> ActionJudgement:
    """Score every property of ``action`` against the prediction made before it is learned.

    Parameters
    ----------
    action : ActionRecord
        Classified, not yet learned (its areas not yet assigned).
    container : ObjectContainer or None
        The object's container in its current state (``None``: the object is
        new, nothing is expected and nothing surprises).
    areas : OnlineLocationAreas
        The scene's Location Areas before the action.
    area_of : callable
        Area id -> the id it goes by now (fusions).
    params : SurpriseParams
    scene : sequence of ObjectContainer
        The scene's containers (every object in every state; the object's own
        current one may be among them): the level above the object, for the
        mode (:func:`mode_score`) and the scale of the peaks
        (:func:`acceleration_score`). Empty: the object alone.
    recent : sequence of RecentAction
        The object's last actions (oldest first), for the runs.

    Returns
    -------
    ActionJudgement
    """
    start = areas.assign(action.start_position) if areas.areas_ else None
    end = areas.assign(action.end_position) if areas.areas_ else None
    judgement = ActionJudgement(action.object, start, end)
    if container is None:
        return judgement
    known = [a.id for a in areas.areas_]
    weights = state_weights(container, params)
    judgement.state_weights = weights
    scores = judgement.scores

    # where: the start, then the end given the start
    if start is None:
        p = _new_start(container, params)
        scores["start"] = PropertyScore("unknown_area", _bits(p), {"known": _round(1 - p),
                                                                   "new": _round(p)}, None)
    dist, p_new = _target_distribution(container, start, known, area_of, params)
    if end is None:
        scores["unknown_area"] = PropertyScore("unknown_area", _bits(p_new), _listed(dist, p_new),
                                               None)
    else:
        scores["unexpected_target"] = PropertyScore("unexpected_target", _bits(dist.get(end, 0.0)),
                                                    _listed(dist, p_new), end)

    # mode and path: the connection's counts first, the object's as their prior
    connection = None
    if start is not None and end is not None:
        connection = container.connection_counts(area_of).get((start, end))
    scores["mode_change"] = mode_score(action, container, connection, weights, params,
                                       scene=scene, recent=recent)
    k_arb = sum(int(c["arbitrary"]) for c in container.connections.values())
    p_arb = (k_arb + 0.5) / (sum(int(c["count"]) for c in container.connections.values()) + 1.0)
    if connection is not None and connection["count"] > 0:
        p_arb = (connection["arbitrary"] + params.edge_weight * p_arb) / (connection["count"]
                                                                           + params.edge_weight)
    arbitrary = action.path == "arbitrary"
    scores["path_change"] = PropertyScore(
        "path_change", _bits(p_arb if arbitrary else 1 - p_arb),
        {"constrained": _round(1 - p_arb), "arbitrary": _round(p_arb)}, action.path)

    # rotation: object-centric (the Object Container)
    p_rot = rotation_probability(container, weights, params, scene)
    rotated = bool(action.rotation)
    scores["rotation_change"] = PropertyScore(
        "rotation_change", _bits(p_rot if rotated else 1 - p_rot),
        {"true": _round(p_rot), "false": _round(1 - p_rot)}, rotated)

    # peak acceleration, alone and over the object's last actions
    scores["acceleration_change"] = acceleration_score(action, container, params, scene=scene,
                                                       recent=recent)
    return judgement
