"""Pushed vs lifted: does the object keep contact with its support (Section II-C-2-b)?

An object is pushed when its distance to the supporting surface, measured along
the surface normal, stays within ``+- tolerance_m`` (the paper: 5 mm) during the
whole action. The reference distance is the object's own at rest (the tracked
point is a marker on the object, not its bottom).

The supporting surface comes from the scene (the one under the object at the
start of the action); without scene surfaces it is estimated from the rest pose:
a plane through the resting object, normal opposite to gravity.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.features.preprocessing import moving_average
from knowledge.features.ragged import (
    Ranges,
    frozen_instance,
    range_median,
    range_quantile_nearest,
    range_reduce,
)
from knowledge.records.scene import Surface
from knowledge.records.segment import Segment
from knowledge.statistics import median, quantile_nearest
from knowledge.trajectories.trajectory import Trajectory


@dataclass(frozen=True)
class SupportParams:
    """Parameters of :func:`classify_support`.

    Attributes
    ----------
    tolerance_m : float
        Allowed change of the distance to the support, metres (paper: 0.005).
    smoothing_s : float
        Moving average over the distance signal before the test, seconds (0 = none).
    noise_factor : float
        When > 0 the tolerance grows to ``noise_factor * sigma`` where ``sigma``
        is the per-sample sensor noise of the distance signal, estimated from the
        signal itself (a stereo camera's depth noise is far above 5 mm). Sensor
        noise is not white (range-dependent bias, slow drift), so smoothing does
        not shrink it by ``sqrt(window)``; the raw sigma is the honest scale.
    quantile : float
        Quantile of ``|distance change|`` compared with the tolerance; 1.0 is the
        paper's "during the whole manipulation". A lift lasts most of an action,
        so a lower quantile ignores a few noisy samples without missing lifts.
    rest_window_s : float
        Length of the rests before the grasp and after the release whose median is
        the reference distance; 0 uses the first sample of the action.
    surface_margin_m : float
        How far outside a scene surface's extent the object may start and still be
        supported by it, metres.
    """

    tolerance_m: float = 0.005
    smoothing_s: float = 0.3
    noise_factor: float = 3.0
    quantile: float = 0.9
    rest_window_s: float = 0.5
    surface_margin_m: float = 0.05

    def __post_init__(self):
        if self.tolerance_m <= 0:
            raise ConfigurationError(f"support tolerance_m must be > 0, got {self.tolerance_m}")
        if not 0 < self.quantile <= 1:
            raise ConfigurationError(f"support quantile must be in (0, 1], got {self.quantile}")


@dataclass(frozen=True)
class SupportResult:
    """Outcome of :func:`classify_support`.

    Attributes
    ----------
    mode : {"push", "lift"}
    max_deviation_m : float
        Largest ``|distance change|`` to the support during the action, metres.
    tested_deviation_m : float
        The quantile of ``|distance change|`` that was compared with the tolerance.
    tolerance_m : float
        Tolerance used (after noise adaptation), metres.
    surface : str or None
        Name of the scene surface used, ``None`` when estimated from the rest pose.
    """

    mode: str
    max_deviation_m: float
    tested_deviation_m: float
    tolerance_m: float
    surface: str | None


def find_support(point: np.ndarray, surfaces: Sequence[Surface], margin_m: float = 0.05,
                 below_tolerance_m: float = 0.03) -> Surface | None:
    """The scene surface an object resting at ``point`` stands on.

    Parameters
    ----------
    point : ndarray, shape (3,)
        Resting position of the tracked point, metres.
    surfaces : sequence of Surface
    margin_m : float
        Extent margin, metres.
    below_tolerance_m : float
        How far below a surface the point may be (tracking error), metres.

    Returns
    -------
    Surface or None
        The closest surface below the point whose extent contains its projection.
    """
    best, best_d = None, np.inf
    p = np.asarray(point, float)[None, :]
    for s in surfaces:
        d = float(s.signed_distance(p)[0])
        if d >= -below_tolerance_m and d < best_d and bool(s.contains_projection(p, margin_m)[0]):
            best, best_d = s, d
    return best


def rest_bounds(t: np.ndarray, start: int, stop: int, window_s: float) -> tuple[int, int]:
    """Sample ranges of the rests just before and just after an action.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times of the body's whole trajectory, seconds.
    start, stop : int
        The action is samples ``start .. stop - 1``.
    window_s : float
        Length of each rest, seconds, measured from the last sample before the
        grasp back, and from the first sample after the release on.

    Returns
    -------
    i0, i1 : int
        The rest before is samples ``i0 .. start - 1``, the rest after
        ``stop .. i1 - 1``; ``i0 == start`` (``i1 == stop``) when there is none.
    """
    i0 = int(t.searchsorted(t[start - 1] - window_s, side="left")) if start > 0 else start
    i1 = int(t.searchsorted(t[stop] + window_s, side="right")) if stop < len(t) else stop
    return min(i0, start), max(i1, stop)


def _rest_reference(segment: Segment, rest_window_s: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Resting positions just before the grasp and just after the release.

    Returns ``(before, both)``, shapes (R1, 3) and (R, 3): the rest before the
    grasp (or after the release when there is none before) and both rests
    together; ``None`` when the recording has no samples outside the action or
    the window is 0.
    """
    if rest_window_s <= 0:
        return None
    body = segment.body
    i0, i1 = rest_bounds(body.t, segment.start, segment.stop, rest_window_s)
    parts = [p for p in (body.position[i0:segment.start], body.position[segment.stop:i1]) if len(p)]
    return (parts[0], np.concatenate(parts)) if parts else None


def noise_sigma(signal: np.ndarray) -> float:
    """Robust estimate of white noise on a smooth signal, same unit as ``signal``.

    Uses the median absolute second difference, which a smooth motion barely
    touches: ``sigma = 1.4826 * MAD(d2) / sqrt(6)``.

    Parameters
    ----------
    signal : ndarray, shape (T,)
    """
    if len(signal) < 5:
        return 0.0
    d2 = signal[2:] - 2 * signal[1:-1]
    d2 += signal[:-2]
    d2 -= median(d2)
    return float(1.4826 * median(np.abs(d2, out=d2)) / math.sqrt(6.0))


def classify_support(segment: Segment, params: SupportParams, *,
                     surfaces: Sequence[Surface] = (), up=(0.0, 0.0, 1.0),
                     trajectory: Trajectory | None = None,
                     smoothed_position: np.ndarray | None = None) -> SupportResult:
    """Decide whether an action pushed or lifted the object.

    Parameters
    ----------
    segment : Segment
        The action, with the rest before it when the recording has one.
    params : SupportParams
    surfaces : sequence of Surface
        Scene surfaces; empty to estimate the support from the rest pose.
    up : array_like, shape (3,)
        Unit vector opposite to gravity (normal of an estimated support).
    trajectory : Trajectory, optional
        The action's samples after preprocessing, if they differ from
        ``segment.trajectory`` (the reference rest pose still comes from the raw
        samples before the grasp).
    smoothed_position : ndarray, shape (T, 3), optional
        The action's positions already smoothed over ``params.smoothing_s``.

    Returns
    -------
    SupportResult
    """
    action = (trajectory if trajectory is not None else segment.trajectory).position
    rests = _rest_reference(segment, params.rest_window_s)
    start_rest, all_rest = rests if rests is not None else (action[:1], action[:1])
    period = (segment.body.sample_period if smoothed_position is None and params.smoothing_s > 0
              else None)
    return support_test(action, median(start_rest), all_rest, params, surfaces=surfaces, up=up,
                        smoothed_position=smoothed_position, sample_period=period)


def support_test(action: np.ndarray, start_point: np.ndarray, rest: np.ndarray,
                 params: SupportParams, *, surfaces: Sequence[Surface] = (), up=(0.0, 0.0, 1.0),
                 smoothed_position: np.ndarray | None = None,
                 sample_period: float | None = None) -> SupportResult:
    """The test of :func:`classify_support`, given the action's rest.

    Parameters
    ----------
    action : ndarray, shape (T, 3)
        The action's positions, metres.
    start_point : ndarray, shape (3,)
        Where the object rested before the action (median position), metres;
        picks the scene surface.
    rest : ndarray, shape (R, 3)
        Resting positions whose median distance to the support is the reference.
    params : SupportParams
    surfaces, up
        As for :func:`classify_support`.
    smoothed_position : ndarray, shape (T, 3), optional
        ``action`` smoothed over ``params.smoothing_s``.
    sample_period : float, optional
        Seconds; needed to smooth when ``smoothed_position`` is not given.

    Returns
    -------
    SupportResult
    """
    surface = find_support(start_point, surfaces, params.surface_margin_m) if surfaces else None
    normal = surface.normal if surface is not None else np.asarray(up, float)
    h = action @ normal
    h_ref = median(rest @ normal)
    sigma = noise_sigma(h) if params.noise_factor > 0 else 0.0
    if smoothed_position is not None:
        h = smoothed_position @ normal
    elif params.smoothing_s > 0:
        w = int(round(params.smoothing_s / sample_period))
        if w > 1:
            h = moving_average(h[:, None], w)[:, 0]
    dev = h - h_ref
    np.abs(dev, out=dev)
    tolerance = max(params.tolerance_m, params.noise_factor * sigma)
    if surface is not None:
        # Pushed objects stay on their surface: leaving its extent means lifted.
        off = ~surface.contains_projection(action, params.surface_margin_m)
        if off.any():
            dev = np.where(off, 1e9, dev)
    largest = float(dev.max())
    tested = quantile_nearest(dev, params.quantile) if params.quantile < 1 else largest
    return SupportResult(
        mode="push" if tested <= tolerance else "lift",
        max_deviation_m=largest,
        tested_deviation_m=tested,
        tolerance_m=float(tolerance),
        surface=surface.name if surface is not None else None,
    )


def find_supports(points: np.ndarray, surfaces: Sequence[Surface], margin_m: float = 0.05,
                  below_tolerance_m: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """:func:`find_support` of many points at once.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        Resting positions, metres.
    surfaces : sequence of Surface
    margin_m, below_tolerance_m : float
        As for :func:`find_support`, metres.

    Returns
    -------
    index : ndarray of int, shape (n,)
        Index into ``surfaces`` of each point's support, -1 for none.
    distance : ndarray, shape (n,)
        Signed distance to it, metres (``inf`` for none).
    """
    points = np.asarray(points, float)
    index = np.full(len(points), -1, dtype=np.intp)
    distance = np.full(len(points), np.inf)
    for i, s in enumerate(surfaces):
        d = s.signed_distance(points)
        better = (d >= -below_tolerance_m) & (d < distance) & s.contains_projection(points, margin_m)
        index[better] = i
        distance[better] = d[better]
    return index, distance


def may_stand(points: np.ndarray, height_m: float, tolerance_m: float, surfaces: Sequence[Surface],
              margin_m: float = 0.05, below_tolerance_m: float = 0.03) -> np.ndarray:
    """Whether an object that stands ``height_m`` above its support may be standing at each point.

    (``height_m``: the distance along the normal of :func:`find_support`'s
    surface of the object's tracked point -- a marker on it, not its bottom --
    where it stood.)

    A point may be a standing position when some scene surface under it (its
    extent, plus ``margin_m``, contains the point's projection, and the point
    is at most ``below_tolerance_m`` below it) is ``height_m +- tolerance_m``
    below it -- the object stands there as it stood before -- or when no scene
    surface is under it at all: the scene does not list every support (the
    floor, or a cupboard it does not know), and an object resting there is
    somewhere new, not in mid-air. A point above a known surface but not at
    the object's standing height over any of them is held in mid-air (a tool
    resting in a bowl while the hand keeps it).

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        Positions of the tracked point, metres.
    height_m : float
        The object's standing height, metres.
    tolerance_m : float
        Metres.
    surfaces : sequence of Surface
    margin_m, below_tolerance_m : float
        As for :func:`find_support`, metres.

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    points = np.asarray(points, float)
    under = np.zeros(len(points), dtype=bool)
    stands = np.zeros(len(points), dtype=bool)
    for s in surfaces:
        d = s.signed_distance(points)
        mine = (d >= -below_tolerance_m) & s.contains_projection(points, margin_m)
        under |= mine
        stands |= mine & (np.abs(d - height_m) <= tolerance_m)
    return stands | ~under


def _along(values: np.ndarray, lengths: np.ndarray, normals: np.ndarray,
           which: np.ndarray) -> np.ndarray:
    """``normals[which[i]] @ values[:, r]`` for the samples r of range i, shape (M,).

    ``values`` (3, M) holds the ranges' vectors as columns, end to end
    (``lengths[i]`` each); one matrix product per distinct normal.
    """
    if len(normals) == 1:
        return normals[0] @ values
    owner = np.repeat(which, lengths)
    out = np.empty(values.shape[1])
    for u in range(len(normals)):
        mine = np.flatnonzero(owner == u)
        out[mine] = normals[u] @ values[:, mine]
    return out


def support_test_batch(action: np.ndarray, offsets: np.ndarray, start_points: np.ndarray,
                       rest: np.ndarray, rest_offsets: np.ndarray, params: SupportParams, *,
                       surfaces: Sequence[Surface] = (), up=(0.0, 0.0, 1.0),
                       smoothed_position: np.ndarray | None = None) -> list[SupportResult]:
    """:func:`support_test` of every action.

    Parameters
    ----------
    action : ndarray, shape (3, N)
        The actions' positions as columns, end to end, metres.
    offsets : ndarray of int, shape (n + 1,)
        Action ``i`` is samples ``offsets[i] .. offsets[i + 1] - 1``, at least 5.
    start_points : ndarray, shape (n, 3)
        Each action's resting position before it, metres.
    rest : ndarray, shape (3, R)
        Each action's resting positions as columns, end to end (``rest_offsets``,
        (n + 1,); at least one per action).
    params : SupportParams
    surfaces, up
        As for :func:`classify_support`.
    smoothed_position : ndarray, shape (3, N), optional
        ``action`` smoothed over each action's ``round(params.smoothing_s / period)``
        samples; required when ``params.smoothing_s > 0``.

    Returns
    -------
    list of SupportResult, length n
        The per-action results: medians, quantiles and maxima are selected from
        the same numbers, which come from products with the surface normal (a
        unit of rounding apart).
    """
    if params.smoothing_s > 0 and smoothed_position is None:
        raise ValueError("support_test_batch: smoothed_position is required when smoothing_s > 0")
    n = len(offsets) - 1
    lengths = np.diff(offsets)
    which = (find_supports(start_points, surfaces, params.surface_margin_m)[0] if surfaces
             else np.full(n, -1, dtype=np.intp))
    # Normal k is surface k's, the last one `up` (no surface); only those in use.
    normals = np.array([s.normal for s in surfaces] + [np.asarray(up, float)])
    used, which_normal = np.unique(np.where(which >= 0, which, len(surfaces)), return_inverse=True)
    normals = normals[used]
    h = _along(action, lengths, normals, which_normal)
    h_ref = range_median(_along(rest, np.diff(rest_offsets), normals, which_normal),
                         Ranges.of_offsets(rest_offsets))
    sigma = np.zeros(n)
    if params.noise_factor > 0:
        noisy = np.flatnonzero(lengths >= 5)
        if noisy.size:
            d2 = h[2:] - 2 * h[1:-1]
            d2 += h[:-2]
            inner = Ranges(offsets[noisy], offsets[noisy + 1] - 2)
            centre = np.zeros(n)
            centre[noisy] = range_median(d2, inner)
            d2 -= np.repeat(centre, lengths)[:len(d2)]
            sigma[noisy] = 1.4826 * range_median(np.abs(d2, out=d2), inner) / math.sqrt(6.0)
    if smoothed_position is not None:
        h = _along(smoothed_position, lengths, normals, which_normal)
    dev = h - np.repeat(h_ref, lengths)
    np.abs(dev, out=dev)
    tolerance = np.maximum(params.tolerance_m, params.noise_factor * sigma)
    if (which >= 0).any():
        # Pushed objects stay on their surface: leaving its extent means lifted.
        owner = np.repeat(which, lengths)
        rows = action.T
        for k in np.unique(which[which >= 0]).tolist():
            mine = np.flatnonzero(owner == k)
            off = ~surfaces[k].contains_projection(rows[mine], params.surface_margin_m)
            dev[mine[off]] = 1e9
    ranges = Ranges.of_offsets(offsets)
    largest = range_reduce(np.maximum, dev, ranges)
    tested = range_quantile_nearest(dev, ranges, params.quantile) if params.quantile < 1 else largest
    names = [surfaces[k].name if k >= 0 else None for k in which.tolist()]
    return [frozen_instance(SupportResult, mode="push" if te <= to else "lift", max_deviation_m=la,
                            tested_deviation_m=te, tolerance_m=to, surface=name)
            for la, te, to, name in zip(largest.tolist(), tested.tolist(), tolerance.tolist(), names,
                                        strict=True)]
