"""Segmentation by the object's own motion (method ``"motion"``): rest -> motion -> rest.

:func:`segment_by_motion` runs six named steps on the smoothed speed of the
object's tracked point (:class:`~knowledge.segmentation.smoothing.Smoothed`):
:func:`_motion_bouts`, :func:`_extension_limits`, :func:`_rest_levels`,
:func:`_extend_to_rest`, :func:`_merge_across_short_rests` and, with the
scene's support surfaces, :func:`_merge_across_held_rests`, then drops the
candidates that fail :func:`~knowledge.segmentation.runs.is_action`.

Indices are sample indices into the body's trajectory (``T`` samples); a bout
or action is a half-open range ``[start, stop)``; ``M`` is the number of bouts.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from knowledge.features.support import find_support, may_stand, noise_sigma
from knowledge.records.scene import Surface
from knowledge.records.segment import Segment
from knowledge.segmentation.params import SegmentationParams, resolve_params
from knowledge.segmentation.runs import is_action, split_runs, true_runs
from knowledge.segmentation.smoothing import Smoothed, speeds
from knowledge.trajectories.recording import TrackedBody

__all__ = ["segment_by_motion", "standing_reference", "stands_between"]


def segment_by_motion(body: TrackedBody, params: SegmentationParams | None = None,
                      surfaces: Sequence[Surface] = ()) -> list[Segment]:
    """Actions as rest -> motion -> rest of the object's own trajectory.

    1. Smoothed speed (moving average over ``smooth_window_s`` seconds, then the
       difference one window apart over the real dt).
    2. Motion bouts with hysteresis: runs of speed above ``speed_off_mps`` that
       reach ``speed_on_mps``. Gaps up to ``max_dropout_s`` are bridged; longer
       gaps end a bout.
    3. Each bout is extended back to the last sample before it, and forward to
       the first sample after it, whose speed is down at the rest level: the
       larger of ``rest_speed_mps`` and ``rest_noise_factor`` times the mean speed
       over the ``rest_window_s`` of rest next to the bout (the tracker's noise),
       at most ``speed_off_mps``. Extensions stop at the neighbouring bouts and
       at gaps longer than ``max_dropout_s``.
    4. Bouts separated by a rest shorter than ``min_rest_s`` are merged.
    5. With ``surfaces``: an action goes on across a rest in mid-air. Between
       two motions the object must have stood somewhere -- at some sample
       between them at its standing height above a scene surface under it
       (:func:`standing_reference`: its height at the action's start rest,
       within ``standing_tolerance_m``), or over no scene surface at all (a
       support the scene does not list, such as the floor) -- or the two are
       one action (:func:`_merge_across_held_rests`): nobody lets go of an
       object in mid-air, it rested in a hand (a tool rested in a bowl, a
       cup held still while the person looked away). Without surfaces, or
       when the action starts over no scene surface, there is nothing to
       compare with and no such merge.
    6. Candidates failing ``min_duration_s`` / ``min_excursion_m`` are dropped.

    Parameters
    ----------
    body : TrackedBody
        The object; its ``grasped`` flag is ignored.
    params : SegmentationParams, optional
    surfaces : sequence of Surface
        The scene's support surfaces (step 5); empty: no step 5.

    Returns
    -------
    list of Segment
        ``method="motion"``, in time order; ``start`` is the last rest sample
        before the motion, ``stop - 1`` the first rest sample after it.

    Notes
    -----
    On synthetic min-jerk transports (0.15-0.5 m over 1-2.5 s, 150 of them) all
    boundaries were within 0.18 s of the truth with 1 mm noise at 50 Hz; with
    8 mm noise along one axis at 30 Hz 90 % were within 0.17 s, 97 % within
    0.24 s, the worst 0.33 s (a noise bump joining the rise). Slow motions are found
    late, fast ones early (the smoothing spreads them by up to one window).
    """
    p = resolve_params(params)
    traj = body.trajectory
    if len(traj) < 2:
        return []
    smoothed = Smoothed(traj.t, traj.position, p.smooth_window_s, p.max_dropout_s)
    speed_mps = speeds(smoothed.velocity)
    bout_start, bout_stop = _motion_bouts(speed_mps, smoothed.breaks, p)
    if bout_start.size == 0:
        return []
    piece, reach_start, reach_stop = _extension_limits(bout_start, bout_stop, smoothed.breaks,
                                                       len(traj))
    rest_before_mps, rest_after_mps = _rest_levels(smoothed.t, speed_mps, bout_start, bout_stop,
                                                   reach_start, reach_stop, p)
    extended = _extend_to_rest(speed_mps, bout_start, bout_stop, reach_start, reach_stop,
                               rest_before_mps, rest_after_mps)
    candidates = _merge_across_short_rests(smoothed.t, extended, piece, p.min_rest_s)
    if surfaces:
        candidates = _merge_across_held_rests(traj.t, traj.position, candidates, piece, bout_start,
                                              bout_stop, surfaces, p)
    return [Segment(body.name, traj, start, stop, "motion") for start, stop, _, _ in candidates
            if is_action(body.name, smoothed.position, smoothed.t, start, stop, p)]


def _motion_bouts(speed_mps: np.ndarray, breaks: np.ndarray,
                  params: SegmentationParams) -> tuple[np.ndarray, np.ndarray]:
    """Step 2: runs of speed above ``speed_off_mps`` that reach ``speed_on_mps``.

    Parameters
    ----------
    speed_mps : ndarray, shape (T,)
        Smoothed speed, m/s.
    breaks : ndarray of int, shape (B,)
        Piece boundaries (gaps longer than ``max_dropout_s``); no bout crosses one.
    params : SegmentationParams

    Returns
    -------
    bout_start, bout_stop : ndarray of int, shape (M,)
        The bouts, in time order (M may be 0).
    """
    starts, stops = true_runs(speed_mps > params.speed_off_mps)
    if starts.size == 0:
        return starts, stops
    starts, stops = split_runs(starts, stops, breaks)
    # Peak speed per run: reduceat over interleaved [start, stop) boundaries (a
    # trailing 0 m/s sample lets a run end at the last sample).
    n_samples = speed_mps.shape[0]
    padded_mps = np.empty(n_samples + 1)
    padded_mps[:n_samples] = speed_mps
    padded_mps[n_samples] = 0.0
    bounds = np.empty(2 * starts.size, dtype=np.intp)
    bounds[0::2] = starts
    bounds[1::2] = stops
    peak_mps = np.maximum.reduceat(padded_mps, bounds)[0::2]
    reaches_on = peak_mps > params.speed_on_mps
    return starts[reaches_on], stops[reaches_on]


def _extension_limits(bout_start: np.ndarray, bout_stop: np.ndarray, breaks: np.ndarray,
                      n_samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How far each bout may be extended: to the neighbouring bouts and its piece's edges.

    Parameters
    ----------
    bout_start, bout_stop : ndarray of int, shape (M,)
    breaks : ndarray of int, shape (B,)
        Piece boundaries.
    n_samples : int
        T.

    Returns
    -------
    piece : ndarray of int, shape (M,)
        Index of the piece (between breaks) each bout lies in.
    reach_start, reach_stop : ndarray of int, shape (M,)
        A bout's extension stays within ``[reach_start, reach_stop)``.
    """
    piece_edges = np.concatenate(([0], breaks, [n_samples]))
    piece = piece_edges.searchsorted(bout_start, side="right") - 1
    reach_start = np.maximum(np.concatenate(([0], bout_stop[:-1])), piece_edges[piece])
    reach_stop = np.minimum(np.concatenate((bout_start[1:], [n_samples])), piece_edges[piece + 1])
    return piece, reach_start, reach_stop


def _rest_windows(t_s: np.ndarray, bout_start: np.ndarray, bout_stop: np.ndarray,
                  reach_start: np.ndarray, reach_stop: np.ndarray,
                  params: SegmentationParams) -> tuple[np.ndarray, np.ndarray]:
    """The rest next to each bout over which the tracker's speed noise is measured.

    The window before a bout covers ``rest_window_s`` ending one smoothing window
    before its first sample (the smoothing spreads the motion by up to one
    window); the window after it likewise starts one smoothing window after its
    last sample. Both stay within the bout's reach.

    Parameters
    ----------
    t_s : ndarray, shape (T,)
        Sample times, seconds.
    bout_start, bout_stop, reach_start, reach_stop : ndarray of int, shape (M,)
    params : SegmentationParams

    Returns
    -------
    window_start, window_stop : ndarray of int, shape (2 M,)
        The windows ``[start, stop)`` before the M bouts, then after them
        (possibly empty).
    """
    n_bouts = bout_start.size
    window_s = params.smooth_window_s
    first_s, last_s = t_s[bout_start], t_s[bout_stop - 1]
    lower = t_s.searchsorted(np.concatenate((first_s - window_s - params.rest_window_s,
                                             last_s + window_s)), side="left")
    upper = t_s.searchsorted(np.concatenate((first_s - window_s,
                                             last_s + window_s + params.rest_window_s)), side="right")
    before_start = np.maximum(reach_start, lower[:n_bouts])
    before_stop = np.minimum(bout_start, np.maximum(before_start, upper[:n_bouts]))
    after_stop = np.minimum(reach_stop, upper[n_bouts:])
    after_start = np.maximum(bout_stop, np.minimum(after_stop, lower[n_bouts:]))
    return (np.concatenate((before_start, after_start)),
            np.concatenate((before_stop, after_stop)))


def _rest_levels(t_s: np.ndarray, speed_mps: np.ndarray, bout_start: np.ndarray,
                 bout_stop: np.ndarray, reach_start: np.ndarray, reach_stop: np.ndarray,
                 params: SegmentationParams) -> tuple[list[float], list[float]]:
    """Step 3a: the speed at or below which the object is back at rest, before and after each bout.

    ``rest_noise_factor`` times the mean speed over the bout's rest window
    (:func:`_rest_windows`, from cumulative sums), at least ``rest_speed_mps``
    (which alone applies to a window of fewer than 2 samples), at most
    ``speed_off_mps``.

    Parameters
    ----------
    t_s : ndarray, shape (T,)
        Sample times, seconds.
    speed_mps : ndarray, shape (T,)
        Smoothed speed, m/s.
    bout_start, bout_stop, reach_start, reach_stop : ndarray of int, shape (M,)
    params : SegmentationParams

    Returns
    -------
    before_mps, after_mps : list of float, length M
        Rest levels before and after each bout, m/s.
    """
    window_start, window_stop = _rest_windows(t_s, bout_start, bout_stop, reach_start,
                                              reach_stop, params)
    speed_sum = np.zeros(speed_mps.shape[0] + 1)
    np.cumsum(speed_mps, out=speed_sum[1:])
    count = window_stop - window_start
    noise_mps = (speed_sum[window_stop] - speed_sum[window_start]) / np.maximum(count, 1)
    level_mps = np.where(count >= 2,
                         np.maximum(params.rest_speed_mps, params.rest_noise_factor * noise_mps),
                         params.rest_speed_mps)
    level_mps = np.minimum(level_mps, params.speed_off_mps).tolist()
    n_bouts = bout_start.size
    return level_mps[:n_bouts], level_mps[n_bouts:]


def _extend_to_rest(speed_mps: np.ndarray, bout_start: np.ndarray, bout_stop: np.ndarray,
                    reach_start: np.ndarray, reach_stop: np.ndarray, rest_before_mps: list[float],
                    rest_after_mps: list[float]) -> list[tuple[int, int]]:
    """Step 3b: each bout extended back to where the object left rest and forward to where it is back.

    Back to the last sample before the bout whose speed is at or below the rest
    level, forward to the first such sample after it (included); to the reach's
    end when there is none.

    Parameters
    ----------
    speed_mps : ndarray, shape (T,)
        Smoothed speed, m/s.
    bout_start, bout_stop, reach_start, reach_stop : ndarray of int, shape (M,)
    rest_before_mps, rest_after_mps : list of float, length M
        Rest levels, m/s (:func:`_rest_levels`).

    Returns
    -------
    list of (int, int), length M
        The extended ``[start, stop)`` per bout.
    """
    extended = []
    for first, stop, lowest, highest, before_mps, after_mps in zip(
            bout_start.tolist(), bout_stop.tolist(), reach_start.tolist(), reach_stop.tolist(),
            rest_before_mps, rest_after_mps, strict=True):
        at_rest = (speed_mps[lowest:first] <= before_mps).nonzero()[0]
        start = lowest + int(at_rest[-1]) if at_rest.size else lowest
        at_rest = (speed_mps[stop:highest] <= after_mps).nonzero()[0]
        end = stop + int(at_rest[0]) + 1 if at_rest.size else highest
        extended.append((start, end))
    return extended


def _merge_across_short_rests(t_s: np.ndarray, extended: list[tuple[int, int]],
                              piece: np.ndarray, min_rest_s: float) -> list[list[int]]:
    """Step 4: extended bouts joined across rests shorter than ``min_rest_s`` within one piece.

    Parameters
    ----------
    t_s : ndarray, shape (T,)
        Sample times, seconds.
    extended : list of (int, int), length M
        Extended bouts ``[start, stop)`` in order (:func:`_extend_to_rest`).
    piece : ndarray of int, shape (M,)
        Each bout's piece; bouts in different pieces are never joined.
    min_rest_s : float
        Seconds from the last sample of one to the first of the next below
        which two bouts are one action (a human hesitating mid-transport).

    Returns
    -------
    list of [start, stop, first, last]
        The candidate actions, in order: ``[start, stop)`` and the indices of
        their first and last bouts.
    """
    merged: list[list[int]] = []
    merged_piece = -1
    for bout, ((start, stop), bout_piece) in enumerate(zip(extended, piece.tolist(), strict=True)):
        if merged and bout_piece == merged_piece:
            previous = merged[-1]
            if start < previous[1] or t_s[start] - t_s[previous[1] - 1] < min_rest_s:
                previous[1] = max(previous[1], stop)
                previous[3] = bout
                continue
        merged.append([start, stop, bout, bout])
        merged_piece = bout_piece
    return merged


def standing_reference(t_s: np.ndarray, position: np.ndarray, index: int,
                       surfaces: Sequence[Surface], params: SegmentationParams, *,
                       after: bool = False) -> tuple[float, float] | None:
    """How high above its support the object stood at a rest next to an action, and how exactly.

    The median position over the ``rest_window_s`` of rest ending at sample
    ``index`` (the action's start; with ``after``, starting there: its end)
    picks the scene surface under it
    (:func:`~knowledge.features.support.find_support`); its height above
    that surface is the object's standing height there (the tracked point is
    a marker on the object, not its bottom). The tolerance is
    ``standing_tolerance_m``, raised to ``rest_noise_factor`` times the
    tracker's noise of that height over the rest
    (:func:`~knowledge.features.support.noise_sigma`).

    Parameters
    ----------
    t_s : ndarray, shape (T,)
        Sample times, seconds.
    position : ndarray, shape (T, 3)
        Raw positions, metres.
    index : int
        The action's first sample (the last at rest before its motion), or
        with ``after`` its last (the first at rest after it).
    surfaces : sequence of Surface
    params : SegmentationParams
    after : bool
        The rest after ``index`` instead of before it.

    Returns
    -------
    (height_m, tolerance_m) or None
        Metres; ``None`` when no scene surface is under the rest, or when its
        height drifted by more than the tolerance over the rest (the
        least-squares line through the heights; no standing object: the
        boundary was found part-way along a slow lift or descent).
    """
    if after:
        last = int(t_s.searchsorted(t_s[index] + params.rest_window_s, side="right"))
        rest = position[index:last]
    else:
        first = int(t_s.searchsorted(t_s[index] - params.rest_window_s, side="left"))
        rest = position[first:index + 1]
    surface = find_support(np.median(rest, axis=0), surfaces)
    if surface is None:
        return None
    heights = surface.signed_distance(rest)
    tolerance = max(params.standing_tolerance_m, params.rest_noise_factor * noise_sigma(heights))
    if len(rest) >= 3:  # the least-squares trend of the height over the rest
        dt = t_s[index:last] if after else t_s[first:index + 1]
        dt = dt - dt.mean()
        drift = abs(float(dt @ (heights - heights.mean())) / float(dt @ dt)) * float(np.ptp(dt))
        if drift > tolerance:
            return None  # not standing still: the boundary lies part-way along a slow lift
    return float(np.median(heights)), tolerance


def stands_between(position: np.ndarray, reference: tuple[float, float] | None,
                   surfaces: Sequence[Surface]) -> bool:
    """Whether the object may have stood as at ``reference`` at one of these samples (step 5's test).

    Parameters
    ----------
    position : ndarray, shape (n, 3)
        Raw positions between two motions, metres.
    reference : (float, float) or None
        A standing height and its tolerance (:func:`standing_reference`),
        metres; ``None`` (the rest was over no scene surface): nothing to
        compare with, True.
    surfaces : sequence of Surface

    Returns
    -------
    bool
        True when at one sample it was at that standing height above a scene
        surface under it, or over no scene surface at all
        (:func:`~knowledge.features.support.may_stand`).
    """
    if reference is None:
        return True
    return bool(may_stand(position, reference[0], reference[1], surfaces).any())


def _merge_across_held_rests(t_s: np.ndarray, position: np.ndarray, candidates: list[list[int]],
                             piece: np.ndarray, bout_start: np.ndarray, bout_stop: np.ndarray,
                             surfaces: Sequence[Surface],
                             params: SegmentationParams) -> list[list[int]]:
    """Step 5: candidates joined across rests in mid-air, within one piece.

    A candidate is joined to the action before it when, at every sample
    between that action's last motion bout and its own first bout, the object
    stood neither as it stood at that action's start nor as it stands after
    the candidate's own motion (:func:`stands_between` against both
    :func:`standing_reference`): a rest in mid-air is above where the object
    came from and where it goes. Comparing with both ends keeps one wrong
    reference -- a start found part-way up a slow lift, an object that
    started on its side -- from joining actions: the object stands after the
    first action as it stands after the next one.

    Parameters
    ----------
    t_s : ndarray, shape (T,)
        Sample times, seconds.
    position : ndarray, shape (T, 3)
        Raw positions, metres.
    candidates : list of [start, stop, first, last]
        From :func:`_merge_across_short_rests`.
    piece : ndarray of int, shape (M,)
        Each bout's piece.
    bout_start, bout_stop : ndarray of int, shape (M,)
        The bouts.
    surfaces : sequence of Surface
    params : SegmentationParams

    Returns
    -------
    list of [start, stop, first, last]
        The candidate actions, in order.
    """
    merged: list[list[int]] = []
    reference: tuple[float, float] | None = None
    for candidate in candidates:
        start, stop, first, last = candidate
        if merged and reference is not None and piece[first] == piece[merged[-1][3]]:
            previous = merged[-1]
            between = position[bout_stop[previous[3]]:bout_start[first]]
            if not stands_between(between, reference, surfaces) and not stands_between(
                    between, standing_reference(t_s, position, stop - 1, surfaces, params, after=True),
                    surfaces):
                previous[1], previous[3] = stop, last
                continue
        merged.append([start, stop, first, last])
        reference = standing_reference(t_s, position, start, surfaces, params)
    return merged
