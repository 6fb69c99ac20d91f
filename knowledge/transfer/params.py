"""Parameters of the transfer to a similar scene (``docs/transfer.md``).

Kept free of imports beyond :mod:`knowledge.errors`: the presets import it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from knowledge.errors import ConfigurationError


@dataclass(frozen=True)
class TransferParams:
    """How surfaces are matched, when a transfer is refused, and what transferred evidence weighs.

    Attributes
    ----------
    min_match_score : float
        A target whose layout match score (:attr:`SurfaceMatch.score`, in
        [0, 1]) is below this is refused. 0.6, chosen on generated layouts
        (seeds 100-104, checked on 200-219, ``docs/transfer.md``): the same
        layout moved, turned by any angle, scaled 0.7-1.3 with 1 cm noise
        scores 0.87 or more, with two of five surfaces missing 0.68 or more, a
        kitchen of other boards at other heights 0.39 or less.
    evidence_discount : float
        In (0, 1]. Transferred counts are multiplied by
        ``discount = evidence_discount * match score`` (then rounded to whole
        pseudo-counts, see :mod:`knowledge.transfer.evidence`): with 0.5 a
        connection the source saw ten times comes over as about four or five.
    max_pseudo_actions : int
        At most this many pseudo-observations per target object (its
        discount is lowered to keep within it): the target's own observations
        outweigh a transferred object after at most this many actions.
    position_tolerance_m : float
        Standard deviation of a surface centre's residual after the
        transform, metres (target frame).
    size_tolerance : float
        Standard deviation of the log ratio of a surface's (scaled) extents.
    normal_tolerance_deg : float
        Standard deviation of the angle between a turned source normal and
        the target normal, degrees.
    scale_range : tuple of 2 floats
        Smallest and largest layout scale considered (the issue: +-30 %).
    min_pair_score : float
        A surface pair scoring below this after the transform is dropped
        (both surfaces unmatched).
    area_weight : float
        In [0, 1]: how much of a pair's score depends on the source's
        Location Areas landing on the target surface
        (``1 - area_weight + area_weight * share landing``).
    area_margin_m : float
        Margin around a surface within which an area still lands on it, metres.
    support_distance_m : float
        A source Location Area belongs to the surface below it when its
        centre is at most this far from the surface's plane, metres.
    max_candidates : int
        Assignments kept by the branch and bound for the final scoring.
    max_search_nodes : int
        Node budget of the branch and bound (the best found so far is used
        when it runs out; logged).
    """

    min_match_score: float = 0.6
    evidence_discount: float = 0.5
    max_pseudo_actions: int = 30
    position_tolerance_m: float = 0.05
    size_tolerance: float = 0.15
    normal_tolerance_deg: float = 10.0
    scale_range: tuple[float, float] = (0.6, 1.6)
    min_pair_score: float = 0.1
    area_weight: float = 0.5
    area_margin_m: float = 0.05
    support_distance_m: float = 0.10
    max_candidates: int = 16
    max_search_nodes: int = 50_000

    def __post_init__(self):
        for name in ("min_match_score", "area_weight", "min_pair_score"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
                raise ConfigurationError(f"transfer parameter {name} must be a number in [0, 1], "
                                         f"got {v!r}")
        d = self.evidence_discount
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not 0.0 < d <= 1.0:
            raise ConfigurationError(f"transfer parameter evidence_discount must be in (0, 1], got {d!r}")
        for name in ("position_tolerance_m", "size_tolerance", "normal_tolerance_deg",
                     "area_margin_m", "support_distance_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ConfigurationError(f"transfer parameter {name} must be a number > 0, got {v!r}")
        for name in ("max_pseudo_actions", "max_candidates", "max_search_nodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigurationError(f"transfer parameter {name} must be an integer >= 1, got {v!r}")
        try:
            lo, hi = (float(v) for v in self.scale_range)
        except (TypeError, ValueError):
            raise ConfigurationError(f"transfer parameter scale_range must be two numbers, "
                                     f"got {self.scale_range!r}") from None
        if not (0.0 < lo <= 1.0 <= hi and math.isfinite(hi)):
            raise ConfigurationError(f"transfer parameter scale_range must satisfy 0 < low <= 1 <= high, "
                                     f"got {self.scale_range!r}")
        object.__setattr__(self, "scale_range", (lo, hi))

    def discount(self, match_score: float) -> float:
        """``evidence_discount * match_score``: the factor on every transferred count."""
        return float(self.evidence_discount * min(max(float(match_score), 0.0), 1.0))
