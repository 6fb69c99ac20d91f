"""What a simulated run measured: the object's pose at every step and what follows from it.

Nothing here is assumed from the plan: the peak acceleration is that of the
object's simulated trajectory, filtered as the extraction filters a person's
demonstration (:func:`knowledge.features.preprocessing.preprocess` and
:func:`knowledge.features.acceleration.max_acceleration` with the ``default``
preset, over the samples in which the robot holds or pushes the object), the tilt
is the angle of the object's axis from the vertical, contact is PyBullet's
contact points.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from knowledge.features.acceleration import max_acceleration
from knowledge.features.preprocessing import moving_average, preprocess
from knowledge.pipeline.presets import get_preset
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory

#: A pushed object that touches neither the robot for longer than this is "contact lost", s.
CONTACT_GAP_S = 0.1
#: The object is "dropped" when, while held, it moves this far from where the hand holds it, m.
DROP_SLIP_M = 0.02
#: ... or when it ends more than this below the top of the support it should stand on, m.
DROP_BELOW_M = 0.02
#: ... or when it ends lying (tilt above this, degrees).
DROP_TILT_DEG = 45.0
#: Rate at which :meth:`SimRecord.trace` writes the trajectory (every k-th step of 240 Hz: 60 Hz).
TRACE_EVERY = 4


@dataclass
class SimRecord:
    """Per-step samples of one object during a run (filled by the planner's loop).

    Attributes
    ----------
    t : list of float
        Simulated time, s.
    position : list of ndarray (3,)
        Object frame origin (centre of the base), world frame, m.
    orientation : list of ndarray (4,)
        Quaternion ``[x, y, z, w]``.
    held : list of bool
        The robot holds it (grasp constraint on) or is pushing it.
    robot_contact : list of bool
        Any contact point between the robot and the object.
    support_contact : list of bool
        Any contact point between the object and a support surface (or the floor).
    slip : list of float
        While held by a grasp: distance of the object from where the grasp holds it, m (else 0).
    """

    t: list[float] = field(default_factory=list)
    position: list[np.ndarray] = field(default_factory=list)
    orientation: list[np.ndarray] = field(default_factory=list)
    held: list[bool] = field(default_factory=list)
    robot_contact: list[bool] = field(default_factory=list)
    support_contact: list[bool] = field(default_factory=list)
    slip: list[float] = field(default_factory=list)

    def add(self, t: float, position: np.ndarray, orientation: np.ndarray, held: bool,
            robot_contact: bool, support_contact: bool, slip: float = 0.0) -> None:
        """Append one step's sample."""
        self.t.append(float(t))
        self.position.append(np.asarray(position, float))
        self.orientation.append(np.asarray(orientation, float))
        self.held.append(bool(held))
        self.robot_contact.append(bool(robot_contact))
        self.support_contact.append(bool(support_contact))
        self.slip.append(float(slip))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``t`` (T,), ``position`` (T, 3), ``orientation`` (T, 4), ``held`` (T,) as arrays."""
        return (np.asarray(self.t), np.asarray(self.position), np.asarray(self.orientation),
                np.asarray(self.held, bool))

    def trajectory(self, name: str = "object") -> Trajectory:
        """The whole run as a :class:`Trajectory` (every step)."""
        t, p, q, _ = self.arrays()
        return Trajectory(t, p, q, name=name)

    def trace(self, name: str, grasp: str | None = None, every: int = TRACE_EVERY) -> Recording:
        """The run as an observation log of one body (``grasped`` = held), every ``every``-th step.

        Parameters
        ----------
        name : str
            Body name in the log (the object's).
        grasp : str, optional
            Grasp type written while held.
        every : int
            Decimation of the 240 Hz steps (4: 60 Hz).

        Returns
        -------
        Recording
            For :func:`integration.readers.csv_log.write_csv_log`.
        """
        t, p, q, held = self.arrays()
        idx = np.arange(0, len(t), every)
        traj = Trajectory(t[idx], p[idx], q[idx], name=name)
        types = None
        if grasp:
            types = np.where(held[idx], grasp, "").astype(object)
        return Recording(source=f"simulation:{name}", bodies={
            name: TrackedBody(name, traj, grasped=held[idx].copy(), grasp_type=types)})


def tilt_deg(orientation: np.ndarray) -> np.ndarray:
    """Angle between each object's z axis and world up, degrees.

    Parameters
    ----------
    orientation : ndarray, shape (T, 4)
        Quaternions ``[x, y, z, w]``.

    Returns
    -------
    ndarray, shape (T,)
    """
    q = np.asarray(orientation, float).reshape(-1, 4)
    x, y = q[:, 0], q[:, 1]
    zz = 1.0 - 2.0 * (x * x + y * y)  # world z component of the body z axis
    return np.degrees(np.arccos(np.clip(zz, -1.0, 1.0)))


def filtered_peak_acceleration(trajectory: Trajectory, preset: str = "default") -> float:
    """Peak acceleration of a trajectory as the extraction measures a demonstration's, m/s^2.

    The extraction's own steps (``knowledge.pipeline.extraction.extract_features``):
    the preset's preprocessing, then :func:`max_acceleration` over the positions
    smoothed by the preset's acceleration smoothing window.

    Parameters
    ----------
    trajectory : Trajectory, shape (T,)
    preset : str

    Returns
    -------
    float
        0 for a trajectory too short to differentiate.
    """
    p = get_preset(preset)
    traj = preprocess(trajectory, p.preprocessing)
    if len(traj) < 3:
        return 0.0
    w = int(round(p.acceleration.smoothing_s / traj.sample_period)) if p.acceleration.smoothing_s else 0
    smoothed = moving_average(traj.position, w) if w > 1 else traj.position
    return float(max_acceleration(traj, p.acceleration, smoothed))


@dataclass(frozen=True)
class Measurement:
    """What one run measured.

    Attributes
    ----------
    peak_acceleration : float
        Filtered peak acceleration of the object while held or pushed, m/s^2.
    max_tilt_deg : float
        Largest angle of the object's axis from the vertical while held or pushed
        (and until it settled), degrees.
    contact_lost : bool
        Push: the pusher and the object were apart longer than :data:`CONTACT_GAP_S`
        between first contact and the end of the push, or it left its support; lift: False.
    dropped : bool
        The object slipped in the grasp, fell below its support's top or ended lying.
    final_position : ndarray, shape (3,)
        Where its base's centre ended, world frame, m.
    in_target : bool
        The final position lies within ``target_radius`` of the target centre (horizontally)
        and on the target's support (within 3 cm in height).
    duration : float
        Time the robot held or pushed it, s.
    """

    peak_acceleration: float
    max_tilt_deg: float
    contact_lost: bool
    dropped: bool
    final_position: np.ndarray
    in_target: bool
    duration: float


def measure(record: SimRecord, *, mode: str, target_center: np.ndarray, target_radius: float,
            target_support_top: float, preset: str = "default") -> Measurement:
    """Measure a run from its per-step record.

    Parameters
    ----------
    record : SimRecord
    mode : {"lift", "push", "none"}
        What the robot did (push: contact is judged; none: it did not move the object).
    target_center : ndarray, shape (3,)
        World frame, m.
    target_radius : float
        Radius of the target area, m.
    target_support_top : float
        Height of the support the target lies on, m.
    preset : str
        Preset whose filters measure the acceleration.

    Returns
    -------
    Measurement
    """
    t, p, q, held = record.arrays()
    idx = np.flatnonzero(held)
    final = p[-1].copy()
    if len(idx) == 0:
        peak, tilt, duration = 0.0, float(tilt_deg(q).max()), 0.0
    else:
        a, b = int(idx[0]), int(idx[-1]) + 1
        peak = filtered_peak_acceleration(Trajectory(t[a:b], p[a:b], q[a:b], name="object"), preset)
        tilt = float(tilt_deg(q[a:]).max())
        duration = float(t[b - 1] - t[a])
    contact_lost = False
    if mode == "push" and len(idx):
        touch = np.asarray(record.robot_contact, bool)
        on = np.asarray(record.support_contact, bool)
        first = np.flatnonzero(touch & held)
        if len(first) == 0:
            contact_lost = True
        else:
            a, b = int(first[0]), int(idx[-1]) + 1
            dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
            contact_lost = (_longest_run(~touch[a:b]) * dt > CONTACT_GAP_S
                            or _longest_run(~on[a:b]) * dt > CONTACT_GAP_S)
    slip = float(np.max(record.slip)) if record.slip else 0.0
    final_tilt = float(tilt_deg(q[-1:])[0])
    lowest = min(float(p[0, 2]), float(target_support_top))
    dropped = slip > DROP_SLIP_M or final_tilt > DROP_TILT_DEG or final[2] < lowest - DROP_BELOW_M
    in_target = in_target_area(final, final_tilt, target_center, target_radius, target_support_top)
    return Measurement(peak, tilt, bool(contact_lost), bool(dropped), final, bool(in_target),
                       duration)


def in_target_area(position: np.ndarray, tilt: float, target_center: np.ndarray,
                   target_radius: float, target_support_top: float) -> bool:
    """Whether an object standing at ``position`` is in the target area.

    Parameters
    ----------
    position : ndarray, shape (3,)
        Its base's centre, world frame, m.
    tilt : float
        Its axis from the vertical, degrees (beyond :data:`DROP_TILT_DEG` it lies: not in).
    target_center : ndarray, shape (3,)
        World frame, m.
    target_radius : float
        m; the horizontal distance to the centre may be at most this.
    target_support_top : float
        m; the object's base within 3 cm of it.
    """
    horizontal = float(np.hypot(*(np.asarray(position, float)[:2]
                                  - np.asarray(target_center, float)[:2])))
    return bool(horizontal <= target_radius and abs(float(position[2]) - target_support_top) <= 0.03
                and tilt <= DROP_TILT_DEG)


def _longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of True in a boolean array."""
    best = run = 0
    for v in np.asarray(mask, bool):
        run = run + 1 if v else 0
        best = max(best, run)
    return best


def write_trace(path: str | Path, record: SimRecord, name: str, grasp: str | None = None) -> None:
    """Write a run's trace as a CSV observation log (``grasped`` = 1 while held or pushed)."""
    from integration.readers.csv_log import write_csv_log

    write_csv_log(path, record.trace(name, grasp))
