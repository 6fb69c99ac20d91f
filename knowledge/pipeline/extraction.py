"""Extraction of every per-action property of Section II-C from one segment.

:func:`extract_features` turns one :class:`~knowledge.records.segment.Segment` into an
:class:`ActionFeatures`: the measured quantities (maximal acceleration, pick-up
speed, contact test, PCA path test, rotation feature windows, start and end
positions). Deciding the learned properties (rotation class, acceleration
class, Location Areas) needs several actions and lives in
:mod:`knowledge.pipeline.analysis`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from knowledge.features.acceleration import max_acceleration
from knowledge.features.orientation import axis_angle_features, gravity_tilt_features
from knowledge.features.path_shape import PathResult, classify_path
from knowledge.features.pickup import pickup_speed
from knowledge.features.preprocessing import moving_average, preprocess
from knowledge.features.support import SupportResult, find_support, rest_bounds, support_test
from knowledge.pipeline.presets import Preset
from knowledge.records.scene import Scene
from knowledge.records.segment import Segment
from knowledge.statistics import median
from knowledge.trajectories.trajectory import Trajectory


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
