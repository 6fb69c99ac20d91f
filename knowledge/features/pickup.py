"""Velocity constraint during the pick-up phase (paper Section II-C-2-b).

The pick-up phase is the first ``N`` samples of the action (the paper: 50); the
speed is computed from consecutive samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.features.preprocessing import moving_average
from knowledge.features.ragged import RaggedTrajectories, Ranges, range_reduce
from knowledge.trajectories.trajectory import Trajectory


@dataclass(frozen=True)
class PickupParams:
    """Parameters of :func:`pickup_speed`.

    Attributes
    ----------
    window : float
        Length of the pick-up phase.
    unit : {"samples", "s"}
        Unit of ``window``: the paper counts 50 samples (1 s at 50 Hz, 1.7 s at
        30 Hz); the default preset uses seconds so the constraint does not depend
        on the sensor's rate.
    smoothing_s : float
        Moving average over the positions before differencing, seconds (0 = none).
    onset_m : float
        When > 0 the pick-up phase starts where the object has first moved this
        far (metres) from where it was grasped, not at the grasp itself: a grasp
        flag starts the action at the hand's contact, motion segmentation at the
        object's first motion, and the constraint should not depend on which.
    """

    window: float = 1.0
    unit: str = "s"
    smoothing_s: float = 0.2
    onset_m: float = 0.0

    def __post_init__(self):
        if self.unit not in ("samples", "s"):
            raise ConfigurationError(f"pickup unit must be 'samples' or 's', got {self.unit!r}")
        if self.window <= 0:
            raise ConfigurationError(f"pickup window must be > 0, got {self.window}")


def speeds(trajectory: Trajectory, smoothing_s: float = 0.0,
           smoothed_position: np.ndarray | None = None) -> np.ndarray:
    """Speed between consecutive samples, m/s, shape (T - 1,).

    ``smoothed_position`` (T, 3): positions already smoothed over ``smoothing_s``.
    """
    p = trajectory.position
    t = trajectory.t
    if len(t) < 2:
        return np.zeros(0)
    if smoothed_position is not None:
        p = smoothed_position
    elif smoothing_s > 0:
        w = int(round(smoothing_s / trajectory.sample_period))
        if w > 1:
            p = moving_average(p, w)
    d = p[1:] - p[:-1]
    v = np.einsum("ij,ij->i", d, d)
    np.sqrt(v, out=v)
    v /= t[1:] - t[:-1]
    return v


def pickup_speed(trajectory: Trajectory, params: PickupParams,
                 smoothed_position: np.ndarray | None = None) -> float:
    """Maximal speed during the pick-up phase, m/s.

    Parameters
    ----------
    trajectory : Trajectory, shape (T,)
        The action (grasp .. release).
    params : PickupParams
    smoothed_position : ndarray, shape (T, 3), optional
        Positions already smoothed over ``params.smoothing_s``.

    Returns
    -------
    float
        0 for a trajectory of one sample.
    """
    if params.onset_m > 0 and len(trajectory) > 2:
        p = trajectory.position if smoothed_position is None else smoothed_position
        d = p - p[0]
        moved = np.flatnonzero(np.einsum("ij,ij->i", d, d) >= params.onset_m ** 2)
        i0 = max(0, int(moved[0]) - 1) if moved.size else 0
        if i0 > 0:
            trajectory = trajectory.slice(i0, len(trajectory))
            if smoothed_position is not None:
                smoothed_position = smoothed_position[i0:]
    t = trajectory.t
    if params.unit == "samples":
        n = int(round(params.window))
    else:
        n = int(t.searchsorted(t[0] + params.window, side="right"))
    n = max(2, min(n, len(t)))
    if params.smoothing_s <= 0:
        v = speeds(trajectory.slice(0, n))
    elif smoothed_position is not None:
        v = speeds(trajectory.slice(0, n), smoothed_position=smoothed_position[:n])
    else:
        v = speeds(trajectory, params.smoothing_s)[: n - 1]
    return float(v.max()) if v.size else 0.0


def pickup_speed_batch(samples: RaggedTrajectories, params: PickupParams,
                       smoothed_position: np.ndarray | None = None) -> np.ndarray:
    """:func:`pickup_speed` of every action, m/s, shape (n,).

    Parameters
    ----------
    samples : RaggedTrajectories
        n actions (preprocessed), N samples.
    params : PickupParams
    smoothed_position : ndarray, shape (3, N), optional
        Positions as columns, smoothed over each action's
        ``round(params.smoothing_s / period)`` samples; required when
        ``params.smoothing_s > 0`` (the per-action function's own smoothing of a
        shortened trajectory is not repeated here).

    Returns
    -------
    ndarray, shape (n,)
        The per-action values (the squared steps summed in another order: a few
        units of rounding).
    """
    if params.smoothing_s > 0 and smoothed_position is None:
        raise ValueError("pickup_speed_batch: smoothed_position is required when smoothing_s > 0")
    offsets, t = samples.offsets, samples.t
    first = offsets[:-1]
    n = samples.lengths
    p = samples.position_columns if smoothed_position is None else smoothed_position
    onset = np.zeros(len(n), dtype=np.intp)
    if params.onset_m > 0:
        away = _squared_norm(p - np.repeat(p[:, first], n, axis=1))
        moved = np.flatnonzero(away >= params.onset_m ** 2)
        if moved.size:
            where = moved[np.minimum(moved.searchsorted(first), len(moved) - 1)]
            found = (where >= first) & (where < offsets[1:]) & (n > 2)
            onset = np.where(found, np.maximum(0, where - first - 1), 0)
    begin = first + onset
    left = n - onset
    if params.unit == "samples":
        count = np.full(len(n), int(round(params.window)))
    else:
        # searchsorted(t[begin] + window, "right") within the action, counted from
        # begin: every sample before begin is earlier than t[begin].
        limit = np.repeat(t[begin] + params.window, n)
        count = range_reduce(np.add, (t <= limit).astype(np.intp), samples.ranges) - onset
    count = np.maximum(2, np.minimum(count, left))
    out = np.zeros(len(n))
    ok = left >= 2
    if ok.any():
        v = _squared_norm(p[:, 1:] - p[:, :-1])
        np.sqrt(v, out=v)
        with np.errstate(divide="ignore", invalid="ignore"):  # steps across two actions: never read
            v /= t[1:] - t[:-1]
        out[ok] = range_reduce(np.maximum, v, Ranges(begin[ok], begin[ok] + count[ok] - 1))
    return out


def _squared_norm(d: np.ndarray) -> np.ndarray:
    """Squared length of each column of ``d`` (3, M), shape (M,); ``d`` is overwritten."""
    d *= d
    out = d[0]
    out += d[1]
    out += d[2]
    return out
