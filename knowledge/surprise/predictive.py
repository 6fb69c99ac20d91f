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
  cup, whatever state it was registered in. Mode and path are connection
  properties: on a connection the object has used, its counts there come
  first, with the object-level predictive as a prior of weight ``edge_weight``.
  Without an Atlas class, Jeffreys' ``Beta(1/2, 1/2)``.
* **Peak acceleration.** A Normal-Inverse-Gamma model of
  ``ln(max_acceleration)``: its Student-t predictive has ``2 + n`` degrees of
  freedom and a scale that shrinks with evidence; the score is the surprisal
  of the upper tail beyond the observed value (a gentler action than expected
  scores at most 1 bit: no hazard, no surprise).

The thresholds were chosen on generated streams of seeds 100-104 (and one look
at 200-209) and are reported on seeds 300-309 (``bench/bench_surprise.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from knowledge.errors import ConfigurationError
from knowledge.maps.handling_prior import HandlingPrior
from knowledge.maps.object_container import MIN_ACCELERATION, ObjectContainer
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
        mode and path.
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

    def __post_init__(self):
        for name in ("unknown_area_bits", "target_bits", "mode_bits", "path_bits",
                     "rotation_bits", "acceleration_bits", "new_place_weight",
                     "known_place_weight", "edge_weight",
                     "acceleration_prior_scale", "acceleration_prior_dof"):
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
    """

    kind: str
    score: float
    expected: dict[str, Any]
    observed: Any
    direction: str | None = None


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
    """``(pushed, actions)`` of the container's counted connections."""
    push = n = 0
    for c in container.connections.values():
        push += int(c["push"])
        n += int(c["count"])
    return push, n


def state_weights(container: ObjectContainer, params: SurpriseParams) -> dict[str, float]:
    """Posterior weight of each Atlas state of the container's class given its evidence.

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


def acceleration_predictive(container: ObjectContainer, params: SurpriseParams,
                            mode: str | None = None) -> StudentT:
    """Normal-Inverse-Gamma posterior predictive of the next ``ln(max_acceleration)``.

    Prior: ``kappa_0 = 1``, ``2 alpha_0 = acceleration_prior_dof``, prior scale
    ``acceleration_prior_scale``, centred on the evidence's mean (on
    ``ln(prior.max_acceleration / 2)`` before any evidence, else ``ln 2``).

    Parameters
    ----------
    mode : {"lift", "push"}, optional
        Predict an action of this mode from the actions of that mode (a push
        is gentler than a lift); the prior is centred on all the actions' mean.
    """
    n, mean, m2 = container.log_acceleration
    if mode is not None:
        n_all, mean_all = n, mean
        n, mean, m2 = container.log_acceleration_by_mode.get(mode, (0.0, 0.0, 0.0))
        if n == 0 and n_all > 0:
            mean = mean_all
    kappa0, a0 = 1.0, 0.5 * params.acceleration_prior_dof
    b0 = a0 * params.acceleration_prior_scale ** 2
    if n > 0 or (mode is not None and container.log_acceleration[0] > 0):
        mu0 = mean
    elif container.prior is not None:
        mu0 = math.log(container.prior.max_acceleration / 2.0)
    else:
        mu0 = math.log(2.0)
    kappa = kappa0 + n
    mu = (kappa0 * mu0 + n * mean) / kappa
    a = a0 + 0.5 * n
    b = b0 + 0.5 * m2 + kappa0 * n * (mean - mu0) ** 2 / (2 * kappa)
    return StudentT(dof=2 * a, loc=mu, scale=math.sqrt(b * (kappa + 1) / (a * kappa)))


def _class_distribution(container: ObjectContainer) -> dict[str, float]:
    table = container.acceleration_table().sum(axis=1)
    alpha = table + 0.5
    return {str(i + 1): _round(v / alpha.sum()) for i, v in enumerate(alpha)}


# --------------------------------------------------------------- judgement
def judge_action(action: ActionRecord, container: ObjectContainer | None,
                 areas: OnlineLocationAreas, area_of: Callable[[str], str | None],
                 params: SurpriseParams) -> ActionJudgement:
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
    states = container.prior.states() if container.prior is not None else {}
    w = container.prior.weight if container.prior is not None else 0.0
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
    k_push, n_mode = mode_counts(container)
    p_push = _mixture_rate(k_push, n_mode, weights, states, lambda s: push_rate(s, params), w)
    k_arb = sum(int(c["arbitrary"]) for c in container.connections.values())
    p_arb = (k_arb + 0.5) / (n_mode + 1.0)
    if connection is not None and connection["count"] > 0:
        kappa = params.edge_weight
        p_push = (connection["push"] + kappa * p_push) / (connection["count"] + kappa)
        p_arb = (connection["arbitrary"] + kappa * p_arb) / (connection["count"] + kappa)
    pushed = action.mode == "push"
    scores["mode_change"] = PropertyScore(
        "mode_change", _bits(p_push if pushed else 1 - p_push),
        {"lift": _round(1 - p_push), "push": _round(p_push)}, action.mode)
    arbitrary = action.path == "arbitrary"
    scores["path_change"] = PropertyScore(
        "path_change", _bits(p_arb if arbitrary else 1 - p_arb),
        {"constrained": _round(1 - p_arb), "arbitrary": _round(p_arb)}, action.path)

    # rotation: object-centric (the Object Container)
    p_rot = _mixture_rate(int(container.rotation_count), int(container.n_actions), weights, states,
                          lambda s: rotation_rate(s, params), w)
    rotated = bool(action.rotation)
    scores["rotation_change"] = PropertyScore(
        "rotation_change", _bits(p_rot if rotated else 1 - p_rot),
        {"true": _round(p_rot), "false": _round(1 - p_rot)}, rotated)

    # peak acceleration
    t = acceleration_predictive(container, params, action.mode)
    acc = float(action.max_acceleration)
    tail, direction = t.tail(math.log(max(acc, MIN_ACCELERATION)))
    if direction == "slower":  # gentler than expected is no hazard and no news: never a surprise
        tail = max(tail, 0.5)
    expected: dict[str, Any] = {"median": round(math.exp(t.loc), 3)}
    if _bits(tail) >= params.acceleration_bits:  # the quantiles cost: only for a surprise
        expected = {"p05": round(math.exp(t.quantile(0.05)), 3), **expected,
                    "p95": round(math.exp(t.quantile(0.95)), 3)}
    expected["classes"] = _class_distribution(container)
    scores["acceleration_change"] = PropertyScore("acceleration_change", _bits(tail), expected,
                                                  round(acc, 6), direction)
    return judgement
