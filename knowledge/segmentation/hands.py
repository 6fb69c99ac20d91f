"""Segmentation by tracked hands (method ``"hands"``): held while a hand and the object move as one.

A grip is decided from what a grip physically is -- the hand and the object
move together, rigidly -- not from how close their markers are: on real rigs
the hand's marker cluster sits on the back of the hand or a wrist band and the
object's marker on its top or a tool's far end, 12-30 cm apart while held.

The rigid test (``hold_test="rigid"``, the default)
---------------------------------------------------
Per tracked hand, at the object's sample times (the hand linearly
interpolated to them):

1. the hand in the object's frame, ``o = R_obj^T (p_hand - p_obj)`` (the
   object's reported orientation), and the object's position, both smoothed
   over ``smooth_window_s``;
2. over a window of ``hold_window_s`` centred on each sample, the change of
   ``o`` and the object's displacement ``Δp`` between the window's ends: the
   hand is *rigid* with the object when ``|Δo| <= hold_offset_ratio * |Δp| +
   hold_offset_floor_m`` and their distance is at most
   ``max_hold_distance_m`` (a sanity bound, not the decision). A hand passing
   or resting near a moving object fails: its offset changes by about ``|Δp|``.
   A hand resting at a resting object passes (both still): so
3. a hold is a run of rigid samples (gaps shorter than ``max_flag_gap_s``
   bridged) with *evidence* of a grip: within the run the object moved at
   least ``hold_evidence_m`` (from the run's first or last sample to the
   sample farthest from it) while the hand's offset changed by at most
   ``hold_evidence_ratio`` times that (:func:`_moved_with`); a hand merely near
   the object changes its offset by about the object's displacement. A hand resting at, passing by or steadying a resting object is no
   hold; a tool resting in a bowl while still held stays held through the
   pause (the hand keeps its offset), and so does an object turned about the
   gripping hand (its marker swings; the offset in its frame does not);
4. hand dropouts: across a gap of its samples the hand is interpolated
   linearly, which is off by up to ``hand_accel_mps2 * gap**2 / 8``; the
   tolerance of 2. grows by that where a window's end is near a gap, so a hold
   goes on across a dropout when the offset after it matches the offset before.
   Gaps longer than ``max_hand_dropout_s`` end the hand's holds.

The object is held where any hand holds it (a hand-over in mid-air is one
action; a second hand steadying it changes nothing); then, as for every
method, held runs are bridged over ``max_flag_gap_s``, split at the object's
own gaps, trimmed to ``max_idle_hold_s`` before the object first moves and
after it last moves, and tested as actions
(:func:`~knowledge.segmentation.runs.is_action`). A gap of the object's own
samples longer than ``max_dropout_s`` ends an action unless one hand holds the
object on both sides of it at matching offsets (the hand's track shows it was
carried through). An object put down and picked up again by the other hand
after a rest is two actions. With the scene's surfaces, so is an object put
down and moved again in the same grip: standing where it was put for
``put_down_rest_s`` ends the action, whatever the hand does
(:func:`put_down_cuts`; a hand kept at a resting object cannot be told from
a grip, and a person may keep one there for seconds).

The radius test (``hold_test="radius"``)
----------------------------------------
The earlier test: the hand within ``hand_radius_m`` of the object's marker
and moving with it (``|v_hand - v_object| <= hand_comove_ratio * |v_object| +
hand_comove_floor_mps``) or keeping its distance. It misses holds whose
markers are more than ``hand_radius_m`` apart.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from knowledge.errors import ConfigurationError
from knowledge.records.scene import Surface
from knowledge.records.segment import Segment
from knowledge.segmentation.motion import standing_reference, stands_between
from knowledge.segmentation.params import SegmentationParams, resolve_params
from knowledge.segmentation.runs import bridge_runs, is_action, split_runs, true_runs
from knowledge.segmentation.smoothing import Smoothed, speeds, window_bounds
from knowledge.trajectories.recording import TrackedBody
from knowledge.trajectories.trajectory import Trajectory

logger = logging.getLogger(__name__)

__all__ = ["put_down_cuts", "segment_by_hands"]


def _interp_positions(t: np.ndarray, hand: Trajectory, max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Hand positions linearly interpolated to times ``t`` and where that is valid (the radius test's).

    Parameters
    ----------
    t : ndarray, shape (T,)
        The object's sample times, seconds.
    hand : Trajectory
    max_gap_s : float
        Longest gap of the hand's samples interpolated over, seconds.

    Returns
    -------
    position : ndarray, shape (T, 3), metres
    valid : ndarray of bool, shape (T,)
        Inside the hand's time span and not inside one of its gaps longer than
        ``max_gap_s``.
    """
    th = hand.t
    ph = hand.position
    out = np.empty((t.shape[0], 3))
    for k in range(3):
        out[:, k] = np.interp(t, th, ph[:, k])
    valid = (t >= th[0]) & (t <= th[-1])
    if th.shape[0] > 1:
        i = np.clip(np.searchsorted(th, t, side="left"), 1, th.shape[0] - 1)
        valid &= (th[i] - th[i - 1]) <= max_gap_s
    return out, valid


def _interp_rows(t: np.ndarray, hand: Trajectory, max_gap_s: float, out: np.ndarray,
                 valid: np.ndarray, gap: np.ndarray) -> None:
    """Hand positions linearly interpolated to times ``t``, one row per axis, with validity and gaps.

    Parameters
    ----------
    t : ndarray, shape (T,)
        The object's sample times, seconds.
    hand : Trajectory
    max_gap_s : float
        Longest gap of the hand's samples interpolated over, seconds.
    out : ndarray, shape (3, T)
        Receives the positions, metres (x, y, z rows: contiguous per axis).
    valid : ndarray of bool, shape (T,)
        Receives: inside the hand's time span and not inside one of its gaps
        longer than ``max_gap_s``.
    gap : ndarray, shape (T,)
        Receives the time between the hand's samples around each of ``t``,
        seconds (0 for a hand of one sample).
    """
    th = hand.t
    ph = hand.position
    np.greater_equal(t, th[0], out=valid)
    valid &= t <= th[-1]
    for k in range(3):
        out[k] = np.interp(t, th, ph[:, k])
    if th.shape[0] < 2:
        gap[:] = 0.0
        return
    # the hand's samples around each time: np.interp of their indices (much
    # faster than np.searchsorted on sorted times)
    i = np.interp(t, th, np.arange(th.shape[0], dtype=float)).astype(np.intp)
    np.clip(i, 0, th.shape[0] - 2, out=i)
    np.subtract(th.take(i + 1), th.take(i), out=gap)
    valid &= gap <= max_gap_s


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
                     params: SegmentationParams | None = None,
                     surfaces: Sequence[Surface] = ()) -> list[Segment]:
    """Actions as the times a tracked hand holds the object.

    See the module docstring for the two hold tests (``params.hold_test``).

    Parameters
    ----------
    body : TrackedBody
        The object (positions metres, orientations xyzw, world frame); its
        ``grasped`` flag is ignored.
    hands : sequence of Trajectory
        Tracked hands, each sampled at its own times (world frame, metres); a
        hand's ``name`` is recorded in :attr:`Segment.hand`. ``TrackedBody``
        items are accepted too.
    params : SegmentationParams, optional
    surfaces : sequence of Surface
        The scene's support surfaces: an object put down, standing at rest
        for ``put_down_rest_s``, ends its action even while a hand stays at
        it (:func:`put_down_cuts`); empty: actions end where the hands let
        go.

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
    named = [_hand_name(h) for h in hands]
    if len(traj) < 2 or not named:
        return []
    if p.hold_test == "radius":
        found = _held_by_radius(traj, [h for _, h in named], p)
    else:
        found = _held_rigidly(traj, [h for _, h in named], p, surfaces=surfaces)
    if found is None:
        return []
    held, po, so, tr, breaks = found
    return _segments(body.name, traj, held, po, so, tr, breaks, [n for n, _ in named], p, surfaces)


def _segments(name: str, traj: Trajectory, held: np.ndarray, po: np.ndarray, so: np.ndarray,
              tr: np.ndarray, breaks: np.ndarray, hand_names: list[str],
              p: SegmentationParams, surfaces: Sequence[Surface] = ()) -> list[Segment]:
    """Actions from the per-hand held masks (both tests).

    Parameters
    ----------
    name : str
        The object.
    traj : Trajectory
        Its trajectory, T samples.
    held : ndarray of bool, shape (H, T)
        Where each hand holds it.
    po : ndarray, shape (T, 3)
        Smoothed object positions, metres.
    so : ndarray, shape (T,)
        Smoothed object speeds, m/s.
    tr : ndarray, shape (T,)
        Sample times from the first, seconds.
    breaks : ndarray of int
        The object's gaps the actions must not cross.
    hand_names : list of str
        H names.
    p : SegmentationParams
    surfaces : sequence of Surface
        The scene's support surfaces (an object put down and standing ends
        its action: :func:`put_down_cuts`).
    """
    starts, stops = true_runs(held.any(axis=0))
    if starts.size == 0:
        return []
    any_held = held.any(axis=0)
    starts, stops = bridge_runs(starts, stops, traj.t, p.max_flag_gap_s)
    starts, stops = split_runs(starts, stops, breaks)
    cuts = put_down_cuts(traj.t, traj.position, so, surfaces, p)
    if cuts.size:  # no run across a put-down; each part as far as its own held samples
        starts, stops = split_runs(starts, stops, cuts)
        parts = [(s + int(np.argmax(any_held[s:e])), e - int(np.argmax(any_held[s:e][::-1])))
                 for s, e in zip(starts.tolist(), stops.tolist(), strict=True) if any_held[s:e].any()]
        starts = np.array([s for s, _ in parts], dtype=np.intp)
        stops = np.array([e for _, e in parts], dtype=np.intp)
    moving = so > p.speed_off_mps
    segments = []
    for s, e in zip(starts.tolist(), stops.tolist(), strict=True):
        mv = np.flatnonzero(moving[s:e])
        if mv.size == 0:
            continue
        first, last = s + int(mv[0]), s + int(mv[-1])
        s2 = max(s, int(np.searchsorted(tr, tr[first] - p.max_idle_hold_s, side="left")))
        e2 = min(e, int(np.searchsorted(tr, tr[last] + p.max_idle_hold_s, side="right")))
        if not is_action(name, po, tr, s2, e2, p):
            continue
        k = int(np.argmax(held[:, s2:e2].sum(axis=1)))
        segments.append(Segment(name, traj, s2, e2, "hands", hand_names[k]))
    return segments


def put_down_cuts(t: np.ndarray, position: np.ndarray, so: np.ndarray,
                  surfaces: Sequence[Surface], p: SegmentationParams) -> np.ndarray:
    """Where the object was put down: samples at which a hold's action ends whatever the hands do.

    A hand at a resting object cannot be told from a hand gripping it (both
    are still: the rigid test passes), so a person who puts an object down
    and keeps a hand at it shows no release until the hand leaves. The
    object's own rest shows one. After a moving sample (smoothed speed above
    ``speed_off_mps``) with no moving sample for ``put_down_rest_s``, the
    object was put down when at one sample of that rest it stood as it stood
    before this motion (:func:`~knowledge.segmentation.motion.stands_between`
    against the :func:`~knowledge.segmentation.motion.standing_reference` of
    the rest ending a smoothing window before its first moving sample, the
    first after the previous rest of ``put_down_rest_s``; over no known
    surface -- the floor -- it stands somewhere new):
    the cut is the first sample ``put_down_rest_s`` after that moving one.
    Holds and actions do not reach across a cut: moving the object again,
    even in the same grip, is a new action, as the motion method ends an
    action at a rest of ``min_rest_s`` with the object standing. A tool
    resting in a bowl while held stands at no standing height above a scene
    surface and stays one action; so does every motion without
    ``surfaces``, or whose rest before stands over none (no height to
    compare with), or with ``put_down_rest_s`` 0.

    Every cut depends only on the samples from a rest window before the
    motion's first moving sample to a smoothing window after the cut (the
    speeds there are final; none is made nearer the newest sample), so a
    live monitor, whose window starts well before the action, sees a cut
    exactly where the whole recording has it. A motion that starts from a
    rest held in mid-air (a tool resting in a bowl) has that rest to compare
    with: the object is not seen put down at its end, and the hands' release
    ends the action.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, seconds.
    position : ndarray, shape (T, 3)
        Raw positions, metres.
    so : ndarray, shape (T,)
        Smoothed speeds, m/s.
    surfaces : sequence of Surface
    p : SegmentationParams

    Returns
    -------
    ndarray of int, shape (C,)
        The cut samples, increasing: a cut ``c`` separates samples ``c - 1``
        and ``c`` (as the object's gaps do).
    """
    if not surfaces or p.put_down_rest_s <= 0 or len(t) < 2:
        return np.zeros(0, dtype=np.intp)
    moving = np.flatnonzero(so > p.speed_off_mps)
    if moving.size == 0:
        return np.zeros(0, dtype=np.intp)
    n = len(t)
    final_until = float(t[-1]) - p.smooth_window_s
    # the first sample put_down_rest_s after each moving sample, and the next moving sample
    c_all = t.searchsorted(t[moving] + p.put_down_rest_s, side="left")
    following = np.append(moving[1:], n)
    rests = np.flatnonzero(following > c_all)  # rests of put_down_rest_s (or to the end)
    c_at = np.minimum(c_all[rests], n - 1)
    rests = rests[(c_all[rests] < n) & (t[c_at] <= final_until)]  # the rest is all seen
    firsts = np.concatenate(([moving[0]], following[rests[:-1]])) if rests.size else rests
    cuts: list[int] = []
    for i, first in zip(rests.tolist(), firsts.tolist(), strict=True):
        last, c = int(moving[i]), int(c_all[i])
        ref = int(t.searchsorted(t[first] - p.smooth_window_s, side="left"))
        reference = standing_reference(t, position, ref, surfaces, p)
        if reference is not None and stands_between(position[last + 1:c + 1], reference, surfaces):
            cuts.append(c)
    return np.asarray(cuts, dtype=np.intp)


def _carried_across(before: np.ndarray, after: np.ndarray, held: np.ndarray, offsets: np.ndarray,
                    po: np.ndarray, p: SegmentationParams) -> np.ndarray:
    """Which of the object's own tracking gaps a hand carried it across.

    Parameters
    ----------
    before, after : ndarray of int, shape (B,)
        Per gap, the evaluation samples just before and just after it.
    held : ndarray of bool, shape (H, N)
        Holds at the evaluation samples.
    offsets : ndarray, shape (N, H, 3)
        Smoothed hand offsets in the object's frame there, metres.
    po : ndarray, shape (N, 3)
        Smoothed object positions there, metres.
    p : SegmentationParams

    Returns
    -------
    ndarray of bool, shape (B,)
        True where one hand holds the object on both sides of the gap at
        offsets that match (the offset test of the module docstring).
    """
    both = held[:, before] & held[:, after]
    d_off = offsets[after] - offsets[before]
    d_obj = po[after] - po[before]
    tol = p.hold_offset_ratio * np.sqrt(np.einsum("bk,bk->b", d_obj, d_obj)) + p.hold_offset_floor_m
    return (both & (np.einsum("bhk,bhk->hb", d_off, d_off) <= (tol * tol)[None])).any(axis=0)


def _held_by_radius(traj: Trajectory, hands: list[Trajectory], p: SegmentationParams):
    """The radius test's held masks; ``(held (H, T), po, so, tr, breaks)`` or None.

    See the module docstring; the other returned values as in :func:`_segments`.
    """
    t = traj.t
    n = t.shape[0]
    n_hands = len(hands)
    # One smoothing pass over the object and all interpolated hands (same times).
    x = np.empty((n, 3 * (1 + n_hands)))
    x[:, :3] = traj.position
    valid = np.empty((n_hands, n), dtype=bool)
    for k, h in enumerate(hands):
        x[:, 3 * (k + 1):3 * (k + 2)], valid[k] = _interp_positions(t, h, p.max_dropout_s)
    if not valid.any():
        return None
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
    return valid & near & (comove | rigid), po, so, sm.t, sm.breaks


def _window_ends(tv: np.ndarray, half_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the last sample at least ``half_s`` before it and the first at least ``half_s`` after.

    Parameters
    ----------
    tv : ndarray, shape (T,)
        Strictly increasing times, seconds.
    half_s : float
        Seconds.

    Returns
    -------
    a, b : ndarray of int, shape (T,)
        Clipped to ``0 .. T - 1``. (The fractional positions of np.interp:
        several times faster than np.searchsorted here.)
    """
    n = tv.shape[0]
    pos = np.arange(n, dtype=float)
    a = np.floor(np.interp(tv - half_s, tv, pos)).astype(np.intp)
    b = np.ceil(np.interp(tv + half_s, tv, pos)).astype(np.intp)
    return a, b


def _widen(mask: np.ndarray, tr: np.ndarray, margin_s: float) -> np.ndarray:
    """``mask`` (T,) grown by ``margin_s`` seconds on both sides of each run (times ``tr``, s)."""
    starts, stops = true_runs(mask)
    lo = np.searchsorted(tr, tr[starts] - margin_s, side="left")
    hi = np.searchsorted(tr, tr[stops - 1] + margin_s, side="right")
    diff = np.zeros(tr.shape[0] + 1, dtype=np.intp)
    np.add.at(diff, lo, 1)
    np.add.at(diff, hi, -1)
    return np.cumsum(diff[:-1]) > 0


def _gap_errors(gap_s: np.ndarray, tr: np.ndarray, window_s: float, accel_mps2: float,
                min_gap_s: float, at: np.ndarray) -> np.ndarray:
    """How far a hand's interpolated, smoothed position may be off around its gaps, metres.

    Linear interpolation over a gap of ``g`` seconds of a hand accelerating at
    up to ``accel_mps2`` is off by at most ``accel_mps2 * g**2 / 8``; the
    smoothing spreads that over half a window on either side.

    Parameters
    ----------
    gap_s : ndarray, shape (T,)
        Length of the hand's sample gap each object sample falls in, seconds.
    tr : ndarray, shape (T,)
        Object sample times, seconds.
    window_s : float
        Smoothing window, seconds.
    accel_mps2 : float
        The hand's largest acceleration, m/s^2.
    min_gap_s : float
        Gaps up to this count as none.
    at : ndarray of int, shape (N,)
        The samples the bound is wanted at.

    Returns
    -------
    ndarray, shape (N,)
        The bound at samples ``at``, metres (0 away from gaps): the largest
        over the gaps whose spread covers the sample.
    """
    err = np.zeros(at.shape[0])
    starts, stops = true_runs(gap_s > min_gap_s)
    if starts.size == 0:
        return err
    lo = np.searchsorted(tr, tr[starts] - 0.5 * window_s, side="left")
    hi = np.searchsorted(tr, tr[stops - 1] + 0.5 * window_s, side="right")
    bound = 0.125 * accel_mps2 * gap_s[starts] ** 2
    # lo and hi never decrease, so the gaps covering a sample (lo <= i < hi)
    # are the consecutive ones r0 .. r1 - 1; at most a few overlap
    r0 = np.searchsorted(hi, at, side="right")
    r1 = np.searchsorted(lo, at, side="right")
    span = r1 - r0
    last = bound.shape[0] - 1
    for m in range(int(span.max(initial=0))):
        cover = bound.take(np.minimum(r0 + m, last))
        cover[span <= m] = 0.0
        np.maximum(err, cover, out=err)
    return err


def _far_enough(po: np.ndarray, starts: np.ndarray, stops: np.ndarray, min_m: float) -> np.ndarray:
    """Per run, whether some sample is at least ``min_m`` from the run's first one.

    The first test of :func:`_moved_with` (the same squared distances), for
    all runs at once.

    Parameters
    ----------
    po : ndarray, shape (N, 3)
        Smoothed object positions, metres.
    starts, stops : ndarray of int, shape (R,)
        Runs ``[start, stop)``, in order, not empty.
    min_m : float
        Metres.

    Returns
    -------
    ndarray of bool, shape (R,)
        False where :func:`_moved_with` would return False at its first test.
    """
    lengths = stops - starts
    first = np.cumsum(lengths) - lengths
    rows = np.arange(int(lengths.sum())) + np.repeat(starts - first, lengths)
    d = po.take(rows, axis=0)
    d -= np.repeat(po.take(starts, axis=0), lengths, axis=0)
    d2 = np.einsum("tk,tk->t", d, d)
    return ~(np.maximum.reduceat(d2, first) < min_m ** 2)  # (NaN as _moved_with: not turned down)


def _moved_with(po: np.ndarray, offsets: np.ndarray, p: SegmentationParams) -> bool:
    """Whether a rigid run holds evidence of a grip: the object moved and the hand's offset did not.

    From the run's first sample to the sample farthest from it (and from the
    last sample to the sample farthest from that), the object must have moved
    at least ``hold_evidence_m`` and the hand's offset in its frame changed by
    at most ``hold_evidence_ratio`` times that. A hand merely near the object
    changes its offset by about the object's displacement.

    Parameters
    ----------
    po : ndarray, shape (R, 3)
        Smoothed object positions over the run, metres.
    offsets : ndarray, shape (R, 3)
        Smoothed hand offsets in the object's frame over the run, metres.
    p : SegmentationParams
    """
    for ref in (0, po.shape[0] - 1):
        d = po - po[ref]
        d2 = np.einsum("tk,tk->t", d, d)
        j = int(np.argmax(d2))
        if d2[j] < p.hold_evidence_m ** 2:
            return False  # the farthest sample from either end is not far enough
        do = offsets[j] - offsets[ref]
        if float(do @ do) <= p.hold_evidence_ratio ** 2 * float(d2[j]):
            return True
    return False


def _to_object_frame(q: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """World vectors expressed in a body's frame, ``R(q)^T v``, for several vectors per sample.

    Row layout (one contiguous row per vector component), so every product is
    a contiguous pass.

    Parameters
    ----------
    q : ndarray, shape (T, 4)
        The body's unit quaternions, xyzw (either sign).
    v : ndarray, shape (H, 3, T)
        World-frame vectors, metres (x, y, z rows per vector).
    out : ndarray, shape (3 H, T)
        Receives the body-frame vectors, row ``3 k + i`` component ``i`` of
        vector ``k`` (may be a view of a larger array).
    """
    x, y, z, w = np.ascontiguousarray(q.T)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    # rows of R^T, i.e. the columns of R
    r = ((1 - 2 * (yy + zz), 2 * (xy + wz), 2 * (xz - wy)),
         (2 * (xy - wz), 1 - 2 * (xx + zz), 2 * (yz + wx)),
         (2 * (xz + wy), 2 * (yz - wx), 1 - 2 * (xx + yy)))
    tmp = np.empty(q.shape[0])
    for k in range(v.shape[0]):
        vx, vy, vz = v[k]
        for i in range(3):
            row = out[3 * k + i]
            np.multiply(r[i][0], vx, out=row)
            row += np.multiply(r[i][1], vy, out=tmp)
            row += np.multiply(r[i][2], vz, out=tmp)


@dataclass(frozen=True)
class RigidRuns:
    """The rigid test's evaluations and, per hand, its runs of rigid evaluations.

    Attributes
    ----------
    step : int
        Evaluation ``d`` is sample ``d * step``; sample ``i`` takes the
        answer of evaluation ``min((i + step // 2) // step, N - 1)``.
    t : ndarray, shape (N,)
        The evaluations' sample times, seconds.
    a, b : ndarray of int, shape (N,)
        The evaluations at the ends of each one's hold window
        (``_window_ends``): a run ``[s, e)`` that holds holds the
        evaluations ``a[s] .. b[e - 1]``.
    rigid : ndarray of bool, shape (H, N)
        Per hand, the evaluations that pass the rigid test (valid, near,
        rigid), before any bridging.
    runs : tuple of (starts, stops, holds), one per hand
        ``starts``, ``stops`` (int, shape (R,)): the hand's runs
        ``[start, stop)`` of rigid evaluations bridged over
        ``max_flag_gap_s``, in order; ``holds`` (bool, shape (R,)): whether
        the run holds evidence of a grip (and so holds the object).
    cuts : ndarray of int, shape (C,)
        The put-downs the runs were split at (:func:`put_down_cuts`),
        samples.
    """

    step: int
    t: np.ndarray
    a: np.ndarray
    b: np.ndarray
    rigid: np.ndarray
    runs: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]
    cuts: np.ndarray


def _held_rigidly(traj: Trajectory, hands: list[Trajectory], p: SegmentationParams, *,
                  runs: bool = False, surfaces: Sequence[Surface] = ()):
    """The rigid test's held masks; ``(held (H, T), po, so, tr, breaks)`` or None.

    See the module docstring; the returned values as in :func:`_segments`
    (``breaks``: the object's gaps no hand carried it across). None when no
    hand comes within ``max_hold_distance_m`` (+ 5 cm) of the object.

    The averages use every sample; the tests are evaluated every
    ``hold_step_s`` (each sample takes the answer of its nearest evaluation).
    ``runs``: also return, as a sixth value, the per-hand runs of rigid
    evaluations and their evidence (:class:`RigidRuns`; the other values are
    the same either way). ``surfaces``: the scene's; a run of rigid
    evaluations does not reach across a put-down (:func:`put_down_cuts`):
    it is split at the first evaluation whose samples start at or after the
    cut, each part tested for evidence on its own and holding only samples
    on its side of it.
    """
    t = traj.t
    n = t.shape[0]
    n_hands = len(hands)
    po_raw = traj.position
    valid = np.empty((n_hands, n), dtype=bool)
    gaps = np.empty((n_hands, n))
    # (H, 3, T) hand minus object, world frame: one contiguous row per axis
    rel = np.empty((n_hands, 3, n))
    po_rows = np.ascontiguousarray(po_raw.T)
    for k, h in enumerate(hands):
        _interp_rows(t, h, p.max_hand_dropout_s, rel[k], valid[k], gaps[k])
        rel[k] -= po_rows
    step = max(1, int(round(p.hold_step_s / max(traj.sample_period, 1e-9))))
    ev = slice(None, None, step)  # the evaluation samples d = 0, step, 2 step, ...
    d = np.arange(0, n, step)
    nd = d.shape[0]
    valid_d = valid[:, ev]
    rel_d = rel[:, :, ev]
    limit = (p.max_hold_distance_m + 0.05) ** 2
    if not (valid_d & (np.einsum("hkt,hkt->ht", rel_d, rel_d) <= limit)).any():
        return None
    sm = Smoothed(t, po_raw, p.smooth_window_s, p.max_dropout_s, fast_bounds=True)
    po, so, tr, tv = sm.position, speeds(sm.velocity), sm.t, sm.virtual_t
    # The hands in the object's frame, averaged over the smoothing windows
    # (never across the object's gaps) at the evaluation samples ``d``: prefix
    # sums along contiguous rows (3 H, T + 1).
    csum = np.empty((3 * n_hands, n + 1))
    csum[:, 0] = 0.0
    _to_object_frame(traj.orientation, rel, csum[:, 1:])
    np.cumsum(csum, axis=1, out=csum)
    half_s = 0.5 * p.smooth_window_s
    tv_d = tv[ev]
    lo, hi = window_bounds(tv, tv_d, half_s)
    rows = csum.take(hi, axis=1)
    rows -= csum.take(lo, axis=1)
    rows /= hi - lo
    # (N, H, 3), object frame, metres
    offsets = np.ascontiguousarray(rows.reshape(n_hands, 3, nd).transpose(2, 0, 1))
    po_d = np.ascontiguousarray(po[ev])
    # The window's ends around each evaluation sample: the last one at least
    # half a window before it and the first at least half a window after it
    # (so a window spans the object's own short gaps), within its piece.
    a, b = _window_ends(tv_d, 0.5 * p.hold_window_s)
    breaks = sm.breaks
    if breaks.size:
        piece = np.searchsorted(breaks, d, side="right")
        np.maximum(a, np.searchsorted(piece, piece, side="left"), out=a)
        np.minimum(b, np.searchsorted(piece, piece, side="right") - 1, out=b)
    dpo = po_d.take(b, axis=0)
    dpo -= po_d.take(a, axis=0)
    doff = offsets.take(b, axis=0)
    doff -= offsets.take(a, axis=0)
    tol = np.broadcast_to(p.hold_offset_ratio * np.sqrt(np.einsum("tk,tk->t", dpo, dpo))
                          + p.hold_offset_floor_m, (n_hands, nd))
    if (gaps > 3.0 * traj.sample_period).any():
        ends = np.concatenate((d.take(a), d.take(b)))
        err = np.stack([_gap_errors(g, tr, p.smooth_window_s, p.hand_accel_mps2,
                                    3.0 * traj.sample_period, ends) for g in gaps])
        tol = tol + err[:, :nd] + err[:, nd:]
    rigid = np.einsum("thk,thk->ht", doff, doff) <= tol * tol
    near = np.einsum("thk,thk->ht", offsets, offsets) <= p.max_hold_distance_m ** 2
    cand = valid_d & near & rigid
    held_d = np.zeros((n_hands, nd), dtype=bool)
    # moving samples so far: a run in which the object never moves holds no evidence
    n_moving = np.concatenate(([0], np.cumsum(so[ev] > p.speed_off_mps)))
    t_d = t[ev]
    per_hand = []
    # put-downs: evaluation j holds samples from j step - step // 2 on; the first at or after the cut
    cuts = put_down_cuts(t, po_raw, so, surfaces, p)
    cut_d = -(-(cuts + step // 2) // step)
    cut_d = np.unique(cut_d[cut_d < nd])
    bounds = np.concatenate(([0], cut_d, [nd]))
    for k in range(n_hands):
        starts, stops = true_runs(cand[k])
        # a noise spike shorter than max_flag_gap_s does not cut a hold from its evidence
        starts, stops = bridge_runs(starts, stops, t_d, p.max_flag_gap_s)
        starts, stops = split_runs(starts, stops, cut_d)
        holds = np.zeros(starts.shape[0], dtype=bool)
        tried = np.flatnonzero(n_moving[stops] > n_moving[starts])
        if tried.size:  # runs _moved_with would turn down at once
            tried = tried[_far_enough(po_d, starts[tried], stops[tried], p.hold_evidence_m)]
        for i in tried.tolist():
            s, e = int(starts[i]), int(stops[i])
            if _moved_with(po_d[s:e], offsets[s:e, k], p):
                holds[i] = True
                # a rigid sample vouches for its whole window: the hold spans
                # from the first sample's window start to the last one's end,
                # on its side of any put-down
                side = int(bounds.searchsorted(s, side="right"))
                held_d[k, max(a[s], bounds[side - 1]):min(b[e - 1] + 1, bounds[side])] = True
        per_hand.append((starts, stops, holds))
    if breaks.size:  # gaps of the object a hand carried it across do not end an action
        before = np.minimum((breaks - 1) // step, nd - 1)
        after = np.minimum(-(-breaks // step), nd - 1)
        breaks = breaks[~_carried_across(before, after, held_d, offsets, po_d, p)]
    # each sample takes its nearest evaluation: sample i that of
    # min((i + step // 2) // step, nd - 1), i.e. evaluation j from j step - step // 2
    first = np.arange(nd) * step - step // 2
    first[0] = 0
    found = np.repeat(held_d, np.diff(first, append=n), axis=1), po, so, tr, breaks
    if not runs:
        return found
    return found + (RigidRuns(step, t_d, a, b, cand, tuple(per_hand), cuts),)
