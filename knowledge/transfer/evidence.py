"""Evidence carried to another scene, discounted into whole pseudo-counts.

Transferred evidence is a prior: counts multiplied by ``discount`` (the
transfer's ``evidence_discount * match score``), so the target's own
observations soon outweigh them. The counts must stay **integers**: the Object
Container (its acceleration table, ``connections``, ``rotation_count``, and
``n_actions`` that its sketch must hold as many values as), the Functionality
Map's queries (``targets``, ``property_counts``, ``area_signatures`` read
``int(count)``), the surprise predictor (``mode_counts`` reads ``int``), the
revision records and the store's counter columns all read counts as ints, and
a fractional count would be truncated there. So a discounted count is rounded:

* :func:`ranked_round` -- a connection's count ``c`` becomes
  ``max(1, round(c * discount))``, raised where needed so that among the
  connections of one object from one start area a larger source count stays
  larger (and equal ones equal): rounding never changes which target is the
  most probable. A connection the source saw once comes over once;
* :func:`apportion` -- the parts of a count (lift / push, the acceleration
  table, grasps, ...) are shared out by the largest remainder so they add up to
  the rounded total exactly, as a container's consistency checks demand. A
  minority part whose share is below one unit can get none (three lifts and
  one push at discount 0.5: ``2`` with lift/push ``2/0``; docs/transfer.md).

The per-action maximal accelerations (a sketch that must hold ``n_actions``
values) are represented by ``n'`` evenly spaced quantiles of the source's,
from its smallest to its largest (one value: the largest), so the maximum and
the spread are kept; the log-acceleration moments keep their mean and
variance with ``n'`` observations.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from knowledge.acceleration_classes.sketch import LogHistogram
from knowledge.errors import ConfigurationError
from knowledge.maps.functionality_map import PROPERTIES, _merge_edge_data
from knowledge.maps.handling_prior import HandlingPrior
from knowledge.maps.object_container import ROTATION, ObjectContainer, connection_key, level_count

#: ``(n, mean, m2)`` running moments (Welford / Chan).
Moments = tuple[float, float, float]


def round_half_up(x: float) -> int:
    """``floor(x + 1/2)`` (``round`` would round 2.5 to 2)."""
    return int(math.floor(x + 0.5))


def apportion(counts: Sequence[float], total: int) -> list[int]:
    """Integers proportional to ``counts`` that add up to ``total`` (largest remainder).

    Parameters
    ----------
    counts : sequence of float
        Non-negative.
    total : int
        >= 0.

    Returns
    -------
    list of int
        Zero where ``counts`` is zero; ties of the remainder go to the larger
        count, then to the earlier position.
    """
    c = [float(v) for v in counts]
    if total < 0 or any(v < 0 for v in c):
        raise ConfigurationError(f"apportion: expected counts >= 0 and a total >= 0, got {c} and {total}")
    s = sum(c)
    if total == 0 or s <= 0:
        return [0] * len(c)
    if total == s and all(v == int(v) for v in c):  # nothing to share out
        return [int(v) for v in c]
    if total == 1:  # the largest count, the earliest of equal ones
        top = max(range(len(c)), key=lambda i: (c[i], -i))
        return [int(i == top) for i in range(len(c))]
    quota = [v * total / s for v in c]
    out = [int(math.floor(q)) for q in quota]
    rest = total - sum(out)
    if rest > 0:
        order = sorted(range(len(c)), key=lambda i: (-(quota[i] - out[i]), -c[i], i))
        for i in order[:rest]:
            out[i] += 1
    return out


def ranked_round(values: Sequence[int], discount: float) -> list[int]:
    """Discounted whole counts that keep the order of ``values`` (see the module docstring).

    Parameters
    ----------
    values : sequence of int
        Counts >= 0.
    discount : float
        In (0, 1].

    Returns
    -------
    list of int
        0 for 0; else ``max(1, round_half_up(v * discount))``, raised so that
        ``v_i > v_j`` gives a larger result (never above ``v``).
    """
    out_for: dict[int, int] = {}
    prev = 0
    for v in sorted({int(v) for v in values if int(v) > 0}):
        r = max(1, round_half_up(v * discount), prev + 1)
        out_for[v] = min(r, v)
        prev = out_for[v]
    return [out_for.get(int(v), 0) for v in values]


def ranked_round_groups(values: Sequence[int], groups: Sequence[Any], discount: float) -> list[int]:
    """:func:`ranked_round` within each group (e.g. the connections of one start area)."""
    out = [0] * len(values)
    members: dict[Any, list[int]] = {}
    for k, g in enumerate(groups):
        members.setdefault(g, []).append(k)
    for idx in members.values():
        for k, r in zip(idx, ranked_round([values[k] for k in idx], discount), strict=True):
            out[k] = r
    return out


def combine_moments(a: Moments, b: Moments) -> Moments:
    """``(n, mean, m2)`` of the union of two samples (Chan et al.)."""
    na, ma, sa = a
    nb, mb, sb = b
    n = na + nb
    if n <= 0:
        return (0.0, 0.0, 0.0)
    delta = mb - ma
    return (float(n), float(ma + delta * nb / n), float(sa + sb + delta * delta * na * nb / n))


def scaled_moments(m: Moments, n_new: float) -> Moments:
    """The same mean and variance with ``n_new`` observations (``(0, 0, 0)`` for none)."""
    n, mean, m2 = m
    if n <= 0 or n_new <= 0:
        return (0.0, 0.0, 0.0)
    return (float(n_new), float(mean), float(m2 * n_new / n))


# ------------------------------------------------------------------- edges
def pool_edges(edges: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """The counts and pick-up statistics of all of ``edges`` in one record (the inputs unchanged).

    Returns
    -------
    dict
        ``count``, each property's value counts and ``pickup_speed`` (no ends, no relevance).
    """
    out: dict[str, Any] | None = None
    for e in edges:
        if out is None:
            out = {"count": int(e["count"]), **{p: dict(e[p]) for p in PROPERTIES},
                   "pickup_speed": dict(e["pickup_speed"])}
        else:
            _merge_edge_data(out, e)
    if out is None:
        raise ConfigurationError("pool_edges: no edge")
    return out


def apportion_rows(counts: np.ndarray, totals: np.ndarray) -> np.ndarray:
    """:func:`apportion` of every row of ``counts`` to its total at once (the same rule and ties).

    Parameters
    ----------
    counts : ndarray, shape (E, g)
        Non-negative, each row with a positive sum.
    totals : ndarray of int, shape (E,)

    Returns
    -------
    ndarray of int, shape (E, g)
    """
    c = np.asarray(counts, dtype=float)
    t = np.asarray(totals, dtype=float)[:, None]
    quota = c * t / c.sum(axis=1, keepdims=True)
    out = np.floor(quota)
    rest = (t[:, 0] - out.sum(axis=1)).astype(int)
    idx = np.broadcast_to(np.arange(c.shape[1]), c.shape)
    order = np.lexsort((idx, -c, -(quota - out)), axis=-1)  # remainder, then count, then position
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.broadcast_to(np.arange(c.shape[1]), c.shape), axis=-1)
    return (out + (rank < rest[:, None])).astype(int)


def discounted_edges(edges: Sequence[Mapping[str, Any]], counts: Sequence[int]) -> list[dict[str, Any]]:
    """Edge records of ``counts[k]`` pseudo-actions each in edge ``k``'s proportions (no ends yet).

    Parameters
    ----------
    edges : sequence of mapping
        Pooled edge records (:func:`pool_edges`): ``count``, the properties'
        value counts, ``pickup_speed``.
    counts : sequence of int
        The discounted counts (>= 1).

    Returns
    -------
    list of dict
        ``count``, every property's values apportioned to it
        (:func:`apportion_rows`), ``relevance``, and the pick-up speed
        statistics with the same mean, spread and range and ``n = count``.
        Give each its ends, object and grasp with :func:`edge_record`.
    """
    if not edges:
        return []
    total = np.asarray(counts, dtype=int)
    parts = {}
    for prop, values in PROPERTIES.items():
        c = np.array([[float(e[prop].get(v, 0)) for v in values] for e in edges])
        parts[prop] = apportion_rows(c, total).tolist()
    out = []
    for k, e in enumerate(edges):
        n = int(total[k])
        rec: dict[str, Any] = {"count": n}
        for prop, values in PROPERTIES.items():
            rec[prop] = dict(zip(values, parts[prop][k], strict=True))
        rec["relevance"] = {prop: {v: x / n for v, x in rec[prop].items()} for prop in PROPERTIES}
        ps = e["pickup_speed"]
        m = int(ps.get("n", 0))
        if m > 0:
            j = min(n, m)
            ps = {"n": j, "mean": float(ps["mean"]), "std": float(ps["std"]), "min": ps["min"],
                  "max": ps["max"], "m2": float(ps["m2"]) * j / m}
        rec["pickup_speed"] = dict(ps)
        out.append(rec)
    return out


def edge_record(template: Mapping[str, Any], *, source: str, target: str, object: str,
                grasp: str | None) -> dict[str, Any]:
    """A map edge record from a :func:`discounted_edges` template (its nested counts copied)."""
    out: dict[str, Any] = {"source": source, "target": target, "object": object, "grasp": grasp,
                           "count": template["count"]}
    for prop in PROPERTIES:
        out[prop] = dict(template[prop])
    out["relevance"] = {p: dict(v) for p, v in template["relevance"].items()}
    out["pickup_speed"] = dict(template["pickup_speed"])
    return out


# -------------------------------------------------------------- containers
def pool_containers(containers: Sequence[ObjectContainer], name: str,
                    area_of: Callable[[str], str | None]) -> ObjectContainer:
    """One container holding the evidence of several (objects of one class), areas renamed.

    Parameters
    ----------
    containers : sequence of ObjectContainer
        At least one. Their class is the first's; the state that of the one
        with the most actions; the prior the first one's that has one.
    name : str
        The pooled container's object.
    area_of : callable
        Source area id (as learned) -> target area id, ``None`` for an area
        left behind: connections touching one are dropped.

    Returns
    -------
    ObjectContainer
        A new container (the inputs are not changed).
    """
    if not containers:
        raise ConfigurationError("pool_containers: no container")
    first = containers[0]
    rows = max(c.n_acceleration_classes for c in containers)
    out = ObjectContainer(name, first.class_name, max(containers, key=lambda c: c.n_actions).state,
                          n_acceleration_classes=rows, rotation_threshold=first.rotation_threshold,
                          acceleration_quantile=first.acceleration_quantile)
    out.prior = next((c.prior for c in containers if c.prior is not None), None)
    sk = first.acceleration_sketch
    out.acceleration_sketch = LogHistogram(sk.relative_error, sk.low, sk.high,
                                           exact_capacity=sk.exact_capacity)
    table = np.zeros((rows, 2), dtype=int)
    grasps: Counter = Counter()
    for c in containers:
        out.n_actions += c.n_actions
        out.rotation_count += c.rotation_count
        out.unclassified_acceleration += c.unclassified_acceleration
        t = c.acceleration_table()
        table[: len(t)] += t
        grasps.update(c.grasps)
        out.acceleration_sketch.merge(c.acceleration_sketch)
        out.log_acceleration = combine_moments(out.log_acceleration, c.log_acceleration)
        for mode, m in c.log_acceleration_by_mode.items():
            out.log_acceleration_by_mode[mode] = combine_moments(
                out.log_acceleration_by_mode.get(mode, (0.0, 0.0, 0.0)), m)
        for key, m in c.log_acceleration_by_path.items():
            out.log_acceleration_by_path[key] = combine_moments(
                out.log_acceleration_by_path.get(key, (0.0, 0.0, 0.0)), m)
        for (s, e), counts in c.connection_counts().items():  # with "level" (level_count)
            s2, e2 = area_of(s), area_of(e)
            if s2 is None or e2 is None:
                continue
            into = out.connections.setdefault(connection_key(s2, e2),
                                              {"count": 0, "push": 0, "arbitrary": 0, "rotation": 0,
                                               "level": 0})
            for k, v in counts.items():
                into[k] = into.get(k, 0) + int(v)
    out._table = table
    out.grasps = grasps
    return out


def discounted_container(pooled: ObjectContainer, discount: float, *, prior: HandlingPrior | None,
                         class_name: str | None = None,
                         provenance: str = "transferred") -> ObjectContainer:
    """A container with the pooled evidence discounted into whole pseudo-observations.

    Parameters
    ----------
    pooled : ObjectContainer
        The evidence (from :func:`pool_containers`), areas already renamed.
    discount : float
        In (0, 1].
    prior : HandlingPrior or None
        The new container's prior (its state becomes the container's);
        ``None``: the pooled container's prior and state.
    class_name : str, optional
        The new container's class (default: the pooled one's).
    provenance : str
        Recorded in the container (``"transferred"`` or ``"class"``).

    Returns
    -------
    ObjectContainer
        ``n_actions = transferred_actions`` pseudo-observations: at least
        the connections' pseudo-counts and ``round(n * discount)``
        (at least 1 when the pooled container has any action).
    """
    cls = class_name if class_name is not None else pooled.class_name
    if prior is None:
        prior = pooled.prior
    out = ObjectContainer(pooled.object, cls, "default", n_acceleration_classes=pooled.n_acceleration_classes,
                          rotation_threshold=pooled.rotation_threshold,
                          acceleration_quantile=pooled.acceleration_quantile)
    if prior is not None and (cls is None or prior.class_name == cls):
        out.set_prior(prior)
    else:
        out.state = pooled.state
    out.provenance = provenance
    n = int(pooled.n_actions)
    if n == 0:
        return out
    # connections: ranked within each start area
    keys = sorted(pooled.connections)
    counts = [int(pooled.connections[k]["count"]) for k in keys]
    new_counts = ranked_round_groups(counts, [k.split(">", 1)[0] for k in keys], discount)
    for k, c, c2 in zip(keys, counts, new_counts, strict=True):
        if c2 <= 0:
            continue
        src = pooled.connections[k]
        conn = {"count": c2, **{p: min(c2, round_half_up(int(src.get(p, 0)) * c2 / c))
                                for p in ("push", "arbitrary", "rotation")}}
        # the actions that could have been pushes, at least the pushes (level_count)
        conn["level"] = max(min(c2, round_half_up(level_count(src) * c2 / c)), conn["push"])
        out.connections[k] = conn
    n2 = max(1, round_half_up(n * discount), sum(new_counts))
    n2 = min(n2, n)
    # the acceleration table with the unclassified actions, rotation split, shared out at once
    table = pooled.acceleration_table()
    unclassified = int(pooled.unclassified_acceleration)
    u_rot = min(max(int(pooled.rotation_count) - int(table[:, ROTATION].sum()), 0), unclassified)
    cells = [*table.reshape(-1).tolist(), unclassified - u_rot, u_rot]
    parts = apportion(cells, n2)
    out._table = np.array(parts[:-2], dtype=int).reshape(table.shape)
    out.unclassified_acceleration = parts[-2] + parts[-1]
    out.rotation_count = int(out._table[:, ROTATION].sum()) + parts[-1]
    out.n_actions = n2
    out.transferred_actions = n2
    # the per-action maxima: n2 evenly spaced quantiles (one: the largest)
    sk = pooled.acceleration_sketch
    if n2 == 1:
        values = [float(sk.max)]
    else:  # the sketch's values (exact while it keeps them), their quantiles at once
        values = np.quantile(np.asarray(sk.values(), dtype=float), np.linspace(0.0, 1.0, n2)).tolist()
    out.acceleration_sketch = LogHistogram(sk.relative_error, sk.low, sk.high,
                                           exact_capacity=sk.exact_capacity).add_many(values)
    out.log_acceleration = scaled_moments(pooled.log_acceleration, n2)
    modes = sorted(pooled.log_acceleration_by_mode)
    shares = apportion([pooled.log_acceleration_by_mode[m][0] for m in modes], n2)
    out.log_acceleration_by_mode = {m: scaled_moments(pooled.log_acceleration_by_mode[m], k)
                                    for m, k in zip(modes, shares, strict=True) if k > 0}
    paths = sorted(pooled.log_acceleration_by_path)
    shares = apportion([pooled.log_acceleration_by_path[m][0] for m in paths], n2)
    out.log_acceleration_by_path = {m: scaled_moments(pooled.log_acceleration_by_path[m], k)
                                    for m, k in zip(paths, shares, strict=True) if k > 0}
    gnames = sorted(pooled.grasps)
    gparts = apportion([*(pooled.grasps[g] for g in gnames), max(n - sum(pooled.grasps.values()), 0)],
                       n2)
    out.grasps = Counter({g: k for g, k in zip(gnames, gparts, strict=False) if k > 0})
    return out
