"""Extraction of every per-action property of Section II-C from segments.

:func:`extract_features` turns one :class:`~knowledge.records.segment.Segment` into an
:class:`ActionFeatures`: the measured quantities (maximal acceleration, pick-up
speed, contact test, PCA path test, rotation feature windows, start and end
positions). :func:`extract_features_batch` measures many segments at once with
the same results: it stores all actions' samples end to end and reduces them
range by range (:mod:`knowledge.features.ragged`), so its cost is a fixed
number of numpy calls per batch plus a few object constructions per action,
where :func:`extract_features` spends ~100 numpy calls on every action. Deciding
the learned properties (rotation class, acceleration class, Location Areas)
needs several actions and lives in :mod:`knowledge.pipeline.analysis`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from knowledge.features import ragged
from knowledge.features.acceleration import max_acceleration, max_acceleration_batch
from knowledge.features.orientation import (
    axis_angle_features,
    gravity_tilt_features,
    gravity_tilt_features_batch,
)
from knowledge.features.path_shape import PathResult, classify_path, classify_path_batch
from knowledge.features.pickup import pickup_speed, pickup_speed_batch
from knowledge.features.preprocessing import moving_average, preprocess, preprocess_batch
from knowledge.features.ragged import (
    RaggedTrajectories,
    Ranges,
    frozen_instance,
    offsets_of,
    range_index,
    range_median,
)
from knowledge.features.support import (
    SupportResult,
    find_support,
    find_supports,
    rest_bounds,
    support_test,
    support_test_batch,
)
from knowledge.pipeline.presets import Preset
from knowledge.records.scene import Scene
from knowledge.records.segment import Segment
from knowledge.statistics import median
from knowledge.trajectories.trajectory import Trajectory

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ActionFeatures:
    """Measured properties of one action.

    Attributes
    ----------
    segment : Segment
    trajectory : Trajectory
        The action after preprocessing.
    class_name : str or None
        From the scene's object list.
    grasp : str or None
        The grasp type the recording names for the action, else the scene's.
    max_acceleration : float
        m/s^2.
    pickup_speed : float
        m/s.
    support : SupportResult
        Pushed vs lifted.
    path : PathResult
        Constrained vs arbitrary.
    orientation_features : ndarray, shape (W, d)
        Rotation feature windows (unnormalised).
    start_position, end_position : ndarray, shape (3,)
        Where the action started and ended, metres.
    """

    segment: Segment
    trajectory: Trajectory
    class_name: str | None
    grasp: str | None
    max_acceleration: float
    pickup_speed: float
    support: SupportResult
    path: PathResult
    orientation_features: np.ndarray
    start_position: np.ndarray
    end_position: np.ndarray

    @property
    def object(self) -> str:
        """Name of the manipulated body."""
        return self.segment.object


class _Rests:
    """The rests just before and just after one segment's action, per window length.

    Index ranges into the body's samples and median positions are computed once
    and shared by the extractors that use the same window.
    """

    def __init__(self, segment: Segment):
        self.body = segment.body
        self.start, self.stop = segment.start, segment.stop
        self._bounds: dict[float, tuple[int, int]] = {}
        self._medians: dict[tuple[int, int], np.ndarray] = {}

    def bounds(self, window_s: float) -> tuple[int, int]:
        """``(i0, i1)``: rest before is samples ``i0 .. start - 1``, after ``stop .. i1 - 1``."""
        b = self._bounds.get(window_s)
        if b is None:
            b = self._bounds[window_s] = rest_bounds(self.body.t, self.start, self.stop, window_s)
        return b

    def median_position(self, i0: int, i1: int) -> np.ndarray:
        """Median of the body's positions ``i0 .. i1 - 1`` (non-empty), shape (3,)."""
        m = self._medians.get((i0, i1))
        if m is None:
            m = self._medians[(i0, i1)] = median(self.body.position[i0:i1])
        return m

    def before_orientations(self, window_s: float) -> np.ndarray | None:
        """Orientations of the rest before the grasp (see :func:`rest_orientations`), a view."""
        if self.start == 0:
            return None
        if window_s <= 0:
            return self.body.orientation[self.start - 1:self.start]
        return self.body.orientation[self.bounds(window_s)[0]:self.start]


def project_to_support(point: np.ndarray, surfaces) -> np.ndarray:
    """The spot under ``point`` on the surface it rests on (``point`` itself on none), shape (3,)."""
    surface = find_support(point, surfaces) if surfaces else None
    if surface is None:
        return point
    return point - float(surface.signed_distance(point[None, :])[0]) * surface.normal


def endpoints(segment: Segment, trajectory: Trajectory, preset: Preset,
              scene: Scene | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Start and end position of an action, metres, shape (3,) each.

    See :class:`knowledge.pipeline.presets.LocationAreaParams` ``endpoint`` and
    ``project_to_support``.
    """
    return _endpoints(segment.trajectory, trajectory, preset, scene, _Rests(segment))


def _endpoints(action: Trajectory, trajectory: Trajectory, preset: Preset, scene: Scene | None,
               rests: _Rests) -> tuple[np.ndarray, np.ndarray]:
    """:func:`endpoints`; ``action`` is the segment's raw samples, ``trajectory`` preprocessed."""
    params = preset.location_areas
    if params.endpoint == "sample":
        start, end = np.array(trajectory.position[0]), np.array(trajectory.position[-1])
    else:
        i0, i1 = rests.bounds(params.rest_window_s)
        k = max(1, min(3, len(action) // 4))
        start = rests.median_position(i0, rests.start) if i0 < rests.start else median(action.position[:k])
        end = rests.median_position(rests.stop, i1) if i1 > rests.stop else median(action.position[-k:])
    surfaces = scene.surfaces if (scene is not None and params.project_to_support) else ()
    return project_to_support(start, surfaces), project_to_support(end, surfaces)


def rest_orientations(segment: Segment, window_s: float) -> np.ndarray | None:
    """Orientations of the rest before the grasp, shape (R, 4), xyzw; ``None`` without rest.

    ``window_s`` = 0 gives only the last sample before the grasp.
    """
    rest = _Rests(segment).before_orientations(window_s)
    return None if rest is None else np.array(rest)


def orientation_features(segment: Segment, trajectory: Trajectory, preset: Preset,
                         gravity: np.ndarray) -> np.ndarray:
    """Rotation feature windows of an action, shape (W, d)."""
    return _orientation_features(trajectory, preset, gravity, _Rests(segment))


def _orientation_features(trajectory: Trajectory, preset: Preset, gravity: np.ndarray,
                          rests: _Rests) -> np.ndarray:
    params = preset.orientation
    if params.feature == "axis-angles":
        return axis_angle_features(trajectory, window_s=params.window_s, step_s=params.step_s)
    w = 1
    if params.smoothing_s > 0 and len(trajectory) > 2:
        w = max(1, int(round(params.smoothing_s / trajectory.sample_period)))
    return gravity_tilt_features(trajectory, gravity=gravity, window_s=params.window_s,
                                 step_s=params.step_s,
                                 reference=rests.before_orientations(params.rest_window_s),
                                 deadband_rad=math.radians(params.tilt_deadband_deg),
                                 smoothing_samples=w)


def _support(trajectory: Trajectory, preset: Preset, scene: Scene, rests: _Rests,
             smoothed_position: np.ndarray | None) -> SupportResult:
    """:func:`knowledge.features.support.classify_support` with the rests shared with the endpoints."""
    params = preset.support
    position = trajectory.position
    start_point, rest = None, position[:1]
    if params.rest_window_s > 0:
        i0, i1 = rests.bounds(params.rest_window_s)
        before, after = i0 < rests.start, i1 > rests.stop
        if before or after:
            start_point = (rests.median_position(i0, rests.start) if before
                           else rests.median_position(rests.stop, i1))
            p = rests.body.position
            rest = (np.concatenate((p[i0:rests.start], p[rests.stop:i1])) if before and after
                    else p[i0:rests.start] if before else p[rests.stop:i1])
    if start_point is None:
        start_point = median(rest)
    period = (rests.body.sample_period if smoothed_position is None and params.smoothing_s > 0
              else None)
    return support_test(position, start_point, rest, params, surfaces=scene.surfaces, up=scene.up,
                        smoothed_position=smoothed_position, sample_period=period)


class _SmoothedPositions:
    """Moving averages of one trajectory's positions, computed once per window length."""

    def __init__(self, trajectory: Trajectory):
        self.trajectory = trajectory
        self.dt = trajectory.sample_period if len(trajectory) > 1 else 1.0
        self.cache: dict[int, np.ndarray] = {}

    def __call__(self, window_s: float) -> np.ndarray | None:
        """Positions smoothed over ``window_s`` seconds, shape (T, 3); ``None`` when no smoothing applies."""
        w = int(round(window_s / self.dt)) if window_s > 0 else 1
        if w <= 1 or len(self.trajectory) < 3:
            return None
        if w not in self.cache:
            self.cache[w] = moving_average(self.trajectory.position, w)
        return self.cache[w]


def extract_features(segment: Segment, preset: Preset, scene: Scene | None = None) -> ActionFeatures:
    """Measure every per-action property of one segment.

    Parameters
    ----------
    segment : Segment
    preset : Preset
    scene : Scene, optional
        Surfaces, gravity and the object's class and grasp; defaults to an empty
        scene with gravity along -z.

    Returns
    -------
    ActionFeatures
    """
    scene = scene if scene is not None else Scene()
    action = segment.trajectory
    traj = preprocess(action, preset.preprocessing)
    spec = scene.objects.get(segment.object)
    rests = _Rests(segment)
    start, end = _endpoints(action, traj, preset, scene, rests)
    smoothed = _SmoothedPositions(traj)
    return ActionFeatures(
        segment=segment,
        trajectory=traj,
        class_name=spec.class_name if spec else None,
        grasp=segment.grasp or (spec.grasp if spec else None),
        max_acceleration=max_acceleration(traj, preset.acceleration,
                                          smoothed(preset.acceleration.smoothing_s)),
        pickup_speed=pickup_speed(traj, preset.pickup, smoothed(preset.pickup.smoothing_s)),
        support=_support(traj, preset, scene, rests, smoothed(preset.support.smoothing_s)),
        path=classify_path(traj, preset.path, smoothed(preset.path.smoothing_s)),
        orientation_features=_orientation_features(traj, preset, scene.gravity, rests),
        start_position=start,
        end_position=end,
    )


# ---------------------------------------------------------------------------
# Batched extraction: many segments at once.


class _BatchRests:
    """The rests before and after every segment's action, for a batch of segments.

    Index bounds come from one ``searchsorted`` per body and window length; the
    rests' samples are gathered end to end per window length.
    """

    def __init__(self, segments: Sequence[Segment]):
        self.segments = segments
        self.start = np.array([s.start for s in segments], dtype=np.intp)
        self.stop = np.array([s.stop for s in segments], dtype=np.intp)
        bodies: dict[int, tuple[Trajectory, list[int]]] = {}
        for i, s in enumerate(segments):
            bodies.setdefault(id(s.body), (s.body, []))[1].append(i)
        self.bodies = [(body, np.array(idx, dtype=np.intp)) for body, idx in bodies.values()]
        self._bounds: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._layouts: dict[float, tuple] = {}

    def bounds(self, window_s: float) -> tuple[np.ndarray, np.ndarray]:
        """:func:`rest_bounds` of every segment: ``(i0, i1)``, shapes (n,)."""
        b = self._bounds.get(window_s)
        if b is None:
            i0, i1 = self.start.copy(), self.stop.copy()
            for body, idx in self.bodies:
                t = body.t
                s, e = self.start[idx], self.stop[idx]
                before = s > 0
                if before.any():
                    i0[idx[before]] = t.searchsorted(t[s[before] - 1] - window_s, side="left")
                after = e < len(t)
                if after.any():
                    i1[idx[after]] = t.searchsorted(t[e[after]] + window_s, side="right")
            b = self._bounds[window_s] = (np.minimum(i0, self.start), np.maximum(i1, self.stop))
        return b

    def gather(self, attr: str, which: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Rows ``segments[which[k]].body.<attr>[a[k]:b[k]]`` end to end, shape (R, D).

        One ``take`` of the body's rows when all segments share a body, else a
        slice per range.
        """
        if len(self.bodies) == 1:
            rows, _ = range_index(Ranges(a, b))
            return getattr(self.bodies[0][0], attr).take(rows, axis=0)
        segs = self.segments
        parts = [getattr(segs[i].body, attr)[x:y]
                 for i, x, y in zip(which.tolist(), a.tolist(), b.tolist(), strict=True)]
        width = 3 if attr == "position" else 4
        return np.concatenate(parts) if parts else np.zeros((0, width))

    def layout(self, window_s: float):
        """The rests' positions, before then after per segment, with their medians.

        Returns
        -------
        positions : ndarray, shape (3, R)
            As columns.
        offsets : ndarray of int, shape (n + 1,)
            Segment ``i``'s rest rows (before, then after).
        has_before, has_after : ndarray of bool, shape (n,)
        before, after : ndarray, shape (n, 3)
            Median positions of each rest (meaningless where there is none).
        """
        out = self._layouts.get(window_s)
        if out is None:
            i0, i1 = self.bounds(window_s)
            n_before, n_after = self.start - i0, i1 - self.stop
            n = len(self.start)
            which = np.repeat(np.arange(n), 2)
            a = np.empty(2 * n, dtype=np.intp)
            b = np.empty(2 * n, dtype=np.intp)
            a[0::2], b[0::2], a[1::2], b[1::2] = i0, self.start, self.stop, i1
            positions = np.ascontiguousarray(self.gather("position", which, a, b).T)
            offsets = offsets_of(n_before + n_after)
            has_before, has_after = n_before > 0, n_after > 0
            split = offsets[:-1] + n_before
            fb, fa = np.flatnonzero(has_before), np.flatnonzero(has_after)
            med = range_median(positions, Ranges(np.r_[offsets[fb], split[fa]],
                                                 np.r_[split[fb], offsets[1:][fa]])).T
            before, after = np.zeros((n, 3)), np.zeros((n, 3))
            before[fb], after[fa] = med[:len(fb)], med[len(fb):]
            out = self._layouts[window_s] = (positions, offsets, has_before, has_after, before, after)
        return out

    def before_orientations(self, window_s: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_Rests.before_orientations` of every segment, end to end: ``(rows (R, 4), offsets)``.

        A segment starting at its body's first sample has none (no rows).
        """
        n = len(self.start)
        if window_s <= 0:
            a = self.start - 1
        else:
            a = self.bounds(window_s)[0]
        a = np.where(self.start > 0, a, self.start)
        return self.gather("orientation", np.arange(n), a, self.start), offsets_of(self.start - a)


class _BatchSmoothed:
    """:class:`_SmoothedPositions` of every action of a batch, per window length."""

    def __init__(self, samples: RaggedTrajectories, periods: np.ndarray):
        self.samples = samples
        self.dt = np.where(samples.lengths > 1, periods, 1.0)
        self.cache: dict[bytes, np.ndarray] = {}

    def windows(self, window_s: float) -> np.ndarray:
        """``round(window_s / period)`` per action, samples, shape (n,)."""
        return np.rint(window_s / self.dt).astype(np.intp)

    def __call__(self, window_s: float) -> np.ndarray | None:
        """Positions smoothed over ``window_s`` seconds per action as columns, shape (3, N).

        ``None`` for 0 s.
        """
        if window_s <= 0:
            return None
        w = self.windows(window_s)
        key = w.tobytes()
        if key not in self.cache:
            self.cache[key] = ragged.moving_average_columns(self.samples.position_columns,
                                                            self.samples.offsets, w)
        return self.cache[key]


def _raw_samples(segments: Sequence[Segment]) -> RaggedTrajectories:
    """The segments' own samples, end to end."""
    t, p, q = [], [], []
    for s in segments:
        body = s.body
        t.append(body.t[s.start:s.stop])
        p.append(body.position[s.start:s.stop])
        q.append(body.orientation[s.start:s.stop])
    lengths = np.array([s.stop - s.start for s in segments], dtype=np.intp)
    return RaggedTrajectories(np.concatenate(t), np.concatenate(p), np.concatenate(q), offsets_of(lengths))


def _batchable(samples: RaggedTrajectories, periods: np.ndarray, preset: Preset) -> np.ndarray:
    """Actions the batched kernels measure as :func:`extract_features` does, shape (n,) bool.

    Long enough for every window (5 samples), and smoothed where the preset
    smooths: where the per-action code smooths nothing it measures some
    properties on other samples (the rest of a body, a shortened trajectory).
    """
    lengths = samples.lengths
    ok = lengths >= 5
    dt = np.where(lengths > 1, periods, 1.0)
    for window_s in (preset.pickup.smoothing_s, preset.support.smoothing_s):
        if window_s > 0:
            ok &= np.rint(window_s / dt) > 1
    return ok


def _batch_endpoints(segments: Sequence[Segment], samples: RaggedTrajectories, preset: Preset,
                     scene: Scene, rests: _BatchRests) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_endpoints` of every segment: start and end positions, shapes (n, 3)."""
    params = preset.location_areas
    first, last = samples.offsets[:-1], samples.offsets[1:] - 1
    if params.endpoint == "sample":
        start, end = samples.position[first], samples.position[last]
    else:
        _, _, has_before, has_after, before, after = rests.layout(params.rest_window_s)
        start, end = before.copy(), after.copy()
        lacking = np.flatnonzero(~has_before | ~has_after)
        if lacking.size:
            # Without a rest: the median of the action's first (last) up to 3 raw samples.
            s, e = rests.start[lacking], rests.stop[lacking]
            k = np.clip((e - s) // 4, 1, 3)
            which = np.repeat(lacking, 2)
            a, b = np.empty(len(which), np.intp), np.empty(len(which), np.intp)
            a[0::2], b[0::2], a[1::2], b[1::2] = s, s + k, e - k, e
            rows = np.ascontiguousarray(rests.gather("position", which, a, b).T)
            med = range_median(rows, Ranges.of_offsets(offsets_of(b - a))).T
            no_before, no_after = ~has_before[lacking], ~has_after[lacking]
            start[lacking[no_before]] = med[0::2][no_before]
            end[lacking[no_after]] = med[1::2][no_after]
    if params.project_to_support and scene.surfaces:
        points = np.concatenate([start, end])
        index, distance = find_supports(points, scene.surfaces)
        on = np.flatnonzero(index >= 0)
        if on.size:
            normals = np.array([s.normal for s in scene.surfaces])
            points[on] -= distance[on, None] * normals[index[on]]
        start, end = points[:len(start)], points[len(start):]
    return start, end


def _batch_support(samples: RaggedTrajectories, preset: Preset, scene: Scene, rests: _BatchRests,
                   smoothed: np.ndarray | None) -> list[SupportResult]:
    """:func:`_support` of every action."""
    params = preset.support
    n = len(samples)
    first_rows = samples.position[samples.offsets[:-1]]
    start_point = first_rows
    rest, rest_offsets = np.ascontiguousarray(first_rows.T), np.arange(n + 1, dtype=np.intp)
    if params.rest_window_s > 0:
        positions, offsets, has_before, has_after, before, after = rests.layout(params.rest_window_s)
        some = has_before | has_after
        if some.all():
            start_point = np.where(has_before[:, None], before, after)
            rest, rest_offsets = positions, offsets
        elif some.any():
            # Segments without a rest test against their first preprocessed sample.
            start_point = np.where(has_before[:, None], before, np.where(some[:, None], after, first_rows))
            lengths = np.where(some, np.diff(offsets), 1)
            rest_offsets = offsets_of(lengths)
            rest = np.empty((3, rest_offsets[-1]))
            held = np.diff(offsets)
            rest[:, np.repeat(rest_offsets[:-1] - offsets[:-1], held) + np.arange(offsets[-1])] = positions
            none = np.flatnonzero(~some)
            rest[:, rest_offsets[none]] = first_rows[none].T
    return support_test_batch(samples.position_columns, samples.offsets, start_point, rest, rest_offsets,
                              params, surfaces=scene.surfaces, up=scene.up,
                              smoothed_position=smoothed)


def _batch_orientation(samples: RaggedTrajectories, periods: np.ndarray, preset: Preset,
                       gravity: np.ndarray, rests: _BatchRests) -> list[np.ndarray]:
    """:func:`_orientation_features` of every action."""
    params = preset.orientation
    bounds = samples.offsets.tolist()
    if params.feature == "axis-angles":
        return [axis_angle_features(Trajectory.trusted(samples.t[a:b], samples.position[a:b],
                                                       samples.orientation[a:b]),
                                    window_s=params.window_s, step_s=params.step_s)
                for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    lengths = samples.lengths
    w = np.ones(len(samples), dtype=np.intp)
    if params.smoothing_s > 0:
        long = lengths > 2
        w[long] = np.maximum(1, np.rint(params.smoothing_s / periods[long]))
    feats, window_offsets = gravity_tilt_features_batch(
        samples, gravity=gravity, window_s=params.window_s, step_s=params.step_s,
        references=rests.before_orientations(params.rest_window_s),
        deadband_rad=math.radians(params.tilt_deadband_deg), smoothing_samples=w)
    edges = window_offsets.tolist()
    return [feats[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True)]


#: Fewest segments :func:`extract_features_batch` measures together: a batch costs
#: ~0.8 ms whatever its size (a few hundred numpy calls) and then ~0.12 ms per
#: action of 350 samples, against ~0.3 ms per action one by one, so below this
#: the segments are measured one by one.
MIN_BATCH = 6


def extract_features_batch(segments: Sequence[Segment], preset: Preset,
                           scene: Scene | None = None) -> list[ActionFeatures]:
    """:func:`extract_features` of many segments at once.

    The segments may come from any bodies, in any order. Their samples are stored
    end to end and every property is measured for all of them with a fixed number
    of numpy calls (see :mod:`knowledge.features.ragged`). Segments too short for
    that (under 5 samples after preprocessing, or too short to smooth), and
    batches of fewer than :data:`MIN_BATCH` segments, are measured one by one by
    :func:`extract_features`.

    Parameters
    ----------
    segments : sequence of Segment, length n
    preset : Preset
    scene : Scene, optional
        As for :func:`extract_features`.

    Returns
    -------
    list of ActionFeatures, length n
        In the order of ``segments``; equal to ``[extract_features(s, preset,
        scene) for s in segments]``: the same decisions, order statistics, maxima,
        preprocessed samples and smoothed positions, and the quantities that go
        through sums or matrix products (PCA extents, mean tilts, dot products with
        a surface normal) to rounding (~1e-12 relative).
    """
    scene = scene if scene is not None else Scene()
    segments = list(segments)
    if len(segments) < MIN_BATCH:
        return [extract_features(s, preset, scene) for s in segments]
    raw = _raw_samples(segments)
    pre = preprocess_batch(raw, preset.preprocessing)
    periods = ragged.sample_periods(pre)
    ok = _batchable(pre, periods, preset)
    out: list[ActionFeatures | None] = [None] * len(segments)
    for i in np.flatnonzero(~ok).tolist():
        out[i] = extract_features(segments[i], preset, scene)
    todo = np.flatnonzero(ok)
    if todo.size:
        if todo.size < len(segments):
            pre = pre.select(todo)
            periods = periods[todo]
        done = _measure_batch([segments[i] for i in todo.tolist()], pre, periods, preset, scene)
        for i, f in zip(todo.tolist(), done, strict=True):
            out[i] = f
    logger.debug("extract_features_batch: %d segments, %d batched", len(segments), todo.size)
    return out  # type: ignore[return-value]


def _measure_batch(segments: list[Segment], pre: RaggedTrajectories, periods: np.ndarray,
                   preset: Preset, scene: Scene) -> list[ActionFeatures]:
    """The batched measurements of :func:`extract_features_batch` (every segment batchable)."""
    rests = _BatchRests(segments)
    smoothed = _BatchSmoothed(pre, periods)
    start, end = _batch_endpoints(segments, pre, preset, scene, rests)
    acceleration = max_acceleration_batch(pre, preset.acceleration, periods,
                                          smoothed(preset.acceleration.smoothing_s))
    pickup = pickup_speed_batch(pre, preset.pickup, smoothed(preset.pickup.smoothing_s))
    support = _batch_support(pre, preset, scene, rests, smoothed(preset.support.smoothing_s))
    path_position = smoothed(preset.path.smoothing_s)
    paths = classify_path_batch(pre.t, pre.position_columns if path_position is None else path_position,
                                pre.offsets, preset.path, raw_position=pre.position_columns,
                                orientation=pre.orientation_columns, periods=periods)
    orientation = _batch_orientation(pre, periods, preset, scene.gravity, rests)
    bounds = pre.offsets.tolist()
    bases: dict[str, Trajectory] = {}
    out = []
    for k, (seg, acc, speed) in enumerate(zip(segments, acceleration.tolist(), pickup.tolist(),
                                             strict=True)):
        name = seg.body.name
        base = bases.get(name)
        if base is None:
            base = bases[name] = Trajectory.trusted(pre.t, pre.position, pre.orientation, name)
        spec = scene.objects.get(seg.object)
        out.append(frozen_instance(
            ActionFeatures,
            segment=seg,
            trajectory=base.slice(bounds[k], bounds[k + 1]),
            class_name=spec.class_name if spec else None,
            grasp=seg.grasp or (spec.grasp if spec else None),
            max_acceleration=acc,
            pickup_speed=speed,
            support=support[k],
            path=paths[k],
            orientation_features=orientation[k],
            start_position=start[k],
            end_position=end[k],
        ))
    return out
