"""Segmentation by tracked hands (method ``"hands"``): held while a hand is close and moves with it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.records.segment import Segment
from knowledge.segmentation.params import SegmentationParams, resolve_params
from knowledge.segmentation.runs import bridge_runs, is_action, split_runs, true_runs
from knowledge.segmentation.smoothing import Smoothed, speeds
from knowledge.trajectories.recording import TrackedBody
from knowledge.trajectories.trajectory import Trajectory

__all__ = ["segment_by_hands"]


def _interp_positions(t: np.ndarray, hand: Trajectory,
                      max_dropout_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Hand positions linearly interpolated to times ``t`` and where that is valid.

    Parameters
    ----------
    t : ndarray, shape (T,)
        The object's sample times, seconds.
    hand : Trajectory
    max_dropout_s : float
        Longest gap of the hand's samples interpolated over, seconds.

    Returns
    -------
    position : ndarray, shape (T, 3), metres
    valid : ndarray of bool, shape (T,)
        Inside the hand's time span and not inside one of its gaps longer than
        ``max_dropout_s``.
    """
    th = hand.t
    ph = hand.position
    out = np.empty((t.shape[0], 3))
    for k in range(3):
        out[:, k] = np.interp(t, th, ph[:, k])
    valid = (t >= th[0]) & (t <= th[-1])
    if th.shape[0] > 1:
        i = np.clip(np.searchsorted(th, t, side="left"), 1, th.shape[0] - 1)
        valid &= (th[i] - th[i - 1]) <= max_dropout_s
    return out, valid


def _hand_name(hand: Trajectory | TrackedBody) -> tuple[str, Trajectory]:
    """A hand's name and trajectory.

    Raises
    ------
    ConfigurationError
        If ``hand`` is neither a Trajectory nor a TrackedBody.
    """
    if isinstance(hand, TrackedBody):
        return hand.name, hand.trajectory
    if isinstance(hand, Trajectory):
        return hand.name, hand
    raise ConfigurationError(
        f"segment_by_hands: expected hands as Trajectory (or TrackedBody), got {type(hand).__name__}"
    )


def segment_by_hands(body: TrackedBody, hands: Sequence[Trajectory],
                     params: SegmentationParams | None = None) -> list[Segment]:
    """Actions as the times a tracked hand holds the object.

    A hand holds the object at a sample when (i) the hand, linearly interpolated
    to the object's sample times, is within ``hand_radius_m`` of it and (ii) it
    moves with it: ``|v_hand - v_object| <= tol`` with ``tol = hand_comove_ratio *
    |v_object| + hand_comove_floor_mps`` (smoothed velocities, m/s), or keeps its
    distance to it, ``|d/dt |p_hand - p_object|| <= tol`` (an object turned about
    the gripping hand swings its tracked point while the hand stays). A hand passing a resting
    object fails (ii); a hand resting at a resting object passes, so each hold is
    trimmed to at most ``max_idle_hold_s`` before the object first moves (smoothed
    speed above ``speed_off_mps``) and after it last moves; a hold in which the
    object never moves is no action.

    Parameters
    ----------
    body : TrackedBody
        The object; its ``grasped`` flag is ignored.
    hands : sequence of Trajectory
        Tracked hands, each sampled at its own times (world frame, metres); a
        hand's ``name`` is recorded in :attr:`Segment.hand`. ``TrackedBody``
        items are accepted too.
    params : SegmentationParams, optional

    Returns
    -------
    list of Segment
        ``method="hands"``, in time order, ``hand`` = the hand that held the
        object for most of the segment.

    Raises
    ------
    ConfigurationError
        If a hand is neither a Trajectory nor a TrackedBody.
    """
    p = resolve_params(params)
    traj = body.trajectory
    t = traj.t
    n = t.shape[0]
    named = [_hand_name(h) for h in hands]
    if n < 2 or not named:
        return []
    n_hands = len(named)
    # One smoothing pass over the object and all interpolated hands (same times).
    x = np.empty((n, 3 * (1 + n_hands)))
    x[:, :3] = traj.position
    valid = np.empty((n_hands, n), dtype=bool)
    for k, (_, h) in enumerate(named):
        x[:, 3 * (k + 1):3 * (k + 2)], valid[k] = _interp_positions(t, h, p.max_dropout_s)
    if not valid.any():
        return []
    sm = Smoothed(t, x, p.smooth_window_s, p.max_dropout_s)
    ps = sm.position
    po, vo = ps[:, :3], sm.velocity[:, :3]
    so = speeds(vo)
    # (H, T, 3) hand-minus-object positions and velocities.
    ph = ps[:, 3:].reshape(n, n_hands, 3).transpose(1, 0, 2)
    vh = sm.velocity[:, 3:].reshape(n, n_hands, 3).transpose(1, 0, 2)
    dp = ph - po[None]
    dv = vh - vo[None]
    near = np.einsum("htk,htk->ht", dp, dp) < p.hand_radius_m ** 2
    tol = p.hand_comove_ratio * so + p.hand_comove_floor_mps
    comove = np.einsum("htk,htk->ht", dv, dv) <= (tol * tol)[None]
    # A grasped object turned about the hand (tilted, poured) swings its tracked
    # point while the hand barely moves; the grip still keeps their distance.
    dist2 = np.einsum("htk,htk->ht", dp, dp)
    radial = np.einsum("htk,htk->ht", dp, dv)
    rigid = radial * radial <= (tol * tol)[None] * dist2
    held = valid & near & (comove | rigid)
    starts, stops = true_runs(held.any(axis=0))
    if starts.size == 0:
        return []
    starts, stops = bridge_runs(starts, stops, t, p.max_flag_gap_s)
    starts, stops = split_runs(starts, stops, sm.breaks)
    moving = so > p.speed_off_mps
    tr = sm.t
    segments = []
    for s, e in zip(starts.tolist(), stops.tolist(), strict=True):
        mv = np.flatnonzero(moving[s:e])
        if mv.size == 0:
            continue
        first, last = s + int(mv[0]), s + int(mv[-1])
        s2 = max(s, int(np.searchsorted(tr, tr[first] - p.max_idle_hold_s, side="left")))
        e2 = min(e, int(np.searchsorted(tr, tr[last] + p.max_idle_hold_s, side="right")))
        if not is_action(body.name, po, tr, s2, e2, p):
            continue
        k = int(np.argmax(held[:, s2:e2].sum(axis=1)))
        segments.append(Segment(body.name, traj, s2, e2, "hands", named[k][0]))
    return segments
