"""Segmentation of a continuous observation log into actions (grasp .. release).

The paper (Section II-C-2-a) splits the trajectories into single sequences: "a
sequence starts as soon as the human grasps the object" and ends "when the hand
and the object are not in contact any more". A log says so in one of three ways,
tried in this order by :func:`segment_recording`:

1. ``"grasped"`` -- the log's grasp flag (:func:`segment_by_grasp_flag`);
2. ``"hands"`` -- tracked hands: the object is held while a hand is close to it
   and moves with it (:func:`segment_by_hands`);
3. ``"motion"`` -- the object's own motion, rest -> motion -> rest
   (:func:`segment_by_motion`).

In every method a candidate whose maximal excursion from its start position is
below :attr:`SegmentationParams.min_excursion_m`, or whose duration is below
:attr:`SegmentationParams.min_duration_s`, is an object merely held or jiggled in
place and is dropped. The excursion is ``max_t |p(t) - p(start)|`` over the
segment (never the start-end displacement: a waving movement that puts the
object back where it was is an action).

Noise handling (all methods share it): positions are smoothed with a centred
moving average over a window in *seconds* (so the same setting fits 30 Hz and
50 Hz), velocities are the difference of smoothed positions one window apart
divided by the difference of the smoothed *times* (the real dt, so missing
samples cost nothing). Time gaps longer than
:attr:`SegmentationParams.max_dropout_s` are not bridged: no window, action or
merge crosses them.

Everything is vectorised with numpy (cumulative sums for the moving averages,
``np.flatnonzero`` on the changes of boolean masks for runs); Python loops run
only over the few candidate actions, never over samples.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from knowledge.errors import ConfigurationError, RecordingError
from knowledge.records.scene import Scene
from knowledge.records.segment import Segment
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory

logger = logging.getLogger(__name__)

__all__ = [
    "SegmentationParams",
    "segment_body",
    "segment_by_grasp_flag",
    "segment_by_hands",
    "segment_by_motion",
    "segment_recording",
]


@dataclass(frozen=True)
class SegmentationParams:
    """Parameters of action segmentation; the defaults are the ``default`` preset.

    Attributes
    ----------
    min_excursion_m : float
        Fewest metres the object must get away from its start position during
        the action (``max |p(t) - p(start)|``, on smoothed positions); below it
        the object was only held or jiggled in place. Default 0.05 m.
    min_duration_s : float
        Shortest action, seconds (first to last sample). Default 0.3 s.
    max_flag_gap_s : float
        Gaps in a held mask (the grasp flag, or a hand's hold) shorter than this,
        measured from the last held sample to the next, are bridged (a
        flickering flag). Seconds. Default 0.2 s.
    smooth_window_s : float
        Width of the centred moving average applied to positions before
        differentiating, and the time lag of the velocity difference, seconds.
        With the default 0.3 s, 1 mm noise at 50 Hz leaves ~1 mm/s of speed
        noise and 8 mm noise at 30 Hz ~13 mm/s. Default 0.3 s.
    speed_on_mps : float
        A motion bout must reach this smoothed speed somewhere, m/s. Default 0.08.
    speed_off_mps : float
        A motion bout is a run of samples whose smoothed speed exceeds this, m/s
        (hysteresis: ``speed_off_mps <= speed_on_mps``). Default 0.02.
    rest_speed_mps : float
        Smoothed speed at or below which the object is at rest, m/s; bouts are
        extended back / forward to the last / first sample at rest. On noisy data
        the level is raised to ``rest_noise_factor`` times the mean speed over the
        rest next to the bout (at most ``speed_off_mps``). Default 0.005 m/s.
    rest_noise_factor : float
        See ``rest_speed_mps``. Dimensionless. Default 3.
    rest_window_s : float
        Length of the rest before (after) a bout over which the tracker's speed
        noise is measured, seconds. Default 0.5 s.
    min_rest_s : float
        Motion bouts separated by a rest shorter than this are one action (a human
        hesitating mid-transport). Seconds. Default 0.8 s.
    max_dropout_s : float
        Time gaps between consecutive samples up to this are bridged (the real dt
        is used); longer gaps split the trajectory. Seconds. Default 0.5 s.
    hand_radius_m : float
        A hand holds the object only while the (smoothed) hand-object distance is
        below this, metres. Default 0.15 m.
    hand_comove_ratio : float
        A hand moves with the object while ``|v_hand - v_object| <=
        hand_comove_ratio * |v_object| + hand_comove_floor_mps``. Dimensionless.
        Default 0.6.
    hand_comove_floor_mps : float
        Absolute slack of that test, m/s (covers tracker noise and a hand resting
        at a resting object). Default 0.05 m/s.
    max_idle_hold_s : float
        A hold is trimmed to at most this long before the object first moves and
        after it last moves (a hand resting at an object long before picking it
        up does not start the action). Seconds. Default 0.5 s.
    """

    min_excursion_m: float = 0.05
    min_duration_s: float = 0.3
    max_flag_gap_s: float = 0.2
    smooth_window_s: float = 0.3
    speed_on_mps: float = 0.08
    speed_off_mps: float = 0.02
    rest_speed_mps: float = 0.005
    rest_noise_factor: float = 3.0
    rest_window_s: float = 0.5
    min_rest_s: float = 0.8
    max_dropout_s: float = 0.5
    hand_radius_m: float = 0.15
    hand_comove_ratio: float = 0.6
    hand_comove_floor_mps: float = 0.05
    max_idle_hold_s: float = 0.5

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigurationError(
                    f"segmentation parameter {f.name}: expected a number, got {value!r}"
                )
            if not np.isfinite(value) or value < 0:
                raise ConfigurationError(
                    f"segmentation parameter {f.name}: expected a finite number >= 0, got {value!r}"
                )
        for name in ("smooth_window_s", "max_dropout_s"):
            if getattr(self, name) <= 0:
                raise ConfigurationError(
                    f"segmentation parameter {name}: expected a number > 0, got {getattr(self, name)!r}"
                )
        if self.speed_off_mps > self.speed_on_mps:
            raise ConfigurationError(
                f"segmentation: expected speed_off_mps <= speed_on_mps (hysteresis), got "
                f"speed_off_mps={self.speed_off_mps!r} > speed_on_mps={self.speed_on_mps!r}"
            )


_DEFAULT = SegmentationParams()


# ---------------------------------------------------------------------------
# Vectorised building blocks
# ---------------------------------------------------------------------------


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop (exclusive) indices of the runs of True in ``mask`` (T,)."""
    m = np.empty(mask.shape[0] + 2, dtype=bool)
    m[0] = m[-1] = False
    m[1:-1] = mask
    edges = np.flatnonzero(m[1:] != m[:-1])
    return edges[0::2], edges[1::2]


def _bridge(starts: np.ndarray, stops: np.ndarray, t: np.ndarray,
            max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Join consecutive runs whose gap (last sample of one to first of the next) < ``max_gap_s``."""
    if starts.size < 2:
        return starts, stops
    split = (t[starts[1:]] - t[stops[:-1] - 1]) >= max_gap_s
    return (np.concatenate((starts[:1], starts[1:][split])),
            np.concatenate((stops[:-1][split], stops[-1:])))


def _split_at(starts: np.ndarray, stops: np.ndarray,
              breaks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split runs at break indices (a break ``k`` separates samples ``k-1`` and ``k``)."""
    if breaks.size == 0 or starts.size == 0:
        return starts, stops
    r = np.searchsorted(starts, breaks, side="right") - 1
    rc = np.maximum(r, 0)
    inside = breaks[(r >= 0) & (starts[rc] < breaks) & (stops[rc] > breaks)]
    if inside.size == 0:
        return starts, stops
    return (np.sort(np.concatenate((starts, inside))),
            np.sort(np.concatenate((stops, inside))))


def _virtual_clock(t: np.ndarray, window_s: float,
                   max_dropout_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clocks of the moving-average windows of :class:`_Smoothed`.

    Returns
    -------
    tr : ndarray, shape (T,)
        Sample times minus the first, seconds.
    tv : ndarray, shape (T,)
        ``tr`` with every gap longer than ``max_dropout_s`` widened beyond a
        window (a virtual clock for the window search only).
    breaks : ndarray of int, shape (B,)
        Indices ``k`` with ``t[k] - t[k-1] > max_dropout_s``.
    """
    tr = t - t[0]
    big = (tr[1:] - tr[:-1]) > max_dropout_s
    if big.any():
        breaks = np.flatnonzero(big) + 1
        tv = tr.copy()
        tv[1:] += np.cumsum(big) * (2.0 * window_s + 1.0)
    else:
        breaks = np.empty(0, dtype=np.intp)
        tv = tr
    return tr, tv, breaks


def _run_excursions(t: np.ndarray, x: np.ndarray, starts: np.ndarray, stops: np.ndarray,
                    window_s: float, max_dropout_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Largest distance from its first sample of the smoothed positions over each run.

    The positions are those of :class:`_Smoothed`, computed only for the runs'
    samples (the cumulative sums they come from are the same prefix sums).

    Parameters
    ----------
    t : ndarray, shape (T,)
    x : ndarray, shape (T, D)
    starts, stops : ndarray of int, shape (R,), R >= 1
        Runs ``[start, stop)``, in order, not overlapping.

    Returns
    -------
    tr : ndarray, shape (T,)
        Sample times minus the first, seconds.
    excursions : ndarray, shape (R,)
        ``max |p(t) - p(start)|`` per run, same unit as ``x``.
    """
    tr, tv, _ = _virtual_clock(t, window_s, max_dropout_s)
    lengths = stops - starts
    first = np.cumsum(lengths) - lengths  # where each run starts among the rows below
    rows = np.arange(int(lengths.sum())) + np.repeat(starts - first, lengths)
    key = tv[rows]
    half = 0.5 * window_s
    lo = tv.searchsorted(key - half, side="left")
    hi = tv.searchsorted(key + half, side="right")
    top = int(hi[-1])
    csum = np.empty((top + 1, x.shape[1]))
    csum[0] = 0.0
    x[:top].cumsum(axis=0, out=csum[1:])
    ps = csum.take(hi, axis=0)
    ps -= csum.take(lo, axis=0)
    ps /= (hi - lo)[:, None]
    ps -= np.repeat(ps[first], lengths, axis=0)
    return tr, np.sqrt(np.maximum.reduceat(np.einsum("ij,ij->i", ps, ps), first))


class _Smoothed:
    """Smoothed positions and velocities of one trajectory at its own sample times.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, seconds, strictly increasing.
    x : ndarray, shape (T, D)
        Samples (positions, metres; D = 3 per body).
    window_s : float
        Moving-average width and velocity lag, seconds.
    max_dropout_s : float
        Longer time gaps split the trajectory into independent pieces.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times minus the first, seconds.
    breaks : ndarray of int, shape (B,)
        Indices ``k`` with ``t[k] - t[k-1] > max_dropout_s``: piece boundaries.
    position : ndarray, shape (T, D)
        Centred moving average over ``window_s`` of ``x`` (windows never cross a
        piece boundary).
    velocity : ndarray, shape (T, D)
        ``(position[b] - position[a]) / (ts[b] - ts[a])`` with ``a``, ``b`` the
        first / last sample within half a window of each sample and ``ts`` the
        equally smoothed times (the real dt, robust to missing samples), m/s.
        Within one window of a piece's ends, where the smoothing windows are
        one-sided and noisy, the first / last full-window velocity is repeated.
    """

    __slots__ = ("t", "breaks", "position", "velocity")

    def __init__(self, t: np.ndarray, x: np.ndarray, window_s: float, max_dropout_s: float):
        n = t.shape[0]
        tr, tv, self.breaks = _virtual_clock(t, window_s, max_dropout_s)
        self.t = tr
        half = 0.5 * window_s
        lo = tv.searchsorted(tv - half, side="left")
        hi = tv.searchsorted(tv + half, side="right")
        # Window means from one cumulative sum over [t, x] (times relative to the
        # first sample keep the sums precise for absolute clock stamps).
        csum = np.zeros((n + 1, 1 + x.shape[1]))
        csum[1:, 0] = tr
        csum[1:, 1:] = x
        np.cumsum(csum, axis=0, out=csum)
        mean = csum.take(hi, axis=0)
        mean -= csum.take(lo, axis=0)
        mean /= (hi - lo)[:, None]
        self.position = mean[:, 1:]
        # Velocity from the smoothed [t, x] half a window before and after.
        dm = mean.take(hi - 1, axis=0)
        dm -= mean.take(lo, axis=0)
        den = dm[:, 0]
        den[den <= 0.0] = np.inf
        v = dm[:, 1:]
        v /= den[:, None]
        edges = [0, *self.breaks.tolist(), n]
        for i0, i1 in zip(edges[:-1], edges[1:], strict=True):
            f = int(tv.searchsorted(tv[i0] + window_s, side="left"))
            g = int(tv.searchsorted(tv[i1 - 1] - window_s, side="right")) - 1
            if f > g:  # piece shorter than two windows: one velocity for all of it
                f = g = (i0 + i1 - 1) // 2
            v[i0:f] = v[f]
            v[g + 1:i1] = v[g]
        self.velocity = v


def _speed(v: np.ndarray) -> np.ndarray:
    """Row norms of (T, 3) velocities, m/s."""
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def _keep(object_name: str, ps: np.ndarray, t: np.ndarray, start: int, stop: int,
          params: SegmentationParams) -> bool:
    """Whether a candidate ``[start, stop)`` is an action (excursion and duration tests)."""
    def excursion() -> float:
        d = ps[start:stop] - ps[start]
        return float(np.sqrt(np.einsum("ij,ij->i", d, d).max()))

    return _accept(object_name, t, start, stop, excursion, params)


def _accept(object_name: str, t: np.ndarray, start: int, stop: int,
            excursion: float | Callable[[], float], params: SegmentationParams) -> bool:
    """:func:`_keep` given the excursion (metres, or a function computing it when needed)."""
    duration = float(t[stop - 1] - t[start])
    if duration < params.min_duration_s:
        logger.debug("%s: dropped candidate [%d, %d): duration %.3f s < %.3f s",
                     object_name, start, stop, duration, params.min_duration_s)
        return False
    if callable(excursion):
        excursion = excursion()
    if excursion < params.min_excursion_m:
        logger.debug("%s: dropped candidate [%d, %d): excursion %.4f m < %.4f m (held in place)",
                     object_name, start, stop, excursion, params.min_excursion_m)
        return False
    return True


def _params(params: SegmentationParams | None) -> SegmentationParams:
    if params is None:
        return _DEFAULT
    if not isinstance(params, SegmentationParams):
        raise ConfigurationError(
            f"segmentation: expected SegmentationParams, got {type(params).__name__}"
        )
    return params


# ---------------------------------------------------------------------------
# 1. Grasp flag
# ---------------------------------------------------------------------------


def segment_by_grasp_flag(body: TrackedBody,
                          params: SegmentationParams | None = None) -> list[Segment]:
    """Actions as the runs of the body's grasp flag.

    Parameters
    ----------
    body : TrackedBody
        With ``grasped`` (bool, shape (T,)) set.
    params : SegmentationParams, optional
        Uses ``max_flag_gap_s`` (flicker bridging), ``min_duration_s``,
        ``min_excursion_m`` and ``smooth_window_s`` (for the excursion).

    Returns
    -------
    list of Segment
        ``method="grasped"``, in time order; ``start`` is the first flagged sample
        of a run, ``stop`` one past its last.

    Raises
    ------
    RecordingError
        If the body has no grasp flag.
    """
    p = _params(params)
    if body.grasped is None:
        raise RecordingError(
            f"body {body.name!r}: expected a grasp flag (column 'grasped') to segment by, got none"
        )
    traj = body.trajectory
    starts, stops = _runs(body.grasped)
    if starts.size == 0:
        return []
    starts, stops = _bridge(starts, stops, traj.t, p.max_flag_gap_s)
    tr, excursions = _run_excursions(traj.t, traj.position, starts, stops, p.smooth_window_s,
                                     p.max_dropout_s)
    return [Segment(body.name, traj, s, e, "grasped")
            for s, e, x in zip(starts.tolist(), stops.tolist(), excursions.tolist(), strict=True)
            if _accept(body.name, tr, s, e, x, p)]


# ---------------------------------------------------------------------------
# 2. Tracked hands
# ---------------------------------------------------------------------------


def _interp_positions(t: np.ndarray, hand: Trajectory,
                      max_dropout_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Hand positions linearly interpolated to times ``t`` and where that is valid.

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


def _hand_name(hand) -> tuple[str, Trajectory]:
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
    """
    p = _params(params)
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
    sm = _Smoothed(t, x, p.smooth_window_s, p.max_dropout_s)
    ps = sm.position
    po, vo = ps[:, :3], sm.velocity[:, :3]
    so = _speed(vo)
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
    starts, stops = _runs(held.any(axis=0))
    if starts.size == 0:
        return []
    starts, stops = _bridge(starts, stops, t, p.max_flag_gap_s)
    starts, stops = _split_at(starts, stops, sm.breaks)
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
        if not _keep(body.name, po, tr, s2, e2, p):
            continue
        k = int(np.argmax(held[:, s2:e2].sum(axis=1)))
        segments.append(Segment(body.name, traj, s2, e2, "hands", named[k][0]))
    return segments


# ---------------------------------------------------------------------------
# 3. The object's own motion
# ---------------------------------------------------------------------------


def segment_by_motion(body: TrackedBody,
                      params: SegmentationParams | None = None) -> list[Segment]:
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
    5. Candidates failing ``min_duration_s`` / ``min_excursion_m`` are dropped.

    Parameters
    ----------
    body : TrackedBody
        The object; its ``grasped`` flag is ignored.
    params : SegmentationParams, optional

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
    p = _params(params)
    traj = body.trajectory
    n = len(traj)
    if n < 2:
        return []
    sm = _Smoothed(traj.t, traj.position, p.smooth_window_s, p.max_dropout_s)
    t = sm.t
    ps = sm.position
    speed = _speed(sm.velocity)
    starts, stops = _runs(speed > p.speed_off_mps)
    if starts.size == 0:
        return []
    starts, stops = _split_at(starts, stops, sm.breaks)
    # Max speed per run: reduceat over interleaved [start, stop) boundaries.
    ext = np.empty(n + 1)
    ext[:n] = speed
    ext[n] = 0.0
    bounds = np.empty(2 * starts.size, dtype=np.intp)
    bounds[0::2] = starts
    bounds[1::2] = stops
    on = np.maximum.reduceat(ext, bounds)[0::2] > p.speed_on_mps
    if not on.any():
        return []
    A, B = starts[on], stops[on]
    m = A.size
    # Per bout, vectorised: the samples it may extend over (up to the neighbouring
    # bouts and the piece edges) and its rest windows before / after.
    edges = np.concatenate(([0], sm.breaks, [n]))
    piece = edges.searchsorted(A, side="right") - 1
    lo_lim = np.maximum(np.concatenate(([0], B[:-1])), edges[piece])
    hi_lim = np.minimum(np.concatenate((A[1:], [n])), edges[piece + 1])
    window = p.smooth_window_s
    ta, tb = t[A], t[B - 1]
    q = t.searchsorted(np.concatenate((ta - window - p.rest_window_s, tb + window)), side="left")
    r = t.searchsorted(np.concatenate((ta - window, tb + window + p.rest_window_s)), side="right")
    r0 = np.maximum(lo_lim, q[:m])
    r1 = np.minimum(A, np.maximum(r0, r[:m]))
    q1 = np.minimum(hi_lim, r[m:])
    q0 = np.maximum(B, np.minimum(q1, q[m:]))
    # Rest level per window: rest_noise_factor x mean speed (cumulative sums).
    cs = np.zeros(n + 1)
    np.cumsum(speed, out=cs[1:])
    w0 = np.concatenate((r0, q0))
    w1 = np.concatenate((r1, q1))
    count = w1 - w0
    noise = (cs[w1] - cs[w0]) / np.maximum(count, 1)
    level = np.where(count >= 2, np.maximum(p.rest_speed_mps, p.rest_noise_factor * noise),
                     p.rest_speed_mps)
    level = np.minimum(level, p.speed_off_mps).tolist()
    A, B, lo_lim, hi_lim = A.tolist(), B.tolist(), lo_lim.tolist(), hi_lim.tolist()
    pieces = piece.tolist()

    bouts: list[list[int]] = []
    bout_piece = -1
    for k in range(m):
        a, b, lo, hi = A[k], B[k], lo_lim[k], hi_lim[k]
        # Back to where the object left rest: the last sample before the bout whose
        # speed is down at the rest level; forward to the first such sample after it.
        below = (speed[lo:a] <= level[k]).nonzero()[0]
        start = lo + int(below[-1]) if below.size else lo
        below = (speed[b:hi] <= level[m + k]).nonzero()[0]
        stop = b + int(below[0]) + 1 if below.size else hi
        # Merge with the previous bout across a short rest within the same piece.
        if bouts and pieces[k] == bout_piece:
            prev = bouts[-1]
            if start < prev[1] or t[start] - t[prev[1] - 1] < p.min_rest_s:
                prev[1] = max(prev[1], stop)
                continue
        bouts.append([start, stop])
        bout_piece = pieces[k]

    return [Segment(body.name, traj, s, e, "motion") for s, e in bouts
            if _keep(body.name, ps, t, s, e, p)]


# ---------------------------------------------------------------------------
# 4. A whole recording
# ---------------------------------------------------------------------------


def segment_body(body: TrackedBody, hands: Sequence[Trajectory] = (),
                 params: SegmentationParams | None = None) -> list[Segment]:
    """Segment one object by the best evidence it has.

    The grasp flag when ``body.grasped`` is set; else the tracked ``hands`` when
    any are given; else the object's own motion. Each segment carries the grasp
    type the recording names most often during it (``body.grasp_type``).
    """
    if body.grasped is not None:
        found = segment_by_grasp_flag(body, params)
    elif hands:
        found = segment_by_hands(body, hands, params)
    else:
        found = segment_by_motion(body, params)
    if body.grasp_type is not None:
        found = [replace(s, grasp=body.grasp_during(s.start, s.stop)) for s in found]
    return found


def segment_recording(recording: Recording, scene: Scene | None = None,
                      params: SegmentationParams | None = None) -> list[Segment]:
    """All actions of all objects of a recording, sorted by start time.

    Parameters
    ----------
    recording : Recording
    scene : Scene, optional
        Says which bodies are objects (:meth:`Scene.is_object`; hands never are)
        and names the tracked hands. Without a scene every body is an object and
        no hand is known.
    params : SegmentationParams, optional

    Returns
    -------
    list of Segment
        Sorted by ``t_start`` (then object name). Per object, the method is the
        grasp flag when the body has one; else the scene's hands present in the
        recording; else the object's motion.
    """
    p = _params(params)
    scene = scene if scene is not None else Scene()
    hands = []
    for name in scene.hands:
        hb = recording.bodies.get(name)
        if hb is not None:
            h = hb.trajectory
            if h.name != name:
                h = Trajectory.trusted(h.t, h.position, h.orientation, name)
            hands.append(h)
    segments: list[Segment] = []
    for name, body in recording.bodies.items():
        if not scene.is_object(name):
            continue
        found = segment_body(body, hands, p)
        logger.debug("%s: %d action(s) by %s", name, len(found),
                     found[0].method if found else "-")
        segments.extend(found)
    segments.sort(key=lambda s: (s.t_start, s.object))
    return segments
