"""A PyBullet world built from a scene: support surfaces, objects of Atlas shapes, a Franka Panda.

Frames and units: the world frame of the scene (z up against gravity, metres,
seconds, kilograms); quaternions are ``[x, y, z, w]`` as PyBullet and the
trajectories use them. An object's *frame* is that of the Atlas and the memory:
its origin at the centre of the object's base (where it stands on a support), z
along the object's axis. PyBullet's body frame is the shape's centre, half the
height above; :meth:`SimWorld.object_pose` converts.

Known traps handled here: gravity is 0 until set (set from the scene's gravity
times 9.81 m/s^2); body ids are reused after removal (a world never removes bodies,
and each world has its own physics client); ``calculateInverseKinematics``
returns one value per movable joint (9 for the Panda: 7 arm joints and 2
fingers), and its null-space arrays need one entry per movable joint too.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from atlas import Atlas
from atlas.schema import Shape
from knowledge.errors import ConfigurationError
from knowledge.records.scene import Scene, Surface

logger = logging.getLogger(__name__)

#: Standard gravity, m/s^2 (the scene's gravity is a unit direction).
GRAVITY = 9.81
#: Simulation time step, s (PyBullet's default; its contact solver is tuned for it).
TIME_STEP = 1.0 / 240.0
#: Thickness of a surface that has nothing beneath it but the floor is down to z = 0;
#: an unbounded surface (a floor) is a slab this thick, m.
FLOOR_SLAB_M = 0.05
#: Side of the slab that stands for an unbounded surface, m.
UNBOUNDED_SIDE_M = 10.0
#: Joint indices of the Panda in ``franka_panda/panda.urdf``: the 7 arm joints.
PANDA_ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
#: The two finger joints (prismatic, 0..0.04 m each).
PANDA_FINGER_JOINTS = (9, 10)
#: Link whose pose the planner commands (``panda_grasptarget``, between the finger pads).
PANDA_EE_LINK = 11
#: Number of movable joints (the length of every IK array).
PANDA_DOF = 9
#: A comfortable start configuration (Franka's "ready" pose), rad; fingers open, m.
PANDA_READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4, 0.04, 0.04)
#: How far outside the table's edge the robot's base stands, m.
BASE_OUTSIDE_EDGE_M = 0.12
#: Default lateral friction of the objects and surfaces (PyBullet's default is 0.5).
DEFAULT_FRICTION = 0.5


@dataclass(frozen=True)
class ObjectPlacement:
    """One object of the world: where it stands and what it weighs.

    Attributes
    ----------
    name : str
        The scene's object name.
    class_name : str
        Atlas class (gives the shape and the mass range).
    position : ndarray, shape (3,)
        Centre of the object's base, world frame, m (the memory's last end position).
    yaw : float
        Rotation about world z, rad (the object stands upright).
    mass : float or None
        kg; ``None``: the middle of the class's mass range.
    friction : float
        Lateral friction coefficient with everything it touches.
    """

    name: str
    class_name: str
    position: np.ndarray
    yaw: float = 0.0
    mass: float | None = None
    friction: float = DEFAULT_FRICTION

    def __post_init__(self):
        p = np.asarray(self.position, float).reshape(-1)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ConfigurationError(f"object {self.name!r}: position must be 3 finite numbers")
        object.__setattr__(self, "position", p)


@dataclass(frozen=True)
class SimObject:
    """An object in the world.

    Attributes
    ----------
    name, class_name : str
    body : int
        PyBullet body id (in the world's client).
    shape : Shape
        Its Atlas shape.
    mass : float
        kg.
    friction : float
    support : str or None
        Name of the surface it stood on at the start.
    """

    name: str
    class_name: str
    body: int
    shape: Shape
    mass: float
    friction: float
    support: str | None


@dataclass
class SimWorld:
    """A PyBullet world (its own physics client) built from a scene.

    Build one with :func:`build_world`; close it (or use it as a context manager).

    Attributes
    ----------
    pb : module
        The ``pybullet`` module.
    client : int
        Physics client id.
    scene : Scene
    surfaces : dict of str to int
        Surface name to static body id.
    surface_tops : dict of str to float
        Height of each surface's top, m.
    objects : dict of str to SimObject
    robot : int
        Panda body id.
    base_position : ndarray, shape (3,)
    base_yaw : float
        The robot's base pose: position of its base frame, m, and rotation about z, rad.
    ik_client : int
        A second physics client holding only a kinematic copy of the Panda (same base pose):
        the IK is solved there from the last commanded configuration, so it iterates to
        convergence without touching the simulated robot.
    ik_robot : int
        The copy's body id.
    time_step : float
        s.
    t : float
        Simulated time since the world was built, s.
    """

    pb: object
    client: int
    scene: Scene
    surfaces: dict[str, int]
    surface_tops: dict[str, float]
    objects: dict[str, SimObject]
    robot: int
    base_position: np.ndarray
    base_yaw: float
    ik_client: int = -1
    ik_robot: int = -1
    time_step: float = TIME_STEP
    t: float = 0.0
    _closed: bool = field(default=False, repr=False)

    # ----------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if not self._closed:
            with _c_output_silenced():  # a window's threads say goodbye on standard output
                self.pb.disconnect(physicsClientId=self.client)
                if self.ik_client >= 0:
                    self.pb.disconnect(physicsClientId=self.ik_client)
            self._closed = True

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def step(self) -> None:
        """Advance the simulation by one :attr:`time_step`."""
        self.pb.stepSimulation(physicsClientId=self.client)
        self.t += self.time_step

    # ----------------------------------------------------------------- poses
    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Pose of an object's frame (centre of its base), world frame.

        Returns
        -------
        position : ndarray, shape (3,)
            m.
        orientation : ndarray, shape (4,)
            Quaternion ``[x, y, z, w]``.
        """
        obj = self.objects[name]
        pos, orn = self.pb.getBasePositionAndOrientation(obj.body, physicsClientId=self.client)
        rot = np.array(self.pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        return np.asarray(pos) - rot[:, 2] * (obj.shape.height / 2), np.asarray(orn)

    def object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Linear (m/s, of the body's centre) and angular (rad/s) velocity, world frame, shape (3,) each."""
        v, w = self.pb.getBaseVelocity(self.objects[name].body, physicsClientId=self.client)
        return np.asarray(v), np.asarray(w)

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose of the Panda's grasp target link: position (3,) m and quaternion ``[x, y, z, w]``."""
        st = self.pb.getLinkState(self.robot, PANDA_EE_LINK, computeForwardKinematics=True,
                                  physicsClientId=self.client)
        return np.asarray(st[4]), np.asarray(st[5])

    def joint_positions(self) -> np.ndarray:
        """Positions of the 9 movable joints (7 arm, rad; 2 fingers, m), shape (9,)."""
        idx = (*PANDA_ARM_JOINTS, *PANDA_FINGER_JOINTS)
        return np.array([s[0] for s in self.pb.getJointStates(self.robot, idx,
                                                              physicsClientId=self.client)])

    def support_top(self, position: Sequence[float]) -> tuple[str | None, float]:
        """The highest surface top at or below a point (within 3 cm above it).

        Parameters
        ----------
        position : sequence of 3 floats
            World frame, m.

        Returns
        -------
        name : str or None
            Surface name (``None``: only the floor, at height 0).
        height : float
            Its top's height, m.
        """
        return _support_under(self.scene.surfaces, np.asarray(position, float), 0.03)


# --------------------------------------------------------------------------- building

@contextlib.contextmanager
def _c_output_silenced() -> Iterator[None]:
    """File descriptors 1 and 2 on ``/dev/null`` inside the block (PyBullet's C code prints there)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)


def gui_available() -> str | None:
    """Why PyBullet's window cannot open here, or ``None`` when it can (as far as can be seen).

    On Linux the window needs an X display: ``DISPLAY`` set and, for a local
    display (``:N``), its socket ``/tmp/.X11-unix/XN``. Without one PyBullet's
    C code ends the process with exit status 1 and no message, so this is
    checked before connecting.
    """
    if not sys.platform.startswith("linux"):
        return None
    display = os.environ.get("DISPLAY", "")
    if not display:
        return "DISPLAY is not set (no screen)"
    host, _, number = display.partition(":")
    number = number.split(".")[0]
    if host in ("", "unix") and number.isdigit() and not os.path.exists(f"/tmp/.X11-unix/X{number}"):
        return f"no X server on display {display} (/tmp/.X11-unix/X{number} is missing)"
    return None


def require_gui() -> None:
    """Raise ``ConfigurationError`` (one line: why, and what to do) where no window can open."""
    why = gui_available()
    if why is not None:
        raise ConfigurationError(f"--gui: PyBullet's window cannot open: {why}; run without "
                                 "--gui (DIRECT mode), or under a virtual screen (xvfb-run)")


def connect(gui: bool = False) -> tuple[object, int]:
    """``import pybullet`` and connect a physics client, its banner kept off the terminal.

    PyBullet's C code prints its build time when it is loaded, and its window
    (``gui``) its OpenGL driver when it opens and its threads when it closes;
    that would be stray lines beside a command's one-line output or error, so
    file descriptors 1 and 2 point at ``/dev/null`` while it loads and
    connects, until the window has drawn (:meth:`SimWorld.close` disconnects
    the same way).

    Returns
    -------
    pybullet : module
    client : int

    Raises
    ------
    ConfigurationError
        ``gui`` where no window can open (:func:`gui_available`), or a window
        that did not open.
    """
    if gui:
        require_gui()
    with _c_output_silenced():
        import pybullet

        client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        if gui and client >= 0:  # an OpenGL image waits for the window's thread, which prints
            pybullet.getCameraImage(8, 8, renderer=pybullet.ER_BULLET_HARDWARE_OPENGL,
                                    physicsClientId=client)
    if client < 0:
        raise ConfigurationError("PyBullet could not connect a physics client"
                              + (" with a window (GUI mode)" if gui else ""))
    return pybullet, client


def _frame_view(pb, client: int, objects_xyz: np.ndarray, base_xyz: np.ndarray) -> None:
    """The window's camera on the robot and the objects, seen over the robot's shoulder.

    Parameters
    ----------
    objects_xyz : ndarray, shape (N, 3)
        The objects' positions, world frame, metres.
    base_xyz : ndarray, shape (3,)
        The robot's base, world frame, metres.

    The side panels (synthetic camera previews) are hidden: a person watches the scene.
    """
    pts = np.vstack([objects_xyz.reshape(-1, 3), np.asarray(base_xyz, float).reshape(1, 3)])
    target = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    spread = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    ahead = target[:2] - np.asarray(base_xyz, float)[:2]  # from the robot toward the objects
    # PyBullet's camera at yaw 0 looks along +y; look along ``ahead`` turned 40 degrees
    yaw = math.degrees(math.atan2(-ahead[0], ahead[1])) + 40.0 if np.linalg.norm(ahead) > 1e-6 \
        else 50.0
    pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=client)
    pb.resetDebugVisualizerCamera(cameraDistance=max(1.6, 1.6 * spread), cameraYaw=yaw,
                                  cameraPitch=-30.0, cameraTargetPosition=target.tolist(),
                                  physicsClientId=client)


def _horizontal(surface: Surface) -> bool:
    return float(surface.normal[2]) > 0.99


def _support_under(surfaces: Sequence[Surface], point: np.ndarray,
                   above_m: float) -> tuple[str | None, float]:
    best: tuple[str | None, float] = (None, 0.0)
    for s in surfaces:
        if not _horizontal(s):
            continue
        top = float(s.center[2])
        if top <= point[2] + above_m and top > best[1] and bool(
                s.contains_projection(point[None, :])[0]):
            best = (s.name, top)
    return best


def _slab(surfaces: Sequence[Surface], s: Surface) -> tuple[np.ndarray, np.ndarray]:
    """Half extents and centre of the static box standing for surface ``s``.

    The box reaches from the surface's top down to the next surface beneath its
    centre (a box on a table), else to the floor; an unbounded surface is a slab.
    """
    top = float(s.center[2])
    size = np.where(np.isfinite(s.size), s.size, UNBOUNDED_SIDE_M)
    below = _support_under([o for o in surfaces if o is not s], s.center - [0, 0, 1e-6], 0.0)
    bottom = below[1] if below[0] is not None else 0.0
    if not np.isfinite(s.size).all() or top - bottom < 1e-3:
        bottom = top - FLOOR_SLAB_M
    half = np.array([size[0] / 2, size[1] / 2, (top - bottom) / 2])
    return half, np.array([s.center[0], s.center[1], (top + bottom) / 2])


def default_base_pose(scene: Scene, reach_points: np.ndarray) -> tuple[np.ndarray, float]:
    """Where the Panda stands: outside the edge of the largest surface nearest to the work.

    For each of the four edges of the largest horizontal bounded surface (the
    table), the base goes :data:`BASE_OUTSIDE_EDGE_M` outside the edge, across
    from the centroid of ``reach_points`` (clamped to the edge), at the table's
    height, facing the table; the edge whose farthest point is nearest wins.

    Parameters
    ----------
    scene : Scene
    reach_points : ndarray, shape (N, 3)
        Points the robot must reach (objects, target areas), world frame, m.

    Returns
    -------
    position : ndarray, shape (3,)
        Base frame origin, m.
    yaw : float
        Rotation of the base about z, rad (its x axis points into the table).

    Raises
    ------
    ConfigurationError
        The scene has no bounded horizontal surface.
    """
    tables = [s for s in scene.surfaces if _horizontal(s) and np.isfinite(s.size).all()]
    if not tables:
        raise ConfigurationError(f"scene {scene.name!r} has no bounded horizontal surface to "
                                 "put the robot beside")
    table = max(tables, key=lambda s: float(np.prod(s.size)))
    u, v = table.in_plane_axes()
    pts = np.asarray(reach_points, float).reshape(-1, 3)
    centroid = pts.mean(axis=0) if len(pts) else table.center
    d = centroid - table.center
    best: tuple[float, np.ndarray, float] | None = None
    for axis, other, half, half_other in ((u, v, table.size[0] / 2, table.size[1] / 2),
                                          (v, u, table.size[1] / 2, table.size[0] / 2)):
        for sign in (1.0, -1.0):
            along = float(np.clip(d @ other, -half_other, half_other))
            base = table.center + sign * axis * (half + BASE_OUTSIDE_EDGE_M) + other * along
            base[2] = table.center[2]
            reach = float(np.max(np.linalg.norm(pts - base, axis=1))) if len(pts) else 0.0
            inward = -sign * axis
            yaw = math.atan2(float(inward[1]), float(inward[0]))
            if best is None or reach < best[0] - 1e-9:
                best = (reach, base, yaw)
    return best[1], best[2]


def _object_shape(atlas: Atlas, class_name: str) -> Shape:
    cls = atlas[class_name]
    if cls.shape is None:
        raise ConfigurationError(f"Atlas class {class_name!r} has no shape; add "
                                 "shape: {kind: box, size: [x, y, z]} or {kind: cylinder, "
                                 "radius: r, height: h} to build it in the simulation")
    return cls.shape


def build_world(scene: Scene, placements: Sequence[ObjectPlacement], atlas: Atlas, *,
                reach_points: np.ndarray | None = None,
                base_pose: tuple[Sequence[float], float] | None = None,
                gui: bool = False, surface_friction: float = DEFAULT_FRICTION) -> SimWorld:
    """Build a PyBullet world of a scene.

    Parameters
    ----------
    scene : Scene
        Its horizontal surfaces become static boxes (tops at their heights, their
        sizes); tilted surfaces are left out (logged).
    placements : sequence of ObjectPlacement
        Objects, each standing upright at its position.
    atlas : Atlas
        Shapes and mass ranges of the classes.
    reach_points : ndarray, shape (N, 3), optional
        Points the robot must reach (default: the objects' positions), for
        :func:`default_base_pose`.
    base_pose : (position (3,), yaw), optional
        The robot's base pose (world frame, m; yaw about z, rad, the base's x axis
        is where it faces) instead of the default at the table's edge; ``plan`` passes
        the scene's ``robot_base`` (the scene file's ``robot:``).
    gui : bool
        Open PyBullet's window (for a person watching); DIRECT otherwise.
    surface_friction : float

    Returns
    -------
    SimWorld

    Raises
    ------
    ConfigurationError
        A class without a shape, no table to stand the robot at.
    """
    import pybullet_data

    pb, client = connect(gui)
    try:
        pb.resetSimulation(physicsClientId=client)
        pb.setTimeStep(TIME_STEP, physicsClientId=client)
        g = scene.gravity * GRAVITY
        pb.setGravity(float(g[0]), float(g[1]), float(g[2]), physicsClientId=client)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=client)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)

        surfaces: dict[str, int] = {}
        tops: dict[str, float] = {}
        for s in scene.surfaces:
            if not _horizontal(s):
                logger.info("surface %s is not horizontal: left out of the simulation", s.name)
                continue
            half, center = _slab(scene.surfaces, s)
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=client)
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half.tolist(),
                                       rgbaColor=[0.75, 0.6, 0.45, 1], physicsClientId=client)
            body = pb.createMultiBody(0.0, col, vis, center.tolist(), physicsClientId=client)
            pb.changeDynamics(body, -1, lateralFriction=surface_friction, physicsClientId=client)
            surfaces[s.name] = body
            tops[s.name] = float(s.center[2])
        floor_col = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
        pb.createMultiBody(0.0, floor_col, -1, [0, 0, 0], physicsClientId=client)

        objects: dict[str, SimObject] = {}
        for pl in placements:
            shape = _object_shape(atlas, pl.class_name)
            lo, hi = atlas[pl.class_name].mass_kg
            mass = float(pl.mass) if pl.mass is not None else (lo + hi) / 2
            if shape.kind == "box":
                half = [e / 2 for e in shape.extent]
                col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
                vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.2, 0.5, 0.9, 1],
                                           physicsClientId=client)
            else:
                col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=shape.radius,
                                              height=shape.height, physicsClientId=client)
                vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=shape.radius, length=shape.height,
                                           rgbaColor=[0.9, 0.4, 0.2, 1], physicsClientId=client)
            orn = pb.getQuaternionFromEuler([0.0, 0.0, float(pl.yaw)])
            center = pl.position + [0.0, 0.0, shape.height / 2 + 1e-4]
            body = pb.createMultiBody(mass, col, vis, center.tolist(), orn, physicsClientId=client)
            pb.changeDynamics(body, -1, lateralFriction=pl.friction, spinningFriction=0.001,
                              rollingFriction=0.0, physicsClientId=client)
            support, _ = _support_under(scene.surfaces, pl.position, 0.03)
            objects[pl.name] = SimObject(pl.name, pl.class_name, body, shape, mass, pl.friction, support)

        if base_pose is None:
            pts = np.array([pl.position for pl in placements]) if reach_points is None \
                else np.asarray(reach_points, float)
            base, yaw = default_base_pose(scene, pts)
        else:
            base, yaw = np.asarray(base_pose[0], float), float(base_pose[1])
        robot = pb.loadURDF("franka_panda/panda.urdf", base.tolist(),
                            pb.getQuaternionFromEuler([0.0, 0.0, yaw]), useFixedBase=True,
                            physicsClientId=client)
        if base[2] > 0.01:  # a pedestal from the floor to the base
            half = [0.1, 0.1, float(base[2]) / 2]
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.3, 0.3, 0.3, 1],
                                       physicsClientId=client)
            pb.createMultiBody(0.0, col, vis, [float(base[0]), float(base[1]), float(base[2]) / 2],
                               physicsClientId=client)
        for j, q in zip((*PANDA_ARM_JOINTS, *PANDA_FINGER_JOINTS), PANDA_READY):
            pb.resetJointState(robot, j, q, physicsClientId=client)
        if gui:
            _frame_view(pb, client, np.array([pl.position for pl in placements], float), base)
        ik_client = pb.connect(pb.DIRECT)
        world = SimWorld(pb, client, scene, surfaces, tops, objects, robot, base, yaw,
                         ik_client=ik_client)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=ik_client)
        world.ik_robot = pb.loadURDF("franka_panda/panda.urdf", base.tolist(),
                                     pb.getQuaternionFromEuler([0.0, 0.0, yaw]), useFixedBase=True,
                                     physicsClientId=ik_client)
    except BaseException:
        pb.disconnect(physicsClientId=client)
        raise
    # let the objects settle on their supports
    for _ in range(int(0.25 / TIME_STEP)):
        world.step()
    world.t = 0.0
    return world


@dataclass(frozen=True)
class TrialPerturbation:
    """How one seeded trial differs from the nominal world.

    Attributes
    ----------
    offset : ndarray, shape (3,)
        Start position offset, m (horizontal, within +-:data:`START_JITTER_M`).
    yaw : float
        Rotation of the object about z, rad (uniform in +-pi).
    mass : float
        kg, uniform in the Atlas class's mass range.
    friction : float
        Lateral friction, uniform in :data:`FRICTION_RANGE`.
    """

    offset: np.ndarray
    yaw: float
    mass: float
    friction: float


#: Half width of the square a trial's start position is drawn from, m.
START_JITTER_M = 0.02
#: Range of a trial's friction coefficient.
FRICTION_RANGE = (0.4, 0.8)


def draw_trial(seed: int, atlas: Atlas, class_name: str) -> TrialPerturbation:
    """The perturbation of trial ``seed`` for an object of ``class_name`` (deterministic).

    Parameters
    ----------
    seed : int
    atlas : Atlas
    class_name : str

    Returns
    -------
    TrialPerturbation
    """
    rng = np.random.default_rng([int(seed), 11, 2])
    lo, hi = atlas[class_name].mass_kg
    offset = np.array([*rng.uniform(-START_JITTER_M, START_JITTER_M, 2), 0.0])
    return TrialPerturbation(offset=offset, yaw=float(rng.uniform(-math.pi, math.pi)),
                             mass=float(rng.uniform(lo, hi)),
                             friction=float(rng.uniform(*FRICTION_RANGE)))


def placements_for(scene: Scene, positions: Mapping[str, Sequence[float]], *,
                   masses: Mapping[str, float] | None = None,
                   frictions: Mapping[str, float] | None = None,
                   yaws: Mapping[str, float] | None = None) -> list[ObjectPlacement]:
    """Placements of a scene's objects at given positions (e.g. where the memory last saw them).

    Parameters
    ----------
    scene : Scene
        Gives each object's class; an object without a class is an error.
    positions : mapping of str to 3 floats
        Object name to the centre of its base, world frame, m; only these objects are built.
    masses, frictions, yaws : mapping, optional
        Per object: kg, friction coefficient, rad about z.

    Raises
    ------
    ConfigurationError
        An object the scene does not know or without a class.
    """
    out = []
    for name, pos in positions.items():
        spec = scene.objects.get(name)
        if spec is None or spec.class_name is None:
            raise ConfigurationError(f"object {name!r} has no Atlas class in scene {scene.name!r}")
        out.append(ObjectPlacement(name, spec.class_name, np.asarray(pos, float),
                                   yaw=float((yaws or {}).get(name, 0.0)),
                                   mass=(masses or {}).get(name),
                                   friction=float((frictions or {}).get(name, DEFAULT_FRICTION))))
    return out
