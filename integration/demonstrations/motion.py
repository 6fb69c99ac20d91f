"""Human handling of one object from grasp to release: the true pose of the object.

An action is synthesised in the world frame from an :class:`ActionPlan`
(where the object stands before and where it is to stand after, how it is
moved). Time runs from the grasp (``t = 0``) to the release (``t = duration``):

1. *adjust* (0.25-0.8 s): the closing hand slides and rocks the still-supported
   object by a few mm / about 1 degree;
2. *transport*: one movement phase ``s`` in ``[0, 1]`` driven by an asymmetric
   bell-shaped velocity profile (minimum-jerk-like, optional hesitation where
   the hand nearly stops for 0.2-1 s, stick-slip for pushes); the geometric
   path (lift, line / curve / push / 3-D wandering, set-down) and the
   orientation (yaw turns, unintended wobble, deliberate tilts) are functions of ``s``;
3. *settle* (0.25-0.8 s): the released object is slid and turned into place.

Physiological tremor is added in time (not phase) while the object is held.
Lifted objects turn about the grasp point (the hand), pushed ones about their base.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from integration.demonstrations.bodies import ObjectModel
from integration.demonstrations.rotations import yaw_rotation
from integration.demonstrations.signals import (
    eased_ramp,
    plateau,
    smooth_noise,
    smoothstep,
    tremor,
)
from knowledge.errors import ConfigurationError

#: Movement kinds; ``"hold"`` is a grasp with the object kept in place (no action).
MOVEMENTS = ("line", "pushed", "curve", "arbitrary", "hold")

#: Nominal grasp-to-release durations, s, for a 0.6 m move by an average hand,
#: by (movement, rotation). Averaged over Table I they give ~7.5 s, the paper's 7.45 s.
NOMINAL_DURATION = {
    ("line", False): 5.0, ("line", True): 7.0,
    ("pushed", False): 6.6,
    ("curve", False): 6.1, ("curve", True): 8.0,
    ("arbitrary", False): 9.0, ("arbitrary", True): 11.0,
    ("hold", False): 2.5,
}

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class ActionPlan:
    """What the person is going to do.

    Attributes
    ----------
    movement : str
        One of :data:`MOVEMENTS`.
    rotation : bool
        Whether the object is deliberately tilted (pouring, inspecting).
    start_base : ndarray, shape (3,)
        Object frame origin at rest before the grasp, world, m.
    start_yaw : float
        Heading of the upright object before the grasp, rad.
    end_base : ndarray, shape (3,)
        Object frame origin at rest after the release, world, m.
    duration : float
        Grasp to release, s.
    """

    movement: str
    rotation: bool
    start_base: np.ndarray
    start_yaw: float
    end_base: np.ndarray
    duration: float

    def __post_init__(self):
        if self.movement not in MOVEMENTS:
            raise ConfigurationError(f"movement must be one of {MOVEMENTS}, got {self.movement!r}")
        if self.movement in ("pushed", "hold") and self.rotation:
            raise ConfigurationError(f"a {self.movement} action cannot tilt the object")
        if not self.duration > 1.0:
            raise ConfigurationError(f"action duration must exceed 1 s, got {self.duration!r}")


@dataclass(frozen=True)
class ActionMotion:
    """The true object pose during one action.

    Attributes
    ----------
    base : ndarray, shape (T, 3)
        Object frame origin, world, m.
    orientation : ndarray, shape (T, 4)
        Object frame rotation, xyzw.
    adjust : float
        Length of the post-grasp adjustment, s.
    settle : float
        Length of the pre-release settling, s.
    end_base : ndarray, shape (3,)
        Rest position after the release (equals ``plan.end_base``), m.
    end_yaw : float
        Heading after the release, rad.
    peak_tilt : float
        Largest tilt of the object's up axis from the vertical, rad.
    """

    base: np.ndarray
    orientation: np.ndarray
    adjust: float
    settle: float
    end_base: np.ndarray
    end_yaw: float
    peak_tilt: float


def nominal_duration(rng: np.random.Generator, movement: str, rotation: bool, distance: float,
                     duration_factor: float) -> float:
    """Draw a grasp-to-release duration, s.

    Parameters
    ----------
    rng : numpy.random.Generator
    movement : str
    rotation : bool
    distance : float
        Horizontal distance between the rest positions, m.
    duration_factor : float
        The object's :attr:`HandlingStyle.duration_factor`.

    Returns
    -------
    float
        Log-normal around the nominal value (sigma 0.25), longer for longer
        moves (power 0.3 of distance / 0.6 m), truncated to the paper's 4.3-17.7 s
        (1.5-5 s for held-in-place episodes).
    """
    d = NOMINAL_DURATION[(movement, rotation)] * duration_factor
    if movement not in ("arbitrary", "hold"):
        d *= (max(distance, 0.1) / 0.6) ** 0.3
    lo, hi = (1.5, 5.0) if movement == "hold" else (4.3, 17.7)
    for _ in range(20):  # truncated log-normal (no pile-up at the limits)
        x = d * float(np.exp(rng.normal(0.0, 0.25)))
        if lo <= x <= hi:
            return x
    return float(np.clip(d, lo, hi))


def _phase(rng: np.random.Generator, tau: np.ndarray, exponent: tuple[float, float],
           motion_time: float, hesitate: bool, stick_slip: float) -> np.ndarray:
    """Movement phase ``s(tau)`` from an asymmetric bell velocity profile (see module doc)."""
    grid = np.linspace(0.0, 1.0, 1001)
    a = rng.uniform(*exponent)
    b = max(0.9, a + rng.uniform(-0.3, 0.6))  # deceleration usually longer (placing)
    v = grid**a * (1.0 - grid) ** b
    if hesitate:
        width = rng.uniform(0.2, 1.0) / motion_time
        centre = rng.uniform(0.3, 0.7)
        depth = rng.uniform(0.85, 0.97)
        v = v * (1.0 - depth * plateau(grid, centre - width / 2, centre + width / 2, 0.3 * width))
    # slow movements are made of overlapping submovements: the speed fluctuates
    v = v * np.clip(1.0 + rng.uniform(0.05, 0.2) * smooth_noise(rng, grid, 1, (2.0, 6.0))[:, 0], 0.2, None)
    if stick_slip > 0:
        v = v * np.clip(1.0 + stick_slip * smooth_noise(rng, grid, 1, (3.0, 8.0))[:, 0], 0.15, None)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
    return np.interp(tau, grid, cum / cum[-1])


def _signed(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.choice([-1.0, 1.0]) * rng.uniform(lo, hi))


def _tilt_episodes(rng: np.random.Generator, s: np.ndarray, lo: float, hi: float,
                   peak_range: tuple[float, float]) -> np.ndarray:
    """Deliberate tilts (pouring / inspecting) inside ``s`` in ``[lo, hi]``; (T, 2) rotation vectors."""
    n_ep = 1 if rng.random() < 0.7 else 2
    slot = (hi - lo) / n_ep
    out = np.zeros((s.shape[0], 2))
    for i in range(n_ep):
        width = slot * rng.uniform(0.55, 0.95)
        on = lo + i * slot + rng.uniform(0.0, slot - width)
        ramp_up = width * rng.uniform(0.2, 0.45)
        ramp_down = width * rng.uniform(0.2, 0.45)
        peak = rng.uniform(*peak_range) * _DEG * (1.0 if i == 0 else rng.uniform(0.6, 1.0))
        prof = smoothstep((s - on) / ramp_up) - smoothstep((s - (on + width - ramp_down)) / ramp_down)
        wiggle = 1.0 + rng.uniform(0.0, 0.1) * smooth_noise(rng, s, 1, (3.0, 8.0))[:, 0]
        theta = peak * prof * wiggle
        phi = rng.uniform(0.0, 2 * np.pi) + rng.uniform(0.0, 0.3) * smooth_noise(rng, s, 1, (0.5, 2.0))[:, 0]
        out += theta[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    return out


def synthesize_action(rng: np.random.Generator, plan: ActionPlan, body: ObjectModel,
                      t: np.ndarray) -> ActionMotion:
    """The true object pose at times ``t`` of one action.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws every human variation of this action.
    plan : ActionPlan
    body : ObjectModel
    t : ndarray, shape (T,)
        Sample times from the grasp, s, within ``[0, plan.duration]``.

    Returns
    -------
    ActionMotion
        Continuous with the rest poses: upright at ``start_base``/``start_yaw``
        at ``t = 0``, upright at ``end_base``/``end_yaw`` at ``t = duration``.
    """
    style = body.style
    mv = plan.movement
    D = float(plan.duration)
    t = np.clip(np.asarray(t, dtype=float), 0.0, D)
    n = t.shape[0]
    push, hold, arbitrary = mv == "pushed", mv == "hold", mv == "arbitrary"
    # draws whose count depends on the number of samples come from their own stream,
    # so that the same plan sampled on another time grid is the same motion
    sample_rng = np.random.default_rng(rng.integers(0, 2**63))

    a1 = min(rng.uniform(0.25, 0.8), 0.2 * D)
    a2 = min(rng.uniform(0.25, 0.8), 0.2 * D)
    motion_time = D - a1 - a2
    tau = np.clip((t - a1) / motion_time, 0.0, 1.0)
    s = _phase(rng, tau, style.profile_exponent, motion_time,
               hesitate=(not hold and rng.random() < 0.3),
               stick_slip=rng.uniform(0.15, 0.4) if push else 0.0)
    s_adj = smoothstep(t / a1)
    s_set = smoothstep((t - (D - a2)) / a2)
    bump_adj = np.sin(np.pi * np.clip(t / a1, 0.0, 1.0))
    bump_set = np.sin(np.pi * np.clip((t - (D - a2)) / a2, 0.0, 1.0))

    # ---- heading (rotation about the vertical) ---------------------------------------------
    psi_a = float(plan.start_yaw)
    d_adj = _signed(rng, 0.0, 4.0) * _DEG
    d_set = _signed(rng, 0.0, 4.0) * _DEG
    if hold:
        turn, excursion = _signed(rng, 0.0, 5.0) * _DEG, 0.0
    elif push:
        turn, excursion = _signed(rng, 5.0, 45.0) * _DEG, _signed(rng, 0.0, 5.0) * _DEG
    elif mv == "curve":
        turn = _signed(rng, 15.0, 60.0) if rng.random() < 0.65 else _signed(rng, 0.0, 10.0)
        turn, excursion = turn * _DEG, _signed(rng, 0.0, 30.0) * _DEG
    elif mv == "line":
        turn = _signed(rng, 10.0, 40.0) if rng.random() < 0.4 else _signed(rng, 0.0, 8.0)
        turn, excursion = turn * _DEG, _signed(rng, 0.0, 10.0) * _DEG
    else:  # arbitrary
        turn, excursion = _signed(rng, 0.0, 60.0) * _DEG, rng.uniform(10.0, 60.0) * _DEG
    psi_b = psi_a + d_adj + turn + d_set

    # ---- pivot path ------------------------------------------------------------------------
    pivot_off = np.zeros(3) if push else body.grasp_point
    p_a = plan.start_base + yaw_rotation(psi_a).apply(pivot_off)
    p_b = plan.end_base + yaw_rotation(psi_b).apply(pivot_off)
    slide = 0.0015 if hold else 0.006
    d1 = np.zeros(3)
    d2 = np.zeros(3)
    d1[:2] = rng.normal(0.0, slide / 2, 2).clip(-slide, slide)
    d2[:2] = rng.normal(0.0, slide / 2, 2).clip(-slide, slide)
    a_pt, b_pt = p_a + d1, p_b - d2
    dxy = b_pt[:2] - a_pt[:2]
    dist = float(np.linalg.norm(dxy))
    if dist > 1e-6:
        u = dxy / dist
    else:
        ang = rng.uniform(0.0, 2 * np.pi)
        u = np.array([np.cos(ang), np.sin(ang)])
    normal = np.array([-u[1], u[0]])

    if push:
        h = s
        z = a_pt[2] + (b_pt[2] - a_pt[2]) * s
        lift_env = np.sin(np.pi * s)
        r1 = r2 = 0.0
    else:
        r1, r2 = rng.uniform(0.12, 0.28), rng.uniform(0.12, 0.28)
        rise = smoothstep(s / r1)
        fall = smoothstep((s - (1.0 - r2)) / r2)
        lift = rng.uniform(0.002, 0.012) if hold else rng.uniform(*style.lift_height)
        z_top = max(a_pt[2], b_pt[2]) + lift
        z = a_pt[2] + (z_top - a_pt[2]) * rise + (b_pt[2] - z_top) * fall
        lift_env = rise - fall
        ha, hb = rng.uniform(0.3, 0.7) * r1, rng.uniform(0.3, 0.7) * r2
        h = eased_ramp((s - ha) / (1.0 - ha - hb), rng.uniform(0.15, 0.35))
    arch = np.sin(np.pi * h)

    if hold:
        lateral = np.zeros(n)
    else:
        lat_amp = rng.uniform(0.005, 0.025) if push else rng.uniform(0.01, 0.04)
        lateral = lat_amp * smooth_noise(rng, h, 1, (0.3, 1.2))[:, 0] * arch
    if mv == "curve":
        bow = _signed(rng, *style.bow)
        lateral = lateral + bow * arch + rng.uniform(-0.3, 0.3) * bow * np.sin(2 * np.pi * h)
    elif push:
        lateral = lateral + rng.uniform(-0.04, 0.04) * arch

    pos = np.empty((n, 3))
    pos[:, :2] = a_pt[:2] + dxy * h[:, None] + normal * lateral[:, None]
    pos[:, 2] = z
    if not push and not hold:
        pos[:, 2] += rng.uniform(0.003, 0.015) * smooth_noise(rng, s, 1, (0.3, 1.5))[:, 0] * lift_env
    if arbitrary:
        env = smoothstep(s / 0.2) * smoothstep((1.0 - s) / 0.2)
        amp = np.array([rng.uniform(0.10, 0.30), rng.uniform(0.10, 0.30)])
        pos[:, :2] += env[:, None] * amp * smooth_noise(rng, s, 2, (1.0, 3.0))
        up = 0.5 + 0.5 * smooth_noise(rng, s, 1, (1.0, 3.0))[:, 0]
        pos[:, 2] += env * rng.uniform(0.08, 0.25) * up
    if hold:
        jiggle = rng.uniform(0.001, 0.004)
        pos += jiggle * smooth_noise(rng, t, 3, (1.0, 4.0)) * plateau(t, a1 * 0.5, D - a2 * 0.5, 0.3)[:, None]
    pos += d1 * (s_adj - 1.0)[:, None] + d2 * s_set[:, None]

    # tremor while held, ramped in/out over 0.15 s
    held_env = smoothstep(t / 0.15) * smoothstep((D - t) / 0.15)
    trem_amp = rng.uniform(*style.tremor)
    trem = tremor(rng, t, trem_amp, 3) * held_env[:, None]
    if push:
        trem[:, :2] *= 0.5
        trem[:, 2] = np.clip(sample_rng.normal(0.0, rng.uniform(0.05e-3, 0.15e-3), n), -0.45e-3, 0.45e-3)
    pos += trem

    # ---- heading over time ------------------------------------------------------------------
    if arbitrary:
        env = smoothstep(s / 0.2) * smoothstep((1.0 - s) / 0.2)
        wander = excursion * smooth_noise(rng, s, 1, (0.5, 2.0))[:, 0] * env
    else:
        wander = excursion * arch
    yaw_noise = 0.0
    if push:  # friction makes the yaw progress jerkily
        yaw_noise = abs(turn) * 0.1 * smooth_noise(rng, s, 1, (2.0, 6.0))[:, 0] * np.sin(np.pi * s)
    psi = psi_a + d_adj * s_adj + turn * h + wander + yaw_noise + d_set * s_set

    # ---- tilt relative to gravity (world-horizontal rotation vector) -------------------------
    tilt = np.zeros((n, 2))
    if push:
        wob_amp = rng.uniform(0.05, 0.25) * _DEG
    elif hold:
        wob_amp = rng.uniform(0.3, 2.0) * _DEG
    else:
        wob_amp = rng.uniform(*style.wobble_deg) * _DEG
    wob = smooth_noise(rng, s, 2, (0.5, 2.5)) * lift_env[:, None]
    wob_norm = float(np.linalg.norm(wob, axis=1).max()) if n else 0.0
    tilt += wob * (wob_amp / max(wob_norm, 1e-12))
    if not push:
        rock = rng.uniform(0.3, 1.5) * _DEG
        rock_dir = smooth_noise(rng, t, 2, (1.0, 3.0))
        tilt += rock * rock_dir * (bump_adj + bump_set)[:, None] / np.sqrt(2.0)
    if plan.rotation:
        lo, hi = 0.9 * r1, 1.0 - 1.1 * r2
        if arbitrary:
            v = smooth_noise(rng, s, 2, (0.6, 2.0)) * plateau(s, lo, hi, 0.1)[:, None]
            v_norm = float(np.linalg.norm(v, axis=1).max()) if n else 0.0
            tilt += v * (rng.uniform(*style.peak_tilt_deg) * _DEG / max(v_norm, 1e-12))
        else:
            tilt += _tilt_episodes(rng, s, lo, hi, style.peak_tilt_deg)

    w = np.zeros((n, 3))
    w[:, :2] = tilt
    rot_trem = tremor(rng, t, trem_amp / 0.15, 3) * held_env[:, None]
    if push:
        rot_trem *= 0.3
    rotation = Rotation.from_rotvec(rot_trem) * (Rotation.from_rotvec(w) * yaw_rotation(psi))
    base = pos - rotation.apply(pivot_off)
    q = rotation.as_quat()
    peak = float(np.linalg.norm(tilt, axis=1).max()) if n else 0.0
    return ActionMotion(base, q, a1, a2, np.asarray(plan.end_base, float).copy(), psi_b, peak)
