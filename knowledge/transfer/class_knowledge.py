"""Class knowledge across scenes: what the memory learned about an object class, pooled.

Issue 10, section 3. An object new to a scene but of a class the Working
Memory has seen in other scenes starts from what was learned about that class
there, and from the Atlas only where the memory knows nothing of the class.
This module is the arithmetic (NumPy only, no database): the store
(:meth:`working_memory.store.WorkingMemory.class_prior`) reads the Object
Container records of the class's objects in the other scenes and asks
:func:`pool_containers` and :func:`class_prior` for the prior to register the
new object with.

**Pooling.** Over the containers of one class in one state (each an
:meth:`~knowledge.maps.object_container.ObjectContainer.to_dict` record), each
weighted by the actions observed in its own scene, ``n_i = n_actions -
transferred_actions``: neither the pseudo-observations of a container's prior
nor those a transfer carried over are evidence of their own (the source's
objects are pooled themselves); a container with ``n_i = 0`` is left out.

* ``n = sum n_i`` observed actions, of ``n_objects`` objects in ``n_scenes`` scenes;
* rotation fraction ``sum n_i f_i / n``, ``f_i = rotation_count_i / n_actions_i``
  (for a container without transferred actions simply its rotation count);
* maximal acceleration: the action-weighted mean of the containers' robust
  maxima (their ``acceleration_quantile`` quantile of the per-action maxima,
  what a container's own ``acceleration_limit`` uses);
* mode counts (from the per-mode log-acceleration moments) and grasp counts, summed.

**The prior.** :func:`class_prior` turns that into a
:class:`~knowledge.maps.handling_prior.HandlingPrior` whose weight is the pooled
evidence *discounted like transferred evidence*: ``w = min(discount * n,
max_weight)`` pseudo-observations, with ``discount`` the transfer's
:attr:`~knowledge.transfer.params.TransferParams.evidence_discount` (a class
has no layout match, so no match score lowers it further) and ``max_weight``
its :attr:`~knowledge.transfer.params.TransferParams.max_pseudo_actions`: a
class seen a thousand times elsewhere does not drown the object's own
observations, which outweigh the class knowledge after at most that many
actions. ``allow_rotation`` is the
pooled fraction against the containers' rotation threshold, ``mode`` the
most observed mode, ``grasp`` the grasp the scene names, else the most used
one, else the Atlas's; the approach vector and the states the memory has not
observed come from the Atlas prior.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from knowledge.maps.handling_prior import HandlingPrior

#: Default cap of a class prior's weight, pseudo-observations (``TransferParams.max_pseudo_actions``).
MAX_WEIGHT = 30.0
#: Default evidence discount (``TransferParams.evidence_discount``).
DEFAULT_DISCOUNT = 0.5
#: Rotation threshold of a container record that does not say its own.
DEFAULT_ROTATION_THRESHOLD = 0.25


@dataclass(frozen=True)
class ClassEvidence:
    """What the memory observed of one object class in one state, pooled over objects and scenes.

    Attributes
    ----------
    class_name : str
    state : str
    n_actions : int
        Observed actions pooled.
    objects : tuple of (scene, object)
        The containers pooled.
    rotation_fraction : float
        Action-weighted fraction of actions with rotation.
    max_acceleration : float or None
        Action-weighted mean of the containers' robust maximal accelerations, m/s².
    rotation_threshold : float
        The containers' threshold (the first one's) for allowing rotation.
    modes : dict of str to int
        Actions per mode (``lift``, ``push``).
    grasps : dict of str to int
        Actions per grasp type.
    """

    class_name: str
    state: str
    n_actions: int
    objects: tuple[tuple[str, str], ...]
    rotation_fraction: float
    max_acceleration: float | None
    rotation_threshold: float = DEFAULT_ROTATION_THRESHOLD
    modes: dict[str, int] = field(default_factory=dict)
    grasps: dict[str, int] = field(default_factory=dict)

    @property
    def scenes(self) -> tuple[str, ...]:
        """The scenes pooled, sorted."""
        return tuple(sorted({scene for scene, _ in self.objects}))

    def to_json_dict(self) -> dict[str, Any]:
        """JSON-safe fields (``class``, ``state``, ``n_actions``, ``objects``, ``scenes``, ...)."""
        return {"class": self.class_name, "state": self.state, "n_actions": int(self.n_actions),
                "objects": [list(o) for o in self.objects], "scenes": list(self.scenes),
                "rotation_fraction": float(self.rotation_fraction),
                "max_acceleration": self.max_acceleration,
                "modes": dict(self.modes), "grasps": dict(self.grasps)}


def _mode_counts(record: Mapping[str, Any]) -> dict[str, int]:
    """Actions per mode of a container record (from its per-mode log-acceleration moments)."""
    out: dict[str, int] = {}
    for mode, moments in dict(record.get("log_acceleration_by_mode") or {}).items():
        n = int(round(float(moments[0]))) if moments else 0
        if n > 0:
            out[str(mode)] = n
    return out


def pool_containers(records: Iterable[tuple[str, Mapping[str, Any]]]) -> dict[tuple[str, str], ClassEvidence]:
    """Pool Object Container records by (class, state).

    Parameters
    ----------
    records : iterable of (scene, record)
        :meth:`ObjectContainer.to_dict` records with the scene each is of.
        Records without class or without actions observed in their own
        scene (``n_actions - transferred_actions``) are skipped.

    Returns
    -------
    dict of (class, state) to ClassEvidence
    """
    groups: dict[tuple[str, str], list[tuple[str, Mapping[str, Any]]]] = {}
    for scene, r in records:
        cls = r.get("class")
        n = int(r.get("n_actions") or 0) - int(r.get("transferred_actions") or 0)
        if cls is None or n <= 0:
            continue
        groups.setdefault((str(cls), str(r.get("state", "default"))), []).append((scene, r))
    out = {}
    for (cls, state), group in sorted(groups.items()):
        total = np.array([int(r["n_actions"]) for _, r in group], dtype=float)
        n = total - np.array([int(r.get("transferred_actions") or 0) for _, r in group], dtype=float)
        rot = np.array([int(r.get("rotation_count") or 0) for _, r in group], dtype=float) * n / total
        robust = np.array([np.nan if r.get("max_acceleration_robust") is None
                           else float(r["max_acceleration_robust"]) for _, r in group])
        known = np.isfinite(robust) & (robust > 0)
        acc = float(np.average(robust[known], weights=n[known])) if known.any() else None
        modes: dict[str, int] = {}
        grasps: dict[str, int] = {}
        for _, r in group:
            for m, k in _mode_counts(r).items():
                modes[m] = modes.get(m, 0) + k
            for g, k in dict(r.get("grasps") or {}).items():
                grasps[str(g)] = grasps.get(str(g), 0) + int(k)
        out[(cls, state)] = ClassEvidence(
            class_name=cls, state=state, n_actions=int(n.sum()),
            objects=tuple(sorted((scene, str(r.get("object"))) for scene, r in group)),
            rotation_fraction=float(rot.sum() / n.sum()), max_acceleration=acc,
            rotation_threshold=float(group[0][1].get("rotation_threshold")
                                     or DEFAULT_ROTATION_THRESHOLD),
            modes=dict(sorted(modes.items())), grasps=dict(sorted(grasps.items())))
    return out


def _most(counts: Mapping[str, int]) -> str | None:
    """The most counted key (ties: alphabetical), ``None`` when empty."""
    return min(counts, key=lambda k: (-counts[k], k)) if counts else None


def class_weight(n_actions: int, discount: float = DEFAULT_DISCOUNT,
                 max_weight: float = MAX_WEIGHT) -> float:
    """Pseudo-observations pooled evidence of ``n_actions`` counts for: ``min(discount * n, max_weight)``."""
    if not (0.0 <= discount <= 1.0):
        raise ValueError(f"discount must be in 0..1, got {discount}")
    if not max_weight >= 0:
        raise ValueError(f"max_weight must be >= 0, got {max_weight}")
    return float(min(discount * max(int(n_actions), 0), max_weight))


def _state_prior(ev: ClassEvidence, atlas: HandlingPrior | None, grasp: str | None,
                 weight: float) -> HandlingPrior:
    """One state's prior from its pooled evidence (Atlas fields where the evidence says nothing)."""
    acc = ev.max_acceleration
    if acc is None or not math.isfinite(acc) or acc <= 0:
        acc = atlas.max_acceleration if atlas is not None else 1.0
    mode = _most(ev.modes) or (atlas.mode if atlas is not None else "lift")
    chosen = grasp or _most(ev.grasps) or (atlas.grasp if atlas is not None else None)
    return HandlingPrior(
        class_name=ev.class_name, state=ev.state, max_acceleration=float(acc),
        allow_rotation=bool(ev.rotation_fraction >= ev.rotation_threshold), mode=mode,
        grasp=chosen, approach_vector=None if atlas is None else atlas.approach_vector,
        weight=weight)


def class_prior(evidence: Mapping[tuple[str, str], ClassEvidence], class_name: str | None,
                atlas_prior: HandlingPrior | None, *, grasp: str | None = None,
                discount: float = DEFAULT_DISCOUNT,
                max_weight: float = MAX_WEIGHT) -> tuple[HandlingPrior | None, ClassEvidence | None]:
    """The prior an object of ``class_name`` is registered with: class knowledge, else the Atlas.

    Parameters
    ----------
    evidence : mapping of (class, state) to ClassEvidence
        From :func:`pool_containers`.
    class_name : str or None
    atlas_prior : HandlingPrior or None
        The Atlas's registration prior of the class (default state, its other
        states as ``alternatives``), ``None`` when the Atlas does not know it.
    grasp : str, optional
        The grasp the scene names for the object (kept over the pooled one).
    discount, max_weight : float
        The weight rule (:func:`class_weight`).

    Returns
    -------
    prior : HandlingPrior or None
        ``atlas_prior`` itself when the memory has observed nothing of the
        class (in the default state); else the pooled prior of that state,
        whose ``alternatives`` are the Atlas's other states, each replaced by
        its pooled prior where the memory has observed the class in it.
    evidence : ClassEvidence or None
        The pooled evidence the prior rests on (``None``: the Atlas's prior).
    """
    if class_name is None:
        return atlas_prior, None
    state = atlas_prior.state if atlas_prior is not None else "default"
    ev = evidence.get((class_name, state))
    if ev is None:
        return atlas_prior, None
    atlas_states = atlas_prior.states() if atlas_prior is not None else {}
    main = _state_prior(ev, atlas_states.get(state), grasp,
                        class_weight(ev.n_actions, discount, max_weight))
    alternatives = []
    for name, alt in atlas_states.items():
        if name == state:
            continue
        other = evidence.get((class_name, name))
        alternatives.append(alt if other is None else
                            _state_prior(other, alt, grasp,
                                         class_weight(other.n_actions, discount, max_weight)))
    return replace(main, alternatives=tuple(alternatives)), ev
