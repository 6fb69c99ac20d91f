"""Windowed orientation features of one action, the input of the rotation classifier.

Paper, Section II-C-1-b: an overlapping window of 400 ms with 200 ms overlap is
slid over the action; per window, an angle feature describes how far the body
has turned since the start of the action. Two features are offered:

* :func:`gravity_tilt_features` (the default): the angle between gravity
  expressed in the body frame now and at rest, i.e. the *tilt*. A turn about the
  vertical leaves it at zero, which is what "rotation relative to the
  gravitational vector" asks for. Values are on a fixed scale (angle / pi, so in
  [0, 1]) and need no per-object normalisation.
* :func:`axis_angle_features` (the paper's): per body axis, the angle between
  the axis now and at the start of the action, in radians. A pure yaw turn
  moves two of the three axes, so it looks like a rotation. The paper divides it
  by each object's maximum angle, see :class:`PerObjectAngleScale`.

Windows are in samples of the trajectory, built from its time stamps by
:func:`window_bounds`. Everything is vectorised over samples and windows.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Sequence

import numpy as np

from knowledge.errors import ConfigurationError, TrajectoryError, not_fitted
from knowledge.estimator import Estimator
from knowledge.features import ragged
from knowledge.features.preprocessing import moving_average
from knowledge.features.ragged import Ranges, local_index, offsets_of, owners, range_reduce
from knowledge.trajectories.quaternion import inverse_rotate
from knowledge.trajectories.trajectory import Trajectory

_log = logging.getLogger(__name__)
_AXES = np.eye(3)

#: Window length of the paper, seconds.
WINDOW_S = 0.4
#: Window step of the paper (400 ms windows overlapping by 200 ms), seconds.
STEP_S = 0.2
#: Time tolerance when placing window edges on sample times, seconds.
TIME_TOLERANCE_S = 1e-6
#: Tilt angles are divided by this (radians), which maps 0..180 deg onto 0..1.
TILT_SCALE_RAD = math.pi
#: Margin on the cosine of the deadband below which :func:`gravity_tilt_features`
#: takes an action for upright throughout without smoothing (rounding is ~1e-16).
UPRIGHT_MARGIN = 1e-9
#: Columns of :func:`gravity_tilt_features`.
TILT_FEATURE_NAMES = ("mean_tilt", "max_tilt", "tilt_range")
#: Columns of :func:`axis_angle_features`.
AXIS_FEATURE_NAMES = ("x_axis_angle", "y_axis_angle", "z_axis_angle")


def _check_window(window_s: float, step_s: float) -> tuple[float, float]:
    try:
        window_s = float(window_s)
        step_s = float(step_s)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(
            f"window_s and step_s: expected positive numbers of seconds, got "
            f"{window_s!r} and {step_s!r}"
        ) from exc
    for label, value in (("window_s", window_s), ("step_s", step_s)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigurationError(f"{label}: expected a positive number of seconds, got {value!r}")
    return window_s, step_s


def window_bounds(
    t: np.ndarray, window_s: float = WINDOW_S, step_s: float = STEP_S
) -> tuple[np.ndarray, np.ndarray]:
    """Sample-index windows of ``window_s`` seconds every ``step_s`` seconds.

    Window ``k`` covers the samples with
    ``t[0] + k * step_s <= t <= t[0] + k * step_s + window_s`` (closed, with a
    1 us tolerance). There are ``floor((t[-1] - t[0] - window_s) / step_s) + 1``
    windows, so the last one ends at most ``step_s`` before the last sample; a
    trajectory shorter than one window gives one window over all its samples.
    Windows that hold no sample (gaps in the recording) are left out.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times, seconds, strictly increasing, ``T >= 1``.
    window_s : float
        Window length, seconds (paper: 0.4).
    step_s : float
        Time between window starts, seconds (paper: 0.2, i.e. 200 ms overlap).

    Returns
    -------
    starts, stops : ndarray of int, shape (W,)
        Window ``k`` is the samples ``starts[k] .. stops[k] - 1``;
        ``stops > starts`` always.

    Raises
    ------
    TrajectoryError
        ``t`` is not a non-empty 1-D array of finite times.
    ConfigurationError
        ``window_s`` or ``step_s`` is not a positive number.
    """
    window_s, step_s = _check_window(window_s, step_s)
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.shape[0] == 0:
        raise TrajectoryError(f"window_bounds: expected t of shape (T,) with T >= 1, got {t.shape}")
    t0, t1 = float(t[0]), float(t[-1])
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise TrajectoryError("window_bounds: expected finite times, got a non-finite t[0] or t[-1]")
    n = t.shape[0]
    duration = t1 - t0
    if duration <= window_s + TIME_TOLERANCE_S:
        return np.zeros(1, dtype=np.intp), np.full(1, n, dtype=np.intp)
    count = int(math.floor((duration - window_s) / step_s + 1e-9)) + 1
    begin = step_s * np.arange(count)
    begin += t[0]
    starts = t.searchsorted(begin - TIME_TOLERANCE_S, side="left")
    begin += window_s
    stops = t.searchsorted(begin + TIME_TOLERANCE_S, side="right")
    keep = stops > starts
    if not keep.all():
        _log.debug("window_bounds: %d of %d windows hold no sample", int((~keep).sum()), count)
        starts, stops = starts[keep], stops[keep]
    return starts.astype(np.intp, copy=False), stops.astype(np.intp, copy=False)


def _window_mean(values: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Mean of ``values`` (T, c) over each window, shape (W, c), via a cumulative sum."""
    cs = np.zeros((values.shape[0] + 1, values.shape[1]))
    np.cumsum(values, axis=0, out=cs[1:])
    return (cs[stops] - cs[starts]) / (stops - starts)[:, None]


def _window_mean_max_min(values: np.ndarray, starts: np.ndarray,
                         stops: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean, maximum and minimum of 1-D ``values`` (T,) over each window, shapes (W,).

    The mean comes from a cumulative sum, the extrema from :func:`range_reduce`
    (windows are non-empty).
    """
    n = values.shape[0]
    cs = np.empty(n + 1)
    cs[0] = 0.0
    values.cumsum(out=cs[1:])
    mean = cs[stops] - cs[starts]
    mean /= stops - starts
    windows = Ranges(starts, stops)
    return mean, range_reduce(np.maximum, values, windows), range_reduce(np.minimum, values, windows)


def _check_trajectory_arg(trajectory) -> tuple[np.ndarray, np.ndarray]:
    t = getattr(trajectory, "t", None)
    q = getattr(trajectory, "orientation", None)
    if t is None or q is None:
        raise TrajectoryError(
            f"expected a Trajectory (with t and orientation), got {type(trajectory).__name__}"
        )
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if t.ndim != 1 or t.shape[0] == 0 or q.shape != (t.shape[0], 4):
        name = getattr(trajectory, "name", "trajectory")
        raise TrajectoryError(
            f"{name}: expected t (T,) with T >= 1 and orientation (T, 4), got t {t.shape} "
            f"and orientation {q.shape}"
        )
    return t, q


def window_bounds_batch(t: np.ndarray, offsets: np.ndarray, window_s: float = WINDOW_S,
                        step_s: float = STEP_S) -> tuple[np.ndarray, Ranges]:
    """:func:`window_bounds` of every action, as rows of the concatenated samples.

    Parameters
    ----------
    t : ndarray, shape (N,)
        The actions' sample times end to end (action ``i`` is rows
        ``offsets[i] .. offsets[i + 1] - 1``, at least one), seconds.
    offsets : ndarray of int, shape (n + 1,)
    window_s, step_s : float
        Seconds.

    Returns
    -------
    window_offsets : ndarray of int, shape (n + 1,)
        Action ``i``'s windows are ``window_offsets[i] .. window_offsets[i + 1] - 1``.
    windows : Ranges
        Rows of each window (W windows in all); equal to the per-action windows
        shifted by the action's offset.
    """
    window_s, step_s = _check_window(window_s, step_s)
    first = offsets[:-1]
    t0 = t[first]
    count, long = _window_count(t, offsets, window_s, step_s)
    window_offsets = offsets_of(count)
    owner = owners(window_offsets)
    begin = step_s * local_index(window_offsets)
    begin += t0[owner]
    # searchsorted within each action: complex numbers order by (real, imaginary),
    # so (action, time) keys are sorted and each search stays in its action.
    keys = owners(offsets) + 1j * t
    starts = keys.searchsorted(owner + 1j * (begin - TIME_TOLERANCE_S), side="left")
    begin += window_s
    stops = keys.searchsorted(owner + 1j * (begin + TIME_TOLERANCE_S), side="right")
    single = np.repeat(~long, count)
    starts[single] = first[owner[single]]
    stops[single] = offsets[1:][owner[single]]
    keep = stops > starts
    if not keep.all():
        _log.debug("window_bounds_batch: %d of %d windows hold no sample", int((~keep).sum()), len(keep))
        starts, stops = starts[keep], stops[keep]
        window_offsets = offsets_of(range_reduce(np.add, keep.astype(np.intp),
                                                 Ranges.of_offsets(window_offsets)))
    return window_offsets, Ranges(starts, stops)


def window_counts_batch(t: np.ndarray, offsets: np.ndarray, window_s: float = WINDOW_S,
                        step_s: float = STEP_S) -> np.ndarray:
    """How many windows :func:`window_bounds` gives each action, shape (n,).

    Parameters as for :func:`window_bounds_batch`. A window holds a sample
    whenever the action's samples are closer together than the window (with a
    margin for the 1 us tolerance and rounding), so only actions with a larger
    gap are searched.
    """
    window_s, step_s = _check_window(window_s, step_s)
    count, _ = _window_count(t, offsets, window_s, step_s)
    gaps = np.zeros(len(count))
    pairs = Ranges(offsets[:-1], offsets[1:] - 1)
    some = pairs.lengths > 0
    if some.any():
        gaps[some] = range_reduce(np.maximum, t[1:] - t[:-1], pairs.subset(some))
    gappy = np.flatnonzero(gaps > window_s - 2 * TIME_TOLERANCE_S)
    if gappy.size:
        index, sub = ragged.select_index(offsets, gappy)
        count[gappy] = np.diff(window_bounds_batch(t[index], sub, window_s, step_s)[0])
    return count


def _window_count(t: np.ndarray, offsets: np.ndarray, window_s: float,
                  step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Windows of every action before empty ones are left out (:func:`window_bounds`).

    Returns the counts (n,) and whether each action is longer than one window
    (else its one window is all its samples), bool (n,).
    """
    first, last = offsets[:-1], offsets[1:] - 1
    duration = t[last] - t[first]
    long = duration > window_s + TIME_TOLERANCE_S
    count = np.ones(len(first), dtype=np.intp)
    count[long] = np.floor((duration[long] - window_s) / step_s + 1e-9).astype(np.intp) + 1
    return count, long


def _bilinear_rotation_form(g: np.ndarray, h: np.ndarray) -> np.ndarray:
    """4x4 symmetric ``M`` with ``q^T M q == g . (R(q) h)`` for unit quaternions ``q``.

    With ``q = (u, w)``, ``R(q) = (w^2 - |u|^2) I + 2 u u^T + 2 w [u]_x``, so
    ``g . R h = (g.h)(w^2 - |u|^2) + 2 (g.u)(h.u) + 2 w u.(h x g)``: a quadratic
    form in ``q``, evaluated for all samples with one matrix product.

    Parameters
    ----------
    g, h : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (4, 4)
    """
    g0, g1, g2 = (float(v) for v in g)
    h0, h1, h2 = (float(v) for v in h)
    gh = g0 * h0 + g1 * h1 + g2 * h2
    c0, c1, c2 = h1 * g2 - h2 * g1, h2 * g0 - h0 * g2, h0 * g1 - h1 * g0
    return np.array([
        [2 * g0 * h0 - gh, g0 * h1 + h0 * g1, g0 * h2 + h0 * g2, c0],
        [g1 * h0 + h1 * g0, 2 * g1 * h1 - gh, g1 * h2 + h1 * g2, c1],
        [g2 * h0 + h2 * g0, g2 * h1 + h2 * g1, 2 * g2 * h2 - gh, c2],
        [c0, c1, c2, gh],
    ])


@functools.lru_cache(maxsize=16)
def _gravity_forms(g: tuple[float, float, float]) -> np.ndarray:
    """The three forms of ``g . (R(q) e_k)``, k = x, y, z, side by side, shape (4, 12), read-only.

    Gravity in the body frame is ``g_b(q) = ((q @ forms).reshape(3, 4) @ q)``; cached
    per gravity direction (one per scene).
    """
    forms = np.concatenate([_bilinear_rotation_form(g, e) for e in _AXES], axis=1)
    forms.setflags(write=False)
    return forms


def _rotation_matrix(q: np.ndarray) -> np.ndarray:
    """``R(q)`` of one unit quaternion xyzw, shape (3, 3) (scalar code, fast for one)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _unit_quaternion(reference, where: str) -> np.ndarray:
    ref = np.asarray(reference, dtype=float)
    norm = float(np.linalg.norm(ref)) if ref.shape == (4,) else 0.0
    if ref.shape != (4,) or not np.isfinite(ref).all() or norm < 1e-9:
        raise TrajectoryError(
            f"{where}: expected a unit quaternion (qx, qy, qz, qw) of shape (4,), got "
            f"{np.asarray(reference).tolist()!r}"
        )
    return ref / norm


def axis_angle_features(
    trajectory: Trajectory,
    window_s: float = WINDOW_S,
    step_s: float = STEP_S,
    *,
    reference: np.ndarray | None = None,
) -> np.ndarray:
    """The paper's feature: per window, the angles of the body axes to their start.

    For each sample the angle between body axis ``i`` (x, y, z) now and the same
    axis at the start of the action is ``arccos((R_0^T R(t))_ii)``; the feature is
    its mean over the window's samples. A turn about the vertical changes the x
    and y angles, so this feature does not separate a yaw from a tilt.

    Parameters
    ----------
    trajectory : Trajectory
        The action, orientation (T, 4) xyzw body to world.
    window_s, step_s : float
        Window length and step, seconds (see :func:`window_bounds`).
    reference : array_like, shape (4,), optional
        Orientation (xyzw) the angles are measured from; default: the first sample.

    Returns
    -------
    ndarray, shape (W, 3)
        Mean angle of the x, y and z body axes per window, radians in [0, pi].
        Not normalised; see :class:`PerObjectAngleScale`.
    """
    t, q = _check_trajectory_arg(trajectory)
    starts, stops = window_bounds(t, window_s, step_s)
    q0 = q[0] if reference is None else _unit_quaternion(reference, "axis_angle_features: reference")
    r0 = _rotation_matrix(q0)
    # cos of axis i's angle: (R0 e_i) . (R(t) e_i), one quadratic form in q(t) per axis.
    forms = np.concatenate([_bilinear_rotation_form(r0[:, i], _AXES[i]) for i in range(3)], axis=1)
    cos = np.einsum("tij,tj->ti", (q @ forms).reshape(-1, 3, 4), q)
    angles = np.arccos(np.clip(cos, -1.0, 1.0))
    return _window_mean(angles, starts, stops)


def gravity_tilt_features(
    trajectory: Trajectory,
    gravity: Sequence[float] = (0.0, 0.0, -1.0),
    window_s: float = WINDOW_S,
    step_s: float = STEP_S,
    reference: np.ndarray | None = None,
    deadband_rad: float = 0.0,
    smoothing_samples: int = 1,
) -> np.ndarray:
    """The default feature: per window, the tilt of the body against gravity.

    Gravity is expressed in the body frame, ``g_b(t) = R(t)^T g``, and the tilt
    is the angle between ``g_b(t)`` and ``g_b`` of the reference orientation. A
    rotation about the gravity axis leaves the tilt at zero; tilting by ``a``
    radians gives ``a``. Per window: the mean tilt, the largest tilt and the
    tilt's range (max - min), each divided by ``TILT_SCALE_RAD`` (pi), so 0..180
    deg maps onto 0..1 on the same scale for every object. Sensor orientation
    noise of a few degrees gives values of a few hundredths.

    Parameters
    ----------
    trajectory : Trajectory
        The action, orientation (T, 4) xyzw body to world.
    gravity : array_like, shape (3,)
        Gravity direction in the world frame (any non-zero length).
    window_s, step_s : float
        Window length and step, seconds (see :func:`window_bounds`).
    reference : array_like, shape (4,) or (R, 4), optional
        Rest orientation (xyzw) the tilt is measured from, e.g. the last sample
        before the grasp, or several rest samples whose mean gravity direction
        is the reference; default: the trajectory's first sample.
    deadband_rad : float
        Tilts up to this angle count as upright: the tilt used is
        ``max(0, tilt - deadband_rad)``. Sensor noise and the wobble of an
        object carried upright then give exactly zero, so the codebook cannot
        spend symbols on them.
    smoothing_samples : int
        Moving average over the body-frame gravity directions before the tilt is
        measured (averaging directions, not angles, leaves no noise bias).

    Returns
    -------
    ndarray, shape (W, 3)
        Columns ``TILT_FEATURE_NAMES``: mean tilt, max tilt, tilt range per
        window, radians / pi, in [0, 1].

    Raises
    ------
    ConfigurationError
        ``gravity`` is not a finite non-zero 3-vector, or bad window parameters.
    TrajectoryError
        Bad trajectory or ``reference``.
    """
    g = np.asarray(gravity, dtype=float)
    g_norm = math.sqrt(float(g @ g)) if g.shape == (3,) else 0.0
    if not (math.isfinite(g_norm) and g_norm > 1e-12):
        raise ConfigurationError(
            f"gravity: expected a finite non-zero vector of shape (3,), got "
            f"{np.asarray(gravity).tolist()!r}"
        )
    g = g / g_norm
    t, q = _check_trajectory_arg(trajectory)
    starts, stops = window_bounds(t, window_s, step_s)
    ref = None if reference is None else np.asarray(reference, dtype=float)
    if ref is not None and ref.ndim == 2 and ref.shape[1] == 4 and len(ref) >= 1:
        rest = ref / np.sqrt(np.add.reduce(ref * ref, axis=1, keepdims=True))  # as np.linalg.norm
        g_ref = np.add.reduce(inverse_rotate(rest, g), axis=0)
        g_ref /= len(rest)  # the mean
        g_ref /= math.sqrt(float(g_ref @ g_ref))
    else:
        q0 = q[0] if ref is None else _unit_quaternion(ref, "gravity_tilt_features: reference")
        g_ref = _rotation_matrix(q0).T @ g
    if smoothing_samples > 1:
        # g_b(t)_k = g . (R(t) e_k): three quadratic forms in q(t), one matrix product.
        qf = (q @ _gravity_forms(tuple(g.tolist()))).reshape(len(q), 3, 4)
        g_body = np.einsum("tki,ti->tk", qf, q)
        # Smoothing averages directions, and a mean of directions within the
        # deadband of g_ref is within it too: when no sample tilts beyond the
        # deadband (with a margin for rounding), every feature is 0.
        if (0 < deadband_rad < 0.5 * math.pi
                and float((g_body @ g_ref).min()) >= math.cos(deadband_rad) + UPRIGHT_MARGIN):
            return np.zeros((len(starts), 3))
        g_body = moving_average(g_body, int(smoothing_samples))
        cos = g_body @ g_ref
        g_body *= g_body
        cos /= np.sqrt(np.add.reduce(g_body, axis=1))  # |g_body|, as np.linalg.norm
    else:
        # g_b(t) . g_ref == g . (R(t) g_ref), a quadratic form in q(t).
        cos = np.einsum("ti,ti->t", q @ _bilinear_rotation_form(g, g_ref), q)
    tilt = np.arccos(cos.clip(-1.0, 1.0, out=cos), out=cos)
    if deadband_rad > 0:
        tilt -= deadband_rad
        np.maximum(tilt, 0.0, out=tilt)
    if not tilt.any():  # upright throughout: every feature is 0
        return np.zeros((len(starts), 3))
    mean, high, low = _window_mean_max_min(tilt, starts, stops)
    out = np.empty((len(starts), 3))
    out[:, 0] = mean
    out[:, 1] = high
    out[:, 2] = high - low
    out *= 1.0 / TILT_SCALE_RAD
    return out


def gravity_tilt_features_batch(
    samples: ragged.RaggedTrajectories,
    gravity: Sequence[float] = (0.0, 0.0, -1.0),
    window_s: float = WINDOW_S,
    step_s: float = STEP_S,
    references: tuple[np.ndarray, np.ndarray] | None = None,
    deadband_rad: float = 0.0,
    smoothing_samples: np.ndarray | int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`gravity_tilt_features` of every action of ``samples``.

    Parameters
    ----------
    samples : RaggedTrajectories
        n actions, N samples.
    gravity, window_s, step_s, deadband_rad
        As for :func:`gravity_tilt_features`.
    references : (ndarray, ndarray), optional
        ``(orientations, offsets)``: rest orientations (R, 4) of all actions end to
        end, action ``i``'s rows ``offsets[i] .. offsets[i + 1] - 1`` (none: the
        action's first sample, as ``reference=None``); default none for all.
    smoothing_samples : int or ndarray of int, shape (n,)

    Returns
    -------
    features : ndarray, shape (W, 3)
        All actions' windows, in order; columns ``TILT_FEATURE_NAMES``.
    window_offsets : ndarray of int, shape (n + 1,)
        Action ``i``'s windows are rows ``window_offsets[i] .. window_offsets[i + 1] - 1``.

    Notes
    -----
    Actions smoothed over more than one sample are computed together, and only
    those that tilt beyond the deadband are smoothed at all; the others (and a
    gravity the per-action function rejects) go through
    :func:`gravity_tilt_features` one by one. Equal to the per-action features
    to rounding (the quadratic forms are summed in another order).
    """
    n = len(samples)
    smoothing = np.broadcast_to(np.asarray(smoothing_samples, dtype=np.intp), (n,))
    g = np.asarray(gravity, dtype=float)
    g_norm = math.sqrt(float(g @ g)) if g.shape == (3,) else 0.0
    offsets, t = samples.offsets, samples.t
    if references is None:
        references = (np.zeros((0, 4)), np.zeros(n + 1, dtype=np.intp))
    ref_q, ref_offsets = references
    window_offsets = offsets_of(window_counts_batch(t, offsets, window_s, step_s))
    out = np.zeros((window_offsets[-1], 3))
    batched = smoothing > 1
    if not (math.isfinite(g_norm) and g_norm > 1e-12):
        batched = np.zeros(n, dtype=bool)
    for i in np.flatnonzero(~batched).tolist():
        a, b = offsets[i], offsets[i + 1]
        r0, r1 = ref_offsets[i], ref_offsets[i + 1]
        traj = Trajectory.trusted(t[a:b], samples.position[a:b], samples.orientation[a:b])
        out[window_offsets[i]:window_offsets[i + 1]] = gravity_tilt_features(
            traj, gravity, window_s, step_s, ref_q[r0:r1] if r1 > r0 else None,
            deadband_rad, int(smoothing[i]))
    if not batched.any():
        return out, window_offsets
    g = g / g_norm
    g_ref = np.empty((n, 3))
    mine = np.flatnonzero(np.diff(ref_offsets) > 0)
    if mine.size:
        sums = range_reduce(np.add, _rest_gravity(ref_q, g),
                            Ranges(ref_offsets[mine], ref_offsets[mine + 1])).T
        sums /= np.diff(ref_offsets)[mine][:, None]
        g_ref[mine] = sums / np.sqrt(np.add.reduce(sums * sums, axis=1))[:, None]
    for i in np.flatnonzero(np.diff(ref_offsets) == 0).tolist():
        g_ref[i] = _rotation_matrix(samples.orientation[offsets[i]]).T @ g
    lengths = samples.lengths
    flat = ~batched
    if 0 < deadband_rad < 0.5 * math.pi:
        # As gravity_tilt_features: no sample beyond the deadband (with a margin
        # for rounding) means upright throughout, every feature 0.
        cos = _reference_cosines(samples.orientation_columns, g, g_ref, lengths)
        flat |= range_reduce(np.minimum, cos, samples.ranges) >= math.cos(deadband_rad) + UPRIGHT_MARGIN
    tilted = np.flatnonzero(~flat)
    if not tilted.size:
        return out, window_offsets
    cols, sub = ragged.select_index(offsets, tilted)
    sub_lengths = np.diff(sub)
    g_body = _body_gravity(samples.orientation_columns.take(cols, axis=1), g)
    g_body = ragged.moving_average_columns(g_body, sub, smoothing[tilted])
    cos = _dot_columns(g_body, g_ref[tilted], sub_lengths)
    g_body *= g_body
    cos /= np.sqrt(np.add.reduce(g_body, axis=0))  # |g_body|, as np.linalg.norm
    tilt = np.arccos(cos.clip(-1.0, 1.0, out=cos), out=cos)
    if deadband_rad > 0:
        tilt -= deadband_rad
        np.maximum(tilt, 0.0, out=tilt)
    _, wins = window_bounds_batch(t[cols], sub, window_s, step_s)
    which, _ = ragged.select_index(window_offsets, tilted)
    high = range_reduce(np.maximum, tilt, wins)
    feats = out[which]
    feats[:, 0] = range_reduce(np.add, tilt, wins)
    feats[:, 0] /= wins.lengths
    feats[:, 1] = high
    feats[:, 2] = high - range_reduce(np.minimum, tilt, wins)
    feats *= 1.0 / TILT_SCALE_RAD
    out[which] = feats
    return out, window_offsets


def _rest_gravity(rest: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``inverse_rotate(rest / |rest|, g).T`` of rest quaternions (R, 4), xyzw: shape (3, R).

    The same arithmetic as :func:`knowledge.trajectories.quaternion.inverse_rotate`
    on the normalised rows (``v + w t + u x t`` with ``t = 2 u x v`` and ``u``
    the conjugate's vector part), one component at a time on columns instead
    of on permuted copies of the rows.
    """
    q = rest.T
    sq = q[0] * q[0]
    for c in (1, 2, 3):
        sq += q[c] * q[c]  # as np.add.reduce over a row of four, left to right
    q = q / np.sqrt(sq)
    u = -q[:3]
    w = q[3]
    g0, g1, g2 = (float(v) for v in g)
    t = np.empty_like(u)
    np.subtract(u[1] * g2, u[2] * g1, out=t[0])
    np.subtract(u[2] * g0, u[0] * g2, out=t[1])
    np.subtract(u[0] * g1, u[1] * g0, out=t[2])
    t *= 2.0
    out = w * t
    out[0] += g0
    out[1] += g1
    out[2] += g2
    out[0] += u[1] * t[2] - u[2] * t[1]
    out[1] += u[2] * t[0] - u[0] * t[2]
    out[2] += u[0] * t[1] - u[1] * t[0]
    return out


def _body_gravity(q: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Gravity in the body frame, ``R(q)^T g``, of quaternion columns (4, N): shape (3, N).

    The three quadratic forms of :func:`_gravity_forms`, one matrix product and
    four multiply-adds per row.
    """
    forms = _gravity_forms(tuple(g.tolist()))  # (4, 12): column 4k + i is row i of form k
    a = (forms.T @ q).reshape(3, 4, -1)  # a[k, j] = sum_i F_k[i, j] q_i
    a *= q
    return np.add.reduce(a, axis=1)


def _reference_cosines(q: np.ndarray, g: np.ndarray, g_ref: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``g_b(t) . g_ref[i]`` for the samples t of range i: cosines of the tilt from the reference, shape (N,).

    ``g_b = R(q)^T g`` is gravity in the body frame (:func:`_body_gravity`), so the
    cosine is ``sum_k g_k (R(q) g_ref)_k``: only the rows of ``R(q)`` where ``g``
    is not 0 (one for gravity along an axis), from the quaternion columns ``q``
    (4, N) directly. Equal to ``_dot_columns(_body_gravity(q, g), g_ref, lengths)``
    to rounding for unit quaternions (the upright test has a margin for it), at
    a third of its cost.
    """
    x, y, z, w = q
    h = [np.repeat(g_ref[:, j], lengths) for j in range(3)]
    out = np.zeros(q.shape[1])
    for k in np.flatnonzero(g).tolist():
        # row k of R(q): diagonal 1 - 2 (a^2 + b^2), off-diagonal 2 (ab -+ w c)
        a, b, c = ((y, z, x), (z, x, y), (x, y, z))[k]  # the other two axes, in order, and k's own
        diag = a * a
        diag += b * b
        diag *= -2.0
        diag += 1.0
        nxt = a * c  # R[k, k + 1] / 2: (x y - w z) for k = 0, (y z - w x) for k = 1, (z x - w y) for k = 2
        nxt -= w * b
        prv = b * c  # R[k, k - 1] / 2: (x z + w y) for k = 0, (y x + w z) for k = 1, (z y + w x) for k = 2
        prv += w * a
        row = diag * h[k]
        row += 2.0 * nxt * h[(k + 1) % 3]
        row += 2.0 * prv * h[(k + 2) % 3]
        row *= g[k]
        out += row
    return out


def _dot_columns(v: np.ndarray, per_range: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``v[:, r] @ per_range[i]`` for the samples r of range i: shape (M,).

    ``v`` (3, M) holds the ranges' vectors as columns, end to end; ``per_range``
    is (n, 3).
    """
    out = v[0] * np.repeat(per_range[:, 0], lengths)
    out += v[1] * np.repeat(per_range[:, 1], lengths)
    out += v[2] * np.repeat(per_range[:, 2], lengths)
    return out


def _check_feature_sequences(feature_sequences, objects, where: str) -> tuple[list, list, int]:
    seqs = list(feature_sequences)
    names = list(objects)
    if len(seqs) != len(names):
        raise ConfigurationError(
            f"{where}: expected one object name per feature sequence, got {len(seqs)} sequences "
            f"and {len(names)} names"
        )
    if not seqs:
        raise ConfigurationError(f"{where}: expected at least one feature sequence, got none")
    arrays = []
    d = None
    for i, (s, name) in enumerate(zip(seqs, names, strict=True)):
        a = np.asarray(s, dtype=float)
        if a.ndim != 2 or a.shape[0] == 0 or (d is not None and a.shape[1] != d):
            want = "(W, d)" if d is None else f"(W, {d})"
            raise TrajectoryError(f"{where}: sequence {i} ({name}): expected shape {want} with W >= 1, "
                                  f"got {a.shape}")
        if not np.isfinite(a).all():
            row = int(np.argwhere(~np.isfinite(a).all(axis=1))[0, 0])
            raise TrajectoryError(f"{where}: sequence {i} ({name}): non-finite feature at window {row}")
        d = a.shape[1]
        arrays.append(a)
    return arrays, names, int(d)


class PerObjectAngleScale(Estimator):
    """The paper's normalisation: divide each object's angles by its maximum.

    ``fit`` learns, per object, the largest angle feature over all its
    movements (all windows, all columns); ``transform`` divides an object's
    sequences by it. An object not seen in ``fit`` is divided by the maximum over
    all objects; a maximum of zero is replaced by 1. Meant for
    :func:`axis_angle_features`; the tilt features are on a fixed scale already.

    Attributes
    ----------
    scales_ : dict[str, float]
        Divisor per object name.
    overall_scale_ : float
        Divisor for objects unseen in ``fit``.
    n_features_in_ : int
        Columns ``d`` of the feature sequences.
    """

    def fit(self, feature_sequences: Sequence[np.ndarray], objects: Sequence[str]) -> PerObjectAngleScale:
        """Learn each object's maximum angle.

        Parameters
        ----------
        feature_sequences : sequence of ndarray, shape (W_i, d)
            Angle features (radians) of each movement.
        objects : sequence of str, length n
            The object of each movement.

        Returns
        -------
        self
        """
        arrays, names, d = _check_feature_sequences(feature_sequences, objects, "PerObjectAngleScale.fit")
        maxima: dict[str, float] = {}
        for a, name in zip(arrays, names, strict=True):
            maxima[name] = max(maxima.get(name, 0.0), float(np.abs(a).max()))
        overall = max(maxima.values())
        self.scales_ = {k: (v if v > 0 else 1.0) for k, v in maxima.items()}
        self.overall_scale_ = overall if overall > 0 else 1.0
        self.n_features_in_ = d
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "scales_"):
            raise not_fitted("PerObjectAngleScale is not fitted; call fit() first")

    def scale_for(self, obj: str) -> float:
        """Divisor used for ``obj`` (its learned maximum, or the overall one)."""
        self._check_fitted()
        return self.scales_.get(obj, self.overall_scale_)

    def transform(self, feature_sequences: Sequence[np.ndarray], objects: Sequence[str]) -> list[np.ndarray]:
        """Divide each sequence by its object's maximum angle.

        Parameters
        ----------
        feature_sequences : sequence of ndarray, shape (W_i, d)
        objects : sequence of str, length n

        Returns
        -------
        list of ndarray, shape (W_i, d)
            Relative angles, 1 at the object's largest training angle.
        """
        self._check_fitted()
        arrays, names, d = _check_feature_sequences(
            feature_sequences, objects, "PerObjectAngleScale.transform")
        if d != self.n_features_in_:
            raise TrajectoryError(f"PerObjectAngleScale.transform: expected {self.n_features_in_} "
                                  f"feature columns as in fit, got {d}")
        return [a / self.scale_for(name) for a, name in zip(arrays, names, strict=True)]

    def fit_transform(self, feature_sequences, objects) -> list[np.ndarray]:
        """``fit`` then ``transform`` on the same sequences."""
        seqs = list(feature_sequences)
        names = list(objects)
        return self.fit(seqs, names).transform(seqs, names)

    def to_dict(self) -> dict:
        """Learned scales as plain JSON values."""
        self._check_fitted()
        return {"format": "knowledge.per_object_angle_scale", "version": 1,
                "scales": dict(self.scales_), "overall_scale": self.overall_scale_,
                "n_features_in": self.n_features_in_}

    @classmethod
    def from_dict(cls, d: dict) -> PerObjectAngleScale:
        """Inverse of :meth:`to_dict`; ConfigurationError naming a bad field."""
        if not isinstance(d, dict) or d.get("format") != "knowledge.per_object_angle_scale":
            raise ConfigurationError("format: expected 'knowledge.per_object_angle_scale'")
        scales = d.get("scales")
        if not isinstance(scales, dict) or not all(
                isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in scales.values()):
            raise ConfigurationError("scales: expected a mapping of object name to positive number")
        overall = d.get("overall_scale")
        if not isinstance(overall, (int, float)) or not (math.isfinite(overall) and overall > 0):
            raise ConfigurationError(f"overall_scale: expected a positive number, got {overall!r}")
        n = d.get("n_features_in")
        if not isinstance(n, int) or n < 1:
            raise ConfigurationError(f"n_features_in: expected a positive integer, got {n!r}")
        self = cls()
        self.scales_ = {str(k): float(v) for k, v in scales.items()}
        self.overall_scale_ = float(overall)
        self.n_features_in_ = n
        return self
