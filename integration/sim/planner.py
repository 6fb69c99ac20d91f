"""Move object O: a planner guided by the Working Memory's answer, and a baseline without it.

The memory planner reads one answer (:class:`Answer`: the contract of "The
planner's answer" in ``docs/json.md``) and executes it in a :class:`SimWorld`:

* **lift**: free motion to a pre-grasp pose 0.12 m back along the grasp's
  approach vector, approach along it, grasp, lift, carry at a safe height above
  the target, lower, release, retreat;
* **push**: the fingertips put down behind the object along the direction to the
  target, push it along that line until its centre reaches the target centre,
  back off and rise.

Every Cartesian segment is a straight line time-parameterised by ``ruckig``
(jerk-limited, rest to rest) with the learned acceleration limit (times
:data:`ACCELERATION_MARGIN`) as its acceleration bound; the hand's orientation is
held at the grasp orientation by orientation-constrained IK at every waypoint
(one per 240 Hz step) when rotation is not allowed, and whenever the memory
planner carries (it has no reason to turn what it holds). See ``docs/planner.md``.

**Grasp model**: a fixed constraint between the hand's grasp target link and the
object at their relative pose at grasp time, with an explicit maximal force of
:data:`GRASP_MAX_FORCE_N` (the Franka Hand's continuous grasping force, 70 N);
collisions between robot and object are off while it is held. A friction grasp of
the Panda's two finger pads on a simulated cup slips and rattles in PyBullet and
would measure the grasp, not the handling; what the benchmark measures is the
object's acceleration and tilt under a planned motion, so the grasp is made rigid
up to a realistic force, and a grasp that gives way is reported as ``dropped``.

**Baseline**: no memory; for every object the same fixed profile (:data:`BASELINE_LIMITS`:
1.0 m/s, 5 m/s^2, 50 m/s^3 in Cartesian space, about 40 % of the Panda's Cartesian
acceleration limit of 13 m/s^2), always lift, always the top grasp of PyBullet's
Panda pick-and-place example (fingers down, approach from above), and position-only
IK while carrying (no orientation constraint).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from integration.sim.measurement import Measurement, SimRecord, in_target_area, measure, tilt_deg
from integration.sim.world import (
    GRAVITY,
    PANDA_ARM_JOINTS,
    PANDA_DOF,
    PANDA_EE_LINK,
    PANDA_FINGER_JOINTS,
    PANDA_READY,
    SimWorld,
)
from knowledge.errors import ConfigurationError

logger = logging.getLogger(__name__)

#: The planner commands this fraction of the learned limit (the arm's tracking adds a little).
ACCELERATION_MARGIN = 0.85
#: Jerk bound as acceleration over this time, 1/s (the limit is reached in 0.1 s).
JERK_PER_ACCELERATION = 10.0
#: Speed bound of the memory planner while carrying, m/s.
CARRY_SPEED = 0.5
#: Speed bound of free motions (nothing held), m/s, and their acceleration, m/s^2.
FREE_LIMITS = (0.8, 3.0, 30.0)
#: Speed of the approach and retreat along the approach vector, m/s.
APPROACH_SPEED = 0.15
#: Distance of the pre-grasp pose back along the approach vector, m.
PREGRASP_M = 0.12
#: Clearance of the carried object's base above every surface on the way, m.
CARRY_CLEARANCE_M = 0.08
#: Maximal force of the grasp constraint, N (the Franka Hand's continuous grasping force).
GRASP_MAX_FORCE_N = 70.0
#: Baseline profile: speed m/s, acceleration m/s^2, jerk m/s^3 (one for every object).
BASELINE_LIMITS = (1.0, 5.0, 50.0)
#: Target radius when the memory gives none, m.
DEFAULT_TARGET_RADIUS = 0.05
#: Maximal torques of the Panda's joints, N m (arm) and finger forces, N.
PANDA_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0, 20.0, 20.0)
#: Passes of the IK on the kinematic copy (each from the previous pass's solution).
IK_PASSES = 4
#: Points of the carry at which a grasp's reach is checked before it is taken.
LIFT_CHECK_POINTS = 12
#: A joint moving more than this between two checked points is a switch of IK branch, rad.
LIFT_MAX_JUMP_RAD = 1.0
#: The preferred grasp is kept while every arm joint stays this far from its limits, rad.
LIFT_MIN_MARGIN_RAD = 0.1
#: Time the object is left to settle after release, s.
SETTLE_S = 0.5
#: Height of the fingertips above the support while pushing, as a fraction of the object's height.
PUSH_HEIGHT_FRACTION = 0.2
#: ... within this range, m (low: the push's tipping moment is small).
PUSH_HEIGHT_RANGE_M = (0.008, 0.015)
#: Pitch of the pushing fingers forward from the vertical, degrees (objects taller than
#: :data:`PUSH_FLAT_M`, whose rim the hand body behind the fingers would touch first).
PUSH_PITCH_DEG = 15.0
#: The same for a box: a corner turned toward the hand leads the faces that the pads meet by
#: centimetres, and a hand trailing by less pushes a tall box high on that corner and tips it
#: (a carton from the far corner, 2 of 8 seeds at 15 degrees; none at 25 or 35).
PUSH_PITCH_BOX_DEG = 25.0
#: Objects at most this high are pushed with the fingers vertical, m.
PUSH_FLAT_M = 0.05
#: The slow approach to contact stops this far short of the planned gap, m.
PUSH_TOUCH_M = 0.025
#: Its limits: m/s, m/s^2, m/s^3.
PUSH_CONTACT_LIMITS = (0.05, 0.5, 5.0)
#: Distance the pusher starts behind the object's surface, m.
PUSH_GAP_M = 0.05


class Answer(Protocol):
    """What the planner reads from the memory's answer (``WorkingMemory.query``; ``docs/json.md``).

    Only these attributes are used; a hand-built :class:`PlanAnswer` has them too.
    """

    scene: str
    object: str
    mode: str
    max_acceleration: float
    allow_rotation: bool
    pickup_speed_limit: float | None
    grasp: str | None
    approach_vector: Sequence[float] | None
    targets: Sequence[Mapping[str, Any]]
    revision: int | None


@dataclass(frozen=True)
class PlanAnswer:
    """A hand-built answer with the contract's fields the planner reads (tests, benchmark).

    Attributes
    ----------
    scene, object : str
    mode : {"lift", "push"}
    max_acceleration : float
        The limit to respect, m/s^2.
    allow_rotation : bool
    pickup_speed_limit : float or None
        m/s.
    grasp : str or None
    approach_vector : tuple of 3 floats or None
        Object frame, unit.
    targets : tuple of dict
        ``{area, probability, center [x, y, z]}``, most probable first.
    revision : int or None
    from_area : str or None
        The area the object is in (not a target of its own).
    """

    scene: str
    object: str
    mode: str
    max_acceleration: float
    allow_rotation: bool
    targets: tuple[Mapping[str, Any], ...]
    pickup_speed_limit: float | None = None
    grasp: str | None = None
    approach_vector: tuple[float, float, float] | None = None
    revision: int | None = None
    from_area: str | None = None

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any]) -> PlanAnswer:
        """From an answer's ``to_json_dict()`` (extra keys are ignored)."""
        av = d.get("approach_vector")
        return cls(scene=d["scene"], object=d["object"], mode=d["mode"],
                   max_acceleration=float(d["max_acceleration"]),
                   allow_rotation=bool(d["allow_rotation"]),
                   targets=tuple(dict(t) for t in d.get("targets") or ()),
                   pickup_speed_limit=d.get("pickup_speed_limit"), grasp=d.get("grasp"),
                   approach_vector=None if av is None else tuple(float(v) for v in av),
                   revision=d.get("revision"), from_area=d.get("from_area"))


@dataclass(frozen=True)
class Task:
    """One executable task: what to move where, and how.

    Attributes
    ----------
    object : str
    planner : {"memory", "baseline"}
    mode : {"lift", "push"}
    target_area : str
    target_center : ndarray, shape (3,)
        World frame, m.
    target_radius : float
        m.
    limits : tuple of 3 floats
        Carry profile: speed m/s, acceleration m/s^2, jerk m/s^3.
    limit : float
        The acceleration limit the run is judged against, m/s^2 (the learned one).
    allow_rotation : bool
        Whether the object may be tilted (judged only when False).
    keep_orientation : bool
        Orientation-constrained IK while carrying.
    approach : ndarray, shape (3,)
        Approach direction, object frame, unit.
    grasp : str or None
    pickup_speed : float
        Speed bound of the first segment after the grasp (lift-off), m/s.
    revision : int or None
    """

    object: str
    planner: str
    mode: str
    target_area: str
    target_center: np.ndarray
    target_radius: float
    limits: tuple[float, float, float]
    limit: float
    allow_rotation: bool
    keep_orientation: bool
    approach: np.ndarray
    grasp: str | None
    pickup_speed: float
    revision: int | None


def choose_target(answer: Answer, to_area: str | None = None) -> Mapping[str, Any]:
    """The target of a task: ``to_area`` if given, else the answer's most probable target.

    The area the object is in (the answer's ``from_area``, when it has one) is not
    a target of its own: moving an object to where it stands is no task.

    Raises
    ------
    ConfigurationError
        No target, or ``to_area`` among none of the answer's targets.
    """
    targets = list(answer.targets or ())
    if to_area is not None:
        for t in targets:
            if t["area"] == to_area:
                return t
        known = ", ".join(t["area"] for t in targets) or "none"
        raise ConfigurationError(f"object {answer.object!r} has no target area {to_area!r} "
                                 f"(its targets: {known})")
    here = getattr(answer, "from_area", None)
    elsewhere = [t for t in targets if t["area"] != here]
    if not elsewhere:
        raise ConfigurationError(f"object {answer.object!r} has no target area in scene "
                                 f"{answer.scene!r} other than where it is: nowhere to move it")
    return max(elsewhere, key=lambda t: float(t.get("probability") or 0.0))


def memory_task(answer: Answer, *, to_area: str | None = None,
                radii: Mapping[str, float] | None = None) -> Task:
    """The memory planner's task from an answer.

    Parameters
    ----------
    answer : Answer
    to_area : str, optional
        Target area (default: the most probable target).
    radii : mapping of str to float, optional
        Area radii, m (the Functionality Map's); default :data:`DEFAULT_TARGET_RADIUS`.
    """
    target = choose_target(answer, to_area)
    limit = float(answer.max_acceleration)
    if not math.isfinite(limit) or limit <= 0:
        raise ConfigurationError(f"answer for {answer.object!r}: max_acceleration must be > 0")
    a = ACCELERATION_MARGIN * limit
    approach = np.asarray(answer.approach_vector if answer.approach_vector is not None
                          else (0.0, 0.0, -1.0), float)
    approach = approach / np.linalg.norm(approach)
    pickup = answer.pickup_speed_limit
    pickup_speed = min(CARRY_SPEED, float(pickup)) if pickup else CARRY_SPEED
    return Task(object=answer.object, planner="memory", mode=answer.mode,
                target_area=str(target["area"]), target_center=np.asarray(target["center"], float),
                target_radius=float((radii or {}).get(target["area"], DEFAULT_TARGET_RADIUS)),
                limits=(CARRY_SPEED, a, JERK_PER_ACCELERATION * a), limit=limit,
                allow_rotation=bool(answer.allow_rotation), keep_orientation=True,
                approach=approach, grasp=answer.grasp, pickup_speed=max(0.05, pickup_speed),
                revision=answer.revision)


def baseline_task(answer: Answer, *, to_area: str | None = None,
                  radii: Mapping[str, float] | None = None) -> Task:
    """The baseline's task: the same object and target, none of the memory's handling.

    The answer gives only the target (the same one the memory planner takes) and
    the limit the run is judged against; the baseline itself always lifts with the
    top grasp, :data:`BASELINE_LIMITS` and no orientation constraint.
    """
    target = choose_target(answer, to_area)
    return Task(object=answer.object, planner="baseline", mode="lift",
                target_area=str(target["area"]), target_center=np.asarray(target["center"], float),
                target_radius=float((radii or {}).get(target["area"], DEFAULT_TARGET_RADIUS)),
                limits=BASELINE_LIMITS, limit=float(answer.max_acceleration),
                allow_rotation=bool(answer.allow_rotation), keep_orientation=False,
                approach=np.array([0.0, 0.0, -1.0]), grasp="top",
                pickup_speed=BASELINE_LIMITS[0], revision=answer.revision)


@dataclass(frozen=True)
class RunResult:
    """One executed task and what the simulation measured.

    Attributes
    ----------
    task : Task
    measurement : Measurement
    record : SimRecord
        The object's pose at every step.
    success : bool
        In the target, not dropped, pushed objects kept contact, and, when rotation is
        not allowed, tilt <= ``tilt_tolerance_deg``; peak acceleration <= 1.1 x the limit.
    moved : bool
        False: the object stood in the target area already, and the robot left it there.
    """

    task: Task
    measurement: Measurement
    record: SimRecord
    success: bool
    moved: bool = True

    def to_json_dict(self, scene: str) -> dict[str, Any]:
        """The ``plan`` line: ``scene, object, planner, mode, target_area, ...`` (``docs/json.md``)."""
        m, t = self.measurement, self.task
        return {"scene": scene, "object": t.object, "planner": t.planner, "mode": t.mode,
                "target_area": t.target_area, "max_acceleration_limit": round(t.limit, 4),
                "allow_rotation": t.allow_rotation,
                "peak_acceleration": round(m.peak_acceleration, 4),
                "max_tilt_deg": round(m.max_tilt_deg, 3), "contact_lost": m.contact_lost,
                "dropped": m.dropped,
                "final_position": [round(float(v), 4) for v in m.final_position],
                "in_target": m.in_target, "success": self.success, "revision": t.revision,
                "moved": self.moved}


#: Tolerance of "upright" when rotation is not allowed, degrees.
TILT_TOLERANCE_DEG = 5.0
#: Peak acceleration judged against this multiple of the limit.
ACCELERATION_TOLERANCE = 1.1


def judge(task: Task, m: Measurement) -> bool:
    """Whether a run met its task (see :class:`RunResult`)."""
    ok = m.in_target and not m.dropped
    if task.mode == "push":
        ok = ok and not m.contact_lost
    if not task.allow_rotation:
        ok = ok and m.max_tilt_deg <= TILT_TOLERANCE_DEG
    return ok and m.peak_acceleration <= ACCELERATION_TOLERANCE * task.limit


# --------------------------------------------------------------------------- geometry

def _frame(z: np.ndarray, toward: np.ndarray) -> np.ndarray:
    """Hand orientation (3x3, columns x y z) whose z is ``z`` and whose x leans to ``toward``."""
    z = z / np.linalg.norm(z)
    x = toward - (toward @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _quat(m: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(m).as_quat()


def _profile(length: float, limits: tuple[float, float, float], dt: float) -> np.ndarray:
    """Arc length along a straight segment at every step, rest to rest, by ``ruckig``.

    Parameters
    ----------
    length : float
        m.
    limits : (v, a, j)
        m/s, m/s^2, m/s^3.
    dt : float
        Step, s.

    Returns
    -------
    ndarray, shape (K,)
        Arc length at ``dt, 2 dt, ...`` up to and including the end, m.
    """
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    if length < 1e-6:
        return np.array([length])
    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [float(length)]
    inp.current_velocity, inp.target_velocity = [0.0], [0.0]
    inp.current_acceleration, inp.target_acceleration = [0.0], [0.0]
    v, a, j = limits
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [float(v)], [float(a)], [float(j)]
    traj = Trajectory(1)
    result = otg.calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise RuntimeError(f"ruckig could not plan a segment of {length:.3f} m: {result}")
    n = max(1, int(math.ceil(traj.duration / dt)))
    times = np.minimum(np.arange(1, n + 1) * dt, traj.duration)
    return np.array([traj.at_time(float(t))[0][0] for t in times])


# --------------------------------------------------------------------------- execution

class _Runner:
    """Drives the Panda along Cartesian segments and records the object at every step."""

    def __init__(self, world: SimWorld, name: str, step_hook: Callable[[SimWorld], None] | None):
        self.w = world
        self.pb = world.pb
        self.name = name
        self.obj = world.objects[name]
        self.record = SimRecord()
        self.held = False
        self.pushing = False
        self.constraint: int | None = None
        self.grip_offset: tuple[np.ndarray, np.ndarray] | None = None
        self.fingers = 0.04
        self.hook = step_hook
        info = [self.pb.getJointInfo(world.robot, j, physicsClientId=world.client)
                for j in (*PANDA_ARM_JOINTS, *PANDA_FINGER_JOINTS)]
        self.lower = [float(i[8]) for i in info]
        self.upper = [float(i[9]) for i in info]
        self.ranges = [u - lo for lo, u in zip(self.lower, self.upper)]
        self.surface_bodies = set(world.surfaces.values())
        self.q_prev = world.joint_positions()
        self._sample()

    # ---------------------------------------------------------------- low level
    def ik(self, position: np.ndarray, orientation: np.ndarray | None,
           seed: np.ndarray | None = None) -> np.ndarray:
        """Joint targets (9,) for a grasp-target pose; null-space arrays of 9 entries each.

        Solved on the world's kinematic copy of the Panda, starting from ``seed``
        (default: the last commanded configuration) and repeated (at most
        :data:`IK_PASSES` times) until the pose is within 0.5 mm and 0.1 degree.
        """
        pb, w = self.pb, self.w
        start = self.q_prev if seed is None else np.asarray(seed, float)
        q = start.copy()
        rest = list(start)
        rest[7:] = [self.fingers, self.fingers]
        kw = dict(lowerLimits=self.lower, upperLimits=self.upper, jointRanges=self.ranges,
                  restPoses=rest, maxNumIterations=100, residualThreshold=1e-6,
                  physicsClientId=w.ik_client)
        joints = (*PANDA_ARM_JOINTS, *PANDA_FINGER_JOINTS)
        for _ in range(IK_PASSES):
            for j, v in zip(joints, q):
                pb.resetJointState(w.ik_robot, j, float(v), physicsClientId=w.ik_client)
            if orientation is None:
                sol = pb.calculateInverseKinematics(w.ik_robot, PANDA_EE_LINK, position.tolist(), **kw)
            else:
                sol = pb.calculateInverseKinematics(w.ik_robot, PANDA_EE_LINK, position.tolist(),
                                                    orientation.tolist(), **kw)
            q = np.asarray(sol, float)
            if q.shape != (PANDA_DOF,):
                raise RuntimeError(f"IK returned {q.shape[0]} values, expected {PANDA_DOF}")
            q = np.clip(q, self.lower, self.upper)
            for j, v in zip(joints, q):
                pb.resetJointState(w.ik_robot, j, float(v), physicsClientId=w.ik_client)
            err, ang = self.ik_error(position, orientation)
            if err < 5e-4 and ang < math.radians(0.1):
                break
        q[7:] = self.fingers
        return q

    def ik_error(self, position: np.ndarray, orientation: np.ndarray | None) -> tuple[float, float]:
        """How far the kinematic copy, as last solved, misses a grasp-target pose: (m, rad)."""
        st = self.pb.getLinkState(self.w.ik_robot, PANDA_EE_LINK, computeForwardKinematics=True,
                                  physicsClientId=self.w.ik_client)
        err = float(np.linalg.norm(np.asarray(st[4]) - position))
        ang = 0.0 if orientation is None else float(
            (Rotation.from_quat(st[5]).inv() * Rotation.from_quat(orientation)).magnitude())
        return err, ang

    def command(self, q: np.ndarray) -> None:
        dt = self.w.time_step
        qd = (q - self.q_prev) / dt
        qd[7:] = 0.0
        self.pb.setJointMotorControlArray(
            self.w.robot, [*PANDA_ARM_JOINTS, *PANDA_FINGER_JOINTS], self.pb.POSITION_CONTROL,
            targetPositions=q.tolist(), targetVelocities=qd.tolist(), forces=list(PANDA_FORCES),
            positionGains=[0.6] * 7 + [0.2, 0.2], velocityGains=[1.0] * 9,
            physicsClientId=self.w.client)
        self.q_prev = q

    def _sample(self) -> None:
        w, pb = self.w, self.pb
        pos, orn = w.object_pose(self.name)
        robot = bool(pb.getContactPoints(w.robot, self.obj.body, physicsClientId=w.client))
        support = any(c[2] in self.surface_bodies or c[2] == 0 for c in pb.getContactPoints(
            self.obj.body, physicsClientId=w.client) if c[2] != w.robot)
        slip = 0.0
        if self.held and self.grip_offset is not None:
            ee_p, ee_q = w.ee_pose()
            expect = ee_p + Rotation.from_quat(ee_q).apply(self.grip_offset[0])
            body_pos, _ = pb.getBasePositionAndOrientation(self.obj.body, physicsClientId=w.client)
            slip = float(np.linalg.norm(np.asarray(body_pos) - expect))
        self.record.add(w.t, pos, orn, self.held or self.pushing, robot, support, slip)

    def step(self, q: np.ndarray | None = None) -> None:
        if q is not None:
            self.command(q)
        self.w.step()
        if self.hook is not None:
            self.hook(self.w)
        self._sample()

    def wait(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.w.time_step))):
            self.step(self.q_prev)

    # ---------------------------------------------------------------- motions
    def line(self, start: np.ndarray, end: np.ndarray, limits: tuple[float, float, float],
             orientation: np.ndarray | None, start_orientation: np.ndarray | None = None,
             yaw_change: float = 0.0) -> None:
        """Move the grasp target along a straight line, ``ruckig``-timed, one IK per step.

        ``orientation`` None: position-only IK. ``start_orientation``: slerp from it to
        ``orientation`` along the line (free motions). ``yaw_change`` (rad): the hand turns
        about the vertical through the grasp target, in proportion to the distance covered,
        from ``orientation`` to that turned by ``yaw_change`` (no tilt: the grasp target is
        on the object's axis).
        """
        length = float(np.linalg.norm(end - start))
        s = _profile(length, limits, self.w.time_step)
        direction = (end - start) / length if length > 1e-9 else np.zeros(3)
        slerp = None
        if start_orientation is not None and orientation is not None:
            slerp = Slerp([0.0, 1.0], Rotation.from_quat([start_orientation, orientation]))
        for si in s:
            pos = start + direction * si
            orn = orientation
            frac = min(1.0, si / length) if length > 1e-9 else 1.0
            if slerp is not None:
                orn = slerp([frac])[0].as_quat()
            elif yaw_change and orn is not None:
                orn = (Rotation.from_euler("z", yaw_change * frac) * Rotation.from_quat(orn)).as_quat()
            self.step(self.ik(pos, orn))

    def set_fingers(self, opening: float, seconds: float = 0.3) -> None:
        self.fingers = float(np.clip(opening, 0.0, 0.04))
        q = self.q_prev.copy()
        q[7:] = self.fingers
        for _ in range(int(round(seconds / self.w.time_step))):
            self.step(q)

    def collisions(self, enabled: bool) -> None:
        for link in range(-1, self.pb.getNumJoints(self.w.robot, physicsClientId=self.w.client)):
            self.pb.setCollisionFilterPair(self.w.robot, self.obj.body, link, -1, int(enabled),
                                           physicsClientId=self.w.client)

    def attach(self) -> None:
        """The grasp: a fixed constraint at the current relative pose, maximal force explicit."""
        w, pb = self.w, self.pb
        ee_p, ee_q = w.ee_pose()
        body_p, body_q = pb.getBasePositionAndOrientation(self.obj.body, physicsClientId=w.client)
        inv_p, inv_q = pb.invertTransform(ee_p.tolist(), ee_q.tolist())
        rel_p, rel_q = pb.multiplyTransforms(inv_p, inv_q, body_p, body_q)
        self.constraint = pb.createConstraint(
            w.robot, PANDA_EE_LINK, self.obj.body, -1, pb.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=rel_p, childFramePosition=[0, 0, 0],
            parentFrameOrientation=rel_q, physicsClientId=w.client)
        pb.changeConstraint(self.constraint, maxForce=GRASP_MAX_FORCE_N, physicsClientId=w.client)
        self.grip_offset = (np.asarray(rel_p), np.asarray(rel_q))
        self.held = True

    def release(self) -> None:
        if self.constraint is not None:
            self.pb.removeConstraint(self.constraint, physicsClientId=self.w.client)
            self.constraint = None
        self.held = False


def _approach_world(task: Task, world: SimWorld, obj_pos: np.ndarray, obj_yaw: float) -> np.ndarray:
    """The approach direction in the world: the object-frame vector turned by the object's yaw;
    a horizontal approach is turned about z to come from the robot's side (a cylinder is the
    same from every side; a box from the nearest face)."""
    d = Rotation.from_euler("z", obj_yaw).apply(task.approach)
    if abs(d[2]) > 0.9:
        return np.array([0.0, 0.0, -1.0 if d[2] < 0 else 1.0]) if d[2] < 0 else d
    away = obj_pos - world.base_position
    away[2] = 0.0
    away /= np.linalg.norm(away)
    if world.objects[task.object].shape.kind == "box":
        best = max(range(4), key=lambda k: float(
            Rotation.from_euler("z", obj_yaw + k * math.pi / 2).apply([1.0, 0.0, 0.0]) @ away))
        return Rotation.from_euler("z", obj_yaw + best * math.pi / 2).apply([1.0, 0.0, 0.0])
    return away


def _bearing(point: np.ndarray, base: np.ndarray) -> float:
    """Direction of a point from the robot's base about z, rad."""
    return math.atan2(float(point[1] - base[1]), float(point[0] - base[0]))


def _yaw(q: np.ndarray) -> float:
    return float(Rotation.from_quat(q).as_euler("zyx")[0])


def execute(world: SimWorld, task: Task, *,
            step_hook: Callable[[SimWorld], None] | None = None) -> RunResult:
    """Execute a task in a world and measure it.

    Parameters
    ----------
    world : SimWorld
        Fresh (the robot in its ready pose); the object must be in it.
    task : Task
    step_hook : callable, optional
        Called after every simulation step (e.g. a GUI's sleep).

    Returns
    -------
    RunResult

    Raises
    ------
    ConfigurationError
        A push to a target on another support (it cannot be slid there).
    """
    if task.object not in world.objects:
        raise ConfigurationError(f"object {task.object!r} is not in the simulated world")
    r = _Runner(world, task.object, step_hook)
    obj_pos, obj_q = world.object_pose(task.object)
    _, start_top = world.support_top(obj_pos)
    target_name, target_top = world.support_top(task.target_center + [0, 0, 0.02])
    target = np.array([task.target_center[0], task.target_center[1], target_top])
    if in_target_area(obj_pos, float(tilt_deg(obj_q)[0]), target,
                      task.target_radius, target_top):
        # Already there: a move within the area is no task (a tall vase nudged a few cm on the
        # box's small top was hit by the forearm reaching over it and fell, 5 of 8 seeds).
        logger.info("%s already stands in %s: not moved", task.object, task.target_area)
        r.wait(SETTLE_S)
        m = measure(r.record, mode="none", target_center=target,
                    target_radius=task.target_radius, target_support_top=target_top)
        return RunResult(task, m, r.record, judge(task, m), moved=False)
    if task.mode == "push":
        if abs(target_top - start_top) > 0.01:
            raise ConfigurationError(
                f"cannot push {task.object!r} to {task.target_area}: the target is on another "
                f"support ({target_top:.3f} m, the object stands at {start_top:.3f} m)")
        _push(r, task, obj_pos, target)
    else:
        _lift(r, task, obj_pos, _yaw(obj_q), target)
    r.wait(SETTLE_S)
    m = measure(r.record, mode=task.mode, target_center=target, target_radius=task.target_radius,
                target_support_top=target_top)
    return RunResult(task, m, r.record, judge(task, m))


@dataclass(frozen=True, eq=False)
class _LiftPlan:
    """The grasp-target poses of one way to lift: hand orientation, waypoints (m, world)."""

    hand_q: np.ndarray  # (4,) xyzw
    pre: np.ndarray
    grip: np.ndarray


def _lift_plan(shape, obj_pos: np.ndarray, d: np.ndarray, toward: np.ndarray,
               flip: bool) -> _LiftPlan:
    """Where the hand grasps for approach direction ``d``; ``flip``: turned half about ``d``."""
    if abs(d[2]) > 0.9:  # from above: grasp near the top
        grip = obj_pos + [0.0, 0.0, shape.height - min(0.02, shape.height / 2)]
        hand = _frame(d, -toward if flip else toward)
    else:  # from the side: at half height (at most 0.1 m up), the hand's x axis down (or up)
        grip = obj_pos + [0.0, 0.0, min(shape.height / 2, 0.1)]
        hand = _frame(d, np.array([0.0, 0.0, 1.0 if flip else -1.0]))
    return _LiftPlan(_quat(hand), grip - PREGRASP_M * d, grip)


def _carry_waypoints(w: SimWorld, task: Task, obj_pos: np.ndarray, target: np.ndarray,
                     grip: np.ndarray, held_at: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                     np.ndarray, float]:
    """The carry's grasp-target waypoints: up to the safe height, across, down; and the turn.

    The offset of the hand from the object as grasped (``grip - held_at``) puts it
    down on the target. The hand keeps its bearing to the robot's base while
    carrying (it turns about the vertical by the returned angle, rad, which does
    not tilt the object), so the wrist is not wound up on the way.
    """
    tops = [float(s.center[2]) for s in w.scene.surfaces if float(s.normal[2]) > 0.99]
    safe = max([obj_pos[2], target[2], *tops]) + CARRY_CLEARANCE_M
    lift_to = grip + [0.0, 0.0, safe - held_at[2]]
    offset = grip - held_at
    above = target + offset + [0.0, 0.0, safe - target[2]]
    place = target + offset + [0.0, 0.0, 0.003]
    turn = _bearing(above, w.base_position) - _bearing(lift_to, w.base_position)
    return lift_to, above, place, float((turn + math.pi) % (2 * math.pi) - math.pi)


def _approach_candidates(task: Task, world: SimWorld, obj_pos: np.ndarray,
                         obj_yaw: float) -> list[np.ndarray]:
    """Approach directions a grasp may take, the preferred one (:func:`_approach_world`) first.

    A box is also grasped from its other face turned toward the robot; a cylinder
    from 35 degrees either side of the robot's line to it. From above: only the one.
    """
    first = _approach_world(task, world, obj_pos, obj_yaw)
    if abs(first[2]) > 0.9:
        return [first]
    away = obj_pos - world.base_position
    away[2] = 0.0
    away /= np.linalg.norm(away)
    if world.objects[task.object].shape.kind == "box":
        faces = [Rotation.from_euler("z", obj_yaw + k * math.pi / 2).apply([1.0, 0.0, 0.0])
                 for k in range(4)]
        return [first, *(f for f in faces if float(f @ away) > 0.0 and float(f @ first) < 0.99)]
    return [first, *(Rotation.from_euler("z", s * math.radians(35.0)).apply(away)
                     for s in (1.0, -1.0))]


def _kinematic_margin(r: _Runner, task: Task, plan: _LiftPlan, obj_pos: np.ndarray,
                      target: np.ndarray) -> tuple[bool, float]:
    """Whether the whole lift is reachable along its waypoints, and its least joint-limit margin.

    The IK is chained on the kinematic copy through the pre-grasp, the grasp and
    :data:`LIFT_CHECK_POINTS` points of the carry, as the execution chains it.
    Unreachable: a pose missed by more than 2 mm or 0.5 degree, or a joint
    jumping by more than :data:`LIFT_MAX_JUMP_RAD` between two points (the IK
    switched branches: the arm cannot follow and the object swings).

    Returns
    -------
    (bool, float)
        Reachable; the smallest distance of an arm joint to its limit, rad.
    """
    lift_to, above, place, turn = _carry_waypoints(r.w, task, obj_pos, target, plan.grip, obj_pos)
    keep = task.keep_orientation
    poses: list[tuple[np.ndarray, np.ndarray | None]] = [(plan.pre, plan.hand_q),
                                                         (plan.grip, plan.hand_q)]
    for f in np.linspace(0.0, 1.0, LIFT_CHECK_POINTS):
        orn = (Rotation.from_euler("z", turn * f) * Rotation.from_quat(plan.hand_q)).as_quat()
        poses.append((lift_to + f * (above - lift_to), orn if keep else None))
    poses.append((place, poses[-1][1]))
    lower, upper = np.asarray(r.lower[:7]), np.asarray(r.upper[:7])
    q = r.q_prev
    ok, margin = True, np.inf
    for i, (position, orientation) in enumerate(poses):
        q_new = r.ik(position, orientation, seed=q)
        err, ang = r.ik_error(position, orientation)
        # the way to the pre-grasp is a free motion; from the grasp on the object is held
        jump = float(np.max(np.abs(q_new[:7] - q[:7]))) if i >= 2 else 0.0
        ok = ok and err < 2e-3 and ang < math.radians(0.5) and jump < LIFT_MAX_JUMP_RAD
        margin = min(margin, float(np.min(np.minimum(q_new[:7] - lower, upper - q_new[:7]))))
        q = q_new
    return ok, margin


def _choose_lift(r: _Runner, task: Task, obj_pos: np.ndarray, obj_yaw: float,
                 target: np.ndarray) -> _LiftPlan:
    """The preferred grasp, unless its lift runs into a joint limit and another does not.

    Candidates: every approach of :func:`_approach_candidates`, the hand as
    preferred and turned half about the approach (a parallel gripper holds the
    same either way). The preferred one is kept while it is reachable with
    :data:`LIFT_MIN_MARGIN_RAD` to spare; otherwise the reachable one with the
    largest margin (the preferred one if none is reachable).
    """
    w = r.w
    toward = obj_pos - w.base_position
    toward[2] = 0.0
    plans = [_lift_plan(r.obj.shape, obj_pos, d, toward, flip)
             for d in _approach_candidates(task, w, obj_pos, obj_yaw) for flip in (False, True)]
    best, best_key = plans[0], None
    for i, plan in enumerate(plans):
        ok, margin = _kinematic_margin(r, task, plan, obj_pos, target)
        if i == 0 and ok and margin >= LIFT_MIN_MARGIN_RAD:
            return plan
        key = (ok, margin)
        if best_key is None or key > best_key:
            best, best_key = plan, key
    if best is not plans[0]:
        logger.debug("lift of %s: grasp %d of %d chosen (margin %.2f rad)", task.object,
                     plans.index(best) + 1, len(plans), best_key[1] if best_key else float("nan"))
    return best


def _lift(r: _Runner, task: Task, obj_pos: np.ndarray, obj_yaw: float, target: np.ndarray) -> None:
    w = r.w
    plan = _choose_lift(r, task, obj_pos, obj_yaw, target)
    hand_q = plan.hand_q
    r.collisions(False)
    ee_p, ee_q = w.ee_pose()
    r.line(ee_p, plan.pre, FREE_LIMITS, hand_q, start_orientation=ee_q)
    r.line(plan.pre, plan.grip, (APPROACH_SPEED, 1.0, 10.0), hand_q)
    r.set_fingers(min(0.04, min(r.obj.shape.extent[:2]) / 2), 0.2)
    r.attach()
    # carry from the hand's pose as grasped (not as planned)
    held_at = w.object_pose(task.object)[0]
    grip = w.ee_pose()[0]
    lift_to, above, place, turn = _carry_waypoints(w, task, obj_pos, target, grip, held_at)
    carry_q = hand_q if task.keep_orientation else None
    v, a, j = task.limits
    r.line(grip, lift_to, (min(v, task.pickup_speed), a, j), carry_q)
    r.line(lift_to, above, (v, a, j), carry_q, yaw_change=turn)
    if carry_q is not None:
        carry_q = (Rotation.from_euler("z", turn) * Rotation.from_quat(carry_q)).as_quat()
    start = w.ee_pose()[0] if carry_q is None else above
    r.line(start, place, (min(v, task.pickup_speed), a, j), carry_q)
    r.wait(0.1)
    r.release()
    r.set_fingers(0.04, 0.2)
    ee_p, ee_q = w.ee_pose()
    back = Rotation.from_quat(ee_q).apply([0.0, 0.0, 1.0])  # the hand's approach axis now
    r.line(ee_p, ee_p - PREGRASP_M * back, (APPROACH_SPEED, 1.0, 10.0), ee_q)


def _push(r: _Runner, task: Task, obj_pos: np.ndarray, target: np.ndarray) -> None:
    w = r.w
    shape = r.obj.shape
    u = target - obj_pos
    u[2] = 0.0
    dist = float(np.linalg.norm(u))
    if dist < 1e-3:
        return
    u /= dist
    # The finger spread axis (the hand's y) across the push direction, so the two pads cradle
    # the object (opened to 0.6 of its width across the push: both land on it, as far apart as
    # they can, so a long thin box turns flush against them instead of about one contact); the
    # fingers point down and forward, pitched by PUSH_PITCH_DEG (a box: PUSH_PITCH_BOX_DEG), so
    # that the fingertips lead and the wider hand body behind them stays clear of a tall
    # object's rim or leading corner. The tips push low (below the object's tipping height).
    yaw = _yaw(w.object_pose(task.object)[1])
    half_depth = _half_depth(shape, u, yaw)
    width = _width_across(shape, u, yaw)  # the pads land inside it, as far apart as they can
    pitch = math.radians(0.0 if shape.height <= PUSH_FLAT_M else
                         PUSH_PITCH_BOX_DEG if shape.kind == "box" else PUSH_PITCH_DEG)
    fingers = np.array([0.0, 0.0, -math.cos(pitch)]) + math.sin(pitch) * u
    tip_offset = _tip_offset(w)
    hand = _frame(fingers, u)
    hand_q = _quat(hand)
    tip_height = float(np.clip(PUSH_HEIGHT_FRACTION * shape.height, *PUSH_HEIGHT_RANGE_M))
    tip = obj_pos - u * (half_depth + PUSH_GAP_M) + [0.0, 0.0, tip_height]
    behind = tip - tip_offset * fingers
    high = behind + [0.0, 0.0, 0.12 + shape.height]
    ee_p, ee_q = w.ee_pose()
    r.fingers = float(np.clip(0.3 * width, 0.005, 0.04))
    r.line(ee_p, high, FREE_LIMITS, hand_q, start_orientation=ee_q)
    r.line(high, behind, (APPROACH_SPEED, 1.0, 10.0), hand_q)
    end = behind + u * (dist + PUSH_GAP_M)
    # close the gap slowly, so the pads meet the object at walking pace and do not knock it
    touch = behind + u * (PUSH_GAP_M - PUSH_TOUCH_M)
    r.line(behind, touch, PUSH_CONTACT_LIMITS, hand_q)
    r.pushing = True
    v, a, j = task.limits
    r.line(touch, end, (min(v, task.pickup_speed, 0.3), a, j), hand_q)
    r.pushing = False
    r.line(end, end - u * 0.03, (APPROACH_SPEED, 1.0, 10.0), hand_q)
    r.line(end - u * 0.03, end - u * 0.03 + [0.0, 0.0, 0.1], (APPROACH_SPEED, 1.0, 10.0), hand_q)


def _half_depth(shape, u: np.ndarray, yaw: float) -> float:
    """Half the object's extent along the horizontal direction ``u``, m."""
    if shape.kind == "cylinder":
        return shape.radius
    local = Rotation.from_euler("z", -yaw).apply(u)
    return 0.5 * (abs(local[0]) * shape.extent[0] + abs(local[1]) * shape.extent[1])


def _width_across(shape, u: np.ndarray, yaw: float) -> float:
    """The object's width across the horizontal push direction ``u``: its silhouette seen along ``u``, m.

    A box at ``yaw`` (rad): ``|u_y| x + |u_x| y`` in its own frame (extents ``x``,
    ``y``); a cylinder: its diameter.
    """
    if shape.kind == "cylinder":
        return 2.0 * shape.radius
    local = np.abs(Rotation.from_euler("z", -yaw).apply(u))
    return float(local[1] * shape.extent[0] + local[0] * shape.extent[1])


def _tip_offset(world: SimWorld) -> float:
    """How far the fingertips reach below the grasp target link, m (from the fingers' AABBs)."""
    pb = world.pb
    ee_p, ee_q = world.ee_pose()
    down = Rotation.from_quat(ee_q).apply([0.0, 0.0, 1.0])
    lowest = 0.0
    for link in PANDA_FINGER_JOINTS:
        lo, hi = pb.getAABB(world.robot, link, physicsClientId=world.client)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
        lowest = max(lowest, float(np.max((corners - ee_p) @ down)))
    return lowest if abs(down[2]) > 0.9 else 0.045


def ready_pose() -> tuple[float, ...]:
    """The Panda's start configuration (9 values)."""
    return PANDA_READY


def object_weight(world: SimWorld, name: str) -> float:
    """An object's weight, N."""
    return world.objects[name].mass * GRAVITY
