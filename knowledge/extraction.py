"""Extraction of every per-action property of Section II-C from one segment.

:func:`extract_features` turns one :class:`~knowledge.segment.Segment` into an
:class:`ActionFeatures`: the measured quantities (maximal acceleration, pick-up
speed, contact test, PCA path test, rotation feature windows, start and end
positions). Deciding the learned properties (rotation class, acceleration
class, Location Areas) needs several actions and lives in
:mod:`knowledge.analysis`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from knowledge.acceleration import max_acceleration
from knowledge.orientation_features import axis_angle_features, gravity_tilt_features
from knowledge.path_shape import PathResult, classify_path
from knowledge.pickup import pickup_speed
from knowledge.preprocessing import moving_average, preprocess
from knowledge.presets import Preset
from knowledge.scene import Scene
from knowledge.segment import Segment
from knowledge.statistics import median
from knowledge.support import SupportResult, classify_support, find_support
from knowledge.trajectory import Trajectory


@dataclass(frozen=True)
class ActionFeatures:
    """Measured properties of one action.

    Attributes
    ----------
    segment : Segment
    trajectory : Trajectory
        The action after preprocessing.
    class_name, grasp : str or None
        From the scene's object list.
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


def _rest_position(part: Trajectory | None, window_s: float, at_end: bool) -> np.ndarray | None:
    """Median position of the rest just before (``at_end``) or just after a part."""
    if part is None or len(part) == 0:
        return None
    if at_end:
        rest = part.between(part.t[-1] - window_s, part.t[-1])
    else:
        rest = part.between(part.t[0], part.t[0] + window_s)
    return median(rest.position) if len(rest) else None


def project_to_support(point: np.ndarray, surfaces) -> np.ndarray:
    """The spot under ``point`` on the surface it rests on (``point`` itself on none), shape (3,)."""
    surface = find_support(point, surfaces) if surfaces else None
    if surface is None:
        return point
    return point - float(surface.signed_distance(point[None, :])[0]) * surface.normal


def endpoints(segment: Segment, trajectory: Trajectory, preset: Preset,
              scene: Scene | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Start and end position of an action, metres, shape (3,) each.

    See :class:`knowledge.presets.LocationAreaParams` ``endpoint`` and
    ``project_to_support``.
    """
    params = preset.location_areas
    surfaces = scene.surfaces if (scene is not None and params.project_to_support) else ()
    start, end = _endpoints(segment, trajectory, preset)
    return project_to_support(start, surfaces), project_to_support(end, surfaces)


def _endpoints(segment: Segment, trajectory: Trajectory, preset: Preset) -> tuple[np.ndarray, np.ndarray]:
    params = preset.location_areas
    if params.endpoint == "sample":
        return np.array(trajectory.position[0]), np.array(trajectory.position[-1])
    start = _rest_position(segment.before, params.rest_window_s, at_end=True)
    end = _rest_position(segment.after, params.rest_window_s, at_end=False)
    action = segment.trajectory
    k = max(1, min(3, len(action) // 4))
    if start is None:
        start = median(action.position[:k])
    if end is None:
        end = median(action.position[-k:])
    return start, end


def rest_orientations(segment: Segment, window_s: float) -> np.ndarray | None:
    """Orientations of the rest before the grasp, shape (R, 4), xyzw; ``None`` without rest.

    ``window_s`` = 0 gives only the last sample before the grasp.
    """
    before = segment.before
    if before is None:
        return None
    if window_s <= 0:
        return np.array(before.orientation[-1:])
    i0 = int(np.searchsorted(before.t, before.t[-1] - window_s, side="left"))
    return np.array(before.orientation[i0:])


def orientation_features(segment: Segment, trajectory: Trajectory, preset: Preset,
                         gravity: np.ndarray) -> np.ndarray:
    """Rotation feature windows of an action, shape (W, d)."""
    params = preset.orientation
    if params.feature == "axis-angles":
        return axis_angle_features(trajectory, window_s=params.window_s, step_s=params.step_s)
    w = 1
    if params.smoothing_s > 0 and len(trajectory) > 2:
        w = max(1, int(round(params.smoothing_s / trajectory.sample_period)))
    return gravity_tilt_features(trajectory, gravity=gravity, window_s=params.window_s,
                                 step_s=params.step_s,
                                 reference=rest_orientations(segment, params.rest_window_s),
                                 deadband_rad=np.radians(params.tilt_deadband_deg),
                                 smoothing_samples=w)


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
    traj = preprocess(segment.trajectory, preset.preprocessing)
    spec = scene.objects.get(segment.object)
    start, end = endpoints(segment, traj, preset, scene)
    smoothed = _SmoothedPositions(traj)
    return ActionFeatures(
        segment=segment,
        trajectory=traj,
        class_name=spec.class_name if spec else None,
        grasp=spec.grasp if spec else None,
        max_acceleration=max_acceleration(traj, preset.acceleration,
                                          smoothed(preset.acceleration.smoothing_s)),
        pickup_speed=pickup_speed(traj, preset.pickup, smoothed(preset.pickup.smoothing_s)),
        support=classify_support(segment, preset.support, surfaces=scene.surfaces, up=scene.up,
                                 trajectory=traj,
                                 smoothed_position=smoothed(preset.support.smoothing_s)),
        path=classify_path(traj, preset.path, smoothed(preset.path.smoothing_s)),
        orientation_features=orientation_features(segment, traj, preset, scene.gravity),
        start_position=start,
        end_position=end,
    )
