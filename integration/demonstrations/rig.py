"""Real tracking rigs and kitchens: where the hand markers sit, two hands, dropouts, duplicates.

:class:`RigProperties` describes how a real recording departs from the
continuous log's defaults (hand marker at the grasp, one hand per object, clean
hand tracking); :func:`~integration.demonstrations.continuous.continuous_log`
takes one as ``rig=``. The default ``RigProperties()`` changes nothing
(``continuous_log(rig=RigProperties())`` gives the arrays of ``rig=None``);
:data:`KITCHEN_RIG` is a real kitchen with a marker rig.

Magnitudes of :data:`KITCHEN_RIG`, and why
-------------------------------------------
* Hand marker 0.12-0.30 m from the object's marker while held, fixed in the
  object's frame: a marker cluster on the back of the hand or a wrist band is
  5-10 cm from the fingers' contact, and an object's marker sits on its top
  (a 25 cm bottle held at its middle: ~15 cm) or on a tool's far end (a whisk
  or a pan handle: 20-30 cm). Real OptiTrack takes showed a whisk at 16-17 cm.
* The offset is not perfectly rigid: the wrist flexes and the fingers regrip.
  A wrist band 3-5 cm behind the wrist joint and +-20 degrees of wrist
  flexion move the marker by ~1-2 cm in the object's frame; a cluster on the
  back of the hand moves < 0.5 cm. Drawn per grip: 0.5-2 cm peak, 0.3-1.5 Hz.
* Hand-overs (10 % of lifted actions): the other hand takes the object in
  mid-air; both hold it for 20-80 % of a 0.3-1 s slow-down (the object slows to
  5-20 % of its speed). One action: the object never rests.
* Relays (10 % of actions): the object is put down and the other hand picks it
  up after 0.5-2 s of rest. Two actions.
* Steadying (15 % of lifted actions): the other hand joins and holds the moving
  object too for 20-50 % of the transport (a pan, a full bottle).
* Tool rests (15 % of lifted actions): the tool rests in or on another object
  (a whisk in a bowl, a spoon in a cup) for 0.8-3 s while the hand keeps
  holding it: the motion stops, the hand stays at its grip.
* Passing by (every ~20 s of a free hand's idle time): the free hand moves to
  3-10 cm of a resting object's marker, lingers up to 0.6 s and goes back.
* Bracing (every ~30 s of idle time): the free hand holds a resting object
  still for 1-4 s (steadying a bowl), at a hold-like offset, jiggling it by
  0.5-2 mm. No action.
* Hand dropouts: a hand marker cluster is lost about once every 10 s (twice
  as often while it holds something: the object and the other hand hide it)
  for 0.05-0.5 s.
* Duplicate rows: NatNet-to-ROS/CSV bridges that subscribe twice, or repeat a
  frame's rigid-body list, write the same body twice at one time stamp; 5 % of
  a duplicating body's rows, half of them with an identical pose, half with a
  pose 0.1-0.5 mm / 0.05 degrees off (a re-solved frame). Only CSV logs can
  hold them (a :class:`~knowledge.trajectories.trajectory.Trajectory` has
  strictly increasing times): :func:`write_csv_with_duplicates`.

Everything is drawn from the log's seed (streams ``[seed, 3, 7, ...]``, apart
from the ones the default log uses).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, fields, replace
from os import PathLike

import numpy as np

from integration.demonstrations.signals import smooth_noise
from knowledge.errors import ConfigurationError
from knowledge.trajectories.recording import Recording

logger = logging.getLogger(__name__)

__all__ = ["CASES_RIG", "KITCHEN_RIG", "RigProperties", "duplicate_rows", "hand_dropouts", "marker_offset",
           "write_csv_with_duplicates"]

_RANGES = ("idle_s", "hand_marker_distance_m", "grip_flex_m", "handover_s", "relay_rest_s", "tool_rest_s",
           "pass_by_distance_m", "pass_by_linger_s", "brace_s", "brace_jiggle_m", "dropout_s")


@dataclass(frozen=True)
class RigProperties:
    """How a recording's rig and person depart from the continuous log's defaults.

    Fractions are per action (of the lifted ones where said), rates per second
    of a hand's time, ranges ``(low, high)`` drawn uniformly.

    Attributes
    ----------
    idle_s : (float, float)
        How long a free hand waits before it reaches for the next object, s
        (the default log's 0.3-3 s; longer waits leave room for visits).
    hand_marker_distance_m : (float, float) or None
        Distance of the hand marker from the object's marker while held, m;
        the offset is fixed in the object's frame (up to ``grip_flex_m``).
        ``None``: the object model's own hand target (~4 cm outside the grasp).
    grip_flex_m : (float, float)
        Peak wander of the hand marker in the object's frame while held, m.
    handover_fraction : float
        Lifted actions handed to the other hand in mid-air (one action).
    handover_s : (float, float)
        Length of the hand-over slow-down, s.
    relay_fraction : float
        Actions after which the other hand picks the object up again after a
        short rest (two actions).
    relay_rest_s : (float, float)
        The rest between the two, s.
    steady_fraction : float
        Lifted actions in which the other hand holds the object too for a while.
    tool_rest_fraction : float
        Lifted actions paused while held (the tool rests in or on something).
    tool_rest_s : (float, float)
        Length of the pause, s.
    pass_by_rate_hz : float
        Visits of a free hand close to a resting object, per second of idle time.
    pass_by_distance_m : (float, float)
        Closest distance of a passing hand's marker to the object's marker, m.
    pass_by_linger_s : (float, float)
        How long a passing hand stays there, s.
    brace_rate_hz : float
        A free hand holding a resting object still, per second of idle time.
    brace_s : (float, float)
        How long, s.
    brace_jiggle_m : (float, float)
        Peak displacement of the braced object, m.
    dropout_rate_hz : float
        Hand tracking losses per second (twice that while the hand holds something).
    dropout_s : (float, float)
        Length of a loss, s.
    duplicate_fraction : float
        Share of a duplicating body's CSV rows written twice at the same time
        stamp (:func:`write_csv_with_duplicates`).

    Raises
    ------
    ConfigurationError
        For a negative value, a fraction above 1, a range with ``low > high``,
        or fractions of lifted actions adding up to more than 1.
    """

    idle_s: tuple[float, float] = (0.3, 3.0)
    hand_marker_distance_m: tuple[float, float] | None = None
    grip_flex_m: tuple[float, float] = (0.0, 0.0)
    handover_fraction: float = 0.0
    handover_s: tuple[float, float] = (0.3, 1.0)
    relay_fraction: float = 0.0
    relay_rest_s: tuple[float, float] = (0.5, 2.0)
    steady_fraction: float = 0.0
    tool_rest_fraction: float = 0.0
    tool_rest_s: tuple[float, float] = (0.8, 3.0)
    pass_by_rate_hz: float = 0.0
    pass_by_distance_m: tuple[float, float] = (0.03, 0.10)
    pass_by_linger_s: tuple[float, float] = (0.0, 0.6)
    brace_rate_hz: float = 0.0
    brace_s: tuple[float, float] = (1.0, 4.0)
    brace_jiggle_m: tuple[float, float] = (0.0005, 0.002)
    dropout_rate_hz: float = 0.0
    dropout_s: tuple[float, float] = (0.05, 0.5)
    duplicate_fraction: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name == "hand_marker_distance_m":
                continue
            values = tuple(value) if f.name in _RANGES else (value,)
            if f.name in _RANGES and (len(values) != 2 or values[0] > values[1]):
                raise ConfigurationError(
                    f"rig {f.name}: expected a range (low, high) with low <= high, got {value!r}")
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                    raise ConfigurationError(
                        f"rig {f.name}: expected finite numbers >= 0, got {value!r}")
            if f.name.endswith("_fraction") and value > 1:
                raise ConfigurationError(f"rig {f.name}: expected a fraction 0..1, got {value!r}")
        lifted = self.handover_fraction + self.steady_fraction + self.tool_rest_fraction
        if lifted > 1:
            raise ConfigurationError(
                "rig: handover_fraction + steady_fraction + tool_rest_fraction must be at most 1, "
                f"got {lifted!r}")


#: A real kitchen recorded with a marker rig (see the module docstring for the magnitudes).
KITCHEN_RIG = RigProperties(
    hand_marker_distance_m=(0.12, 0.30),
    grip_flex_m=(0.005, 0.02),
    handover_fraction=0.10,
    relay_fraction=0.10,
    steady_fraction=0.15,
    tool_rest_fraction=0.15,
    pass_by_rate_hz=0.05,
    brace_rate_hz=0.03,
    dropout_rate_hz=0.1,
    duplicate_fraction=0.05,
)


#: :data:`KITCHEN_RIG` with every case several times per minute (for tests and
#: benchmarks: enough hand-overs, relays, tool rests, visits and dropouts per log).
CASES_RIG = replace(KITCHEN_RIG, idle_s=(0.3, 6.0), handover_fraction=0.3, relay_fraction=0.3,
                    steady_fraction=0.25, tool_rest_fraction=0.25, pass_by_rate_hz=0.15,
                    brace_rate_hz=0.1, dropout_rate_hz=0.3)


def marker_offset(rng: np.random.Generator, tracked_point: np.ndarray, grip_point: np.ndarray,
                  distance_m: tuple[float, float], turn_rad: float = 0.0) -> np.ndarray:
    """Where a hand's marker sits in the object's frame while it holds the object.

    The marker lies ``distance`` (drawn from ``distance_m``) from the object's
    tracked point, in the direction of the grip turned by ``turn_rad`` about the
    object's up axis and perturbed by up to ~30 degrees.

    Parameters
    ----------
    rng : numpy.random.Generator
    tracked_point : ndarray, shape (3,)
        The object's marker, object frame, m.
    grip_point : ndarray, shape (3,)
        Where the hand holds it (the model's hand target), object frame, m.
    distance_m : (float, float)
        Range of the marker's distance from the tracked point, m.
    turn_rad : float
        Turn of the grip direction about the object's z axis (pi: the other
        side, for a second hand), rad.

    Returns
    -------
    ndarray, shape (3,)
        The hand marker's position, object frame, m.
    """
    d = np.asarray(grip_point, float) - np.asarray(tracked_point, float)
    d[2] = 0.5 * d[2]  # a hand's marker is on its back, beside the grip rather than below it
    if np.linalg.norm(d[:2]) < 1e-6:
        d[:2] = (0.0, -1.0)
    c, s = np.cos(turn_rad), np.sin(turn_rad)
    d[:2] = (c * d[0] - s * d[1], s * d[0] + c * d[1])
    d = d / np.linalg.norm(d) + rng.normal(0.0, 0.3, 3)
    return np.asarray(tracked_point, float) + rng.uniform(*distance_m) * d / np.linalg.norm(d)


def grip_flex(rng: np.random.Generator, t: np.ndarray, peak_m: tuple[float, float]) -> np.ndarray:
    """Slow wander of a hand marker in the object's frame over one grip.

    Parameters
    ----------
    rng : numpy.random.Generator
    t : ndarray, shape (T,)
        Times of the grip's samples, s.
    peak_m : (float, float)
        Range of the peak wander, m.

    Returns
    -------
    ndarray, shape (T, 3)
        Offsets to add to the marker's object-frame position, m (zero at the
        grip's first sample, so that the hand arrives where the reach aimed).
    """
    if peak_m[1] <= 0 or t.size == 0:
        return np.zeros((t.size, 3))
    w = rng.uniform(*peak_m) * smooth_noise(rng, t, 3, (0.3, 1.5))
    return 0.5 * (w - w[0])


def hand_dropouts(rng: np.random.Generator, t: np.ndarray, holding: np.ndarray,
                  rate_hz: float, length_s: tuple[float, float]) -> np.ndarray:
    """Frames a hand's marker cluster is lost in (occlusion by the object, the other hand).

    Parameters
    ----------
    rng : numpy.random.Generator
    t : ndarray, shape (T,)
        Frame times, s, increasing.
    holding : ndarray of bool, shape (T,)
        Whether the hand holds something (losses twice as frequent).
    rate_hz : float
        Losses per second while not holding.
    length_s : (float, float)
        Range of a loss's length, s.

    Returns
    -------
    ndarray of bool, shape (T,)
        ``True`` where the frame is lost; losses are at least 0.1 s apart, so
        none is longer than ``length_s[1]``.
    """
    n = t.shape[0]
    lost = np.zeros(n, dtype=bool)
    if rate_hz <= 0 or n < 2:
        return lost
    dt = float(np.median(np.diff(t)))
    p = rate_hz * dt * np.where(holding, 2.0, 1.0)
    end = -np.inf
    for i in np.flatnonzero(rng.random(n) < p).tolist():
        length = rng.uniform(*length_s)
        if t[i] < end + 0.1:  # losses do not merge: frames come through between them
            continue
        end = t[i] + length
        lost[i:int(np.searchsorted(t, end, side="left"))] = True
    return lost


def duplicate_rows(rng: np.random.Generator, n_rows: int, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """Which rows of a body a bridge writes twice, and whether the copy is identical.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_rows : int
    fraction : float
        Share of the rows repeated.

    Returns
    -------
    rows : ndarray of int, shape (K,)
        Sorted row indices.
    identical : ndarray of bool, shape (K,)
        ``False`` where the copy's pose is slightly off.
    """
    rows = np.flatnonzero(rng.random(n_rows) < fraction)
    return rows, rng.random(rows.size) < 0.5


def write_csv_with_duplicates(path: str | PathLike[str], recording: Recording, *, seed: int,
                              fraction: float = KITCHEN_RIG.duplicate_fraction,
                              bodies: tuple[str, ...] | None = None) -> int:
    """Write a recording as a CSV log in which some bodies' rows come twice.

    The log is written by :func:`integration.readers.csv_log.write_csv_log`
    and each chosen row is repeated right after itself with the same time
    stamp, either identical or with its position moved by 0.1-0.5 mm and its
    quaternion by ~0.05 degrees (written in full precision).

    Parameters
    ----------
    path : str or path-like
        File to create or overwrite.
    recording : Recording
    seed : int
        Seeds which rows are repeated (stream ``[seed, 3, 7, 9]``).
    fraction : float
        Share of each duplicating body's rows repeated.
    bodies : tuple of str, optional
        The duplicating bodies; all by default.

    Returns
    -------
    int
        Rows added.
    """
    from integration.readers.csv_log import write_csv_log

    write_csv_log(path, recording)
    with open(path, encoding="utf-8") as f:
        lines = f.read().splitlines()
    header, rows = lines[0], lines[1:]
    names = np.array([r.split(",", 2)[1] for r in rows])
    rng = np.random.default_rng([seed, 3, 7, 9])
    extra: dict[int, str] = {}
    for name in recording.bodies if bodies is None else bodies:
        where = np.flatnonzero(names == name)
        picked, identical = duplicate_rows(rng, where.size, fraction)
        for k, same in zip(where[picked].tolist(), identical.tolist(), strict=True):
            if same:
                extra[k] = rows[k]
                continue
            cells = rows[k].split(",")
            pos = np.array(cells[2:5], float) + rng.normal(0.0, 0.0002, 3).clip(-0.0005, 0.0005)
            q = np.array(cells[5:9], float) + rng.normal(0.0, 0.0004, 4)
            q /= np.linalg.norm(q)
            cells[2:9] = [repr(float(v)) for v in (*pos, *q)]
            extra[k] = ",".join(cells)
    out = [header]
    for k, row in enumerate(rows):
        out.append(row)
        if k in extra:
            out.append(extra[k])
    with open(path, "w", newline="\n", encoding="utf-8") as f:
        f.write("\n".join(out) + "\n")
    logger.info("%s: %d duplicate rows added", path, len(extra))
    return len(extra)
