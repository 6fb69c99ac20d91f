"""What the module is told about a scene: surfaces, gravity, objects, hands, the robot's base.

Plain data; the YAML scene file (see ``interfaces.md``) is parsed in
``integration.scene_file``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from knowledge.errors import ConfigurationError


@dataclass(frozen=True)
class Surface:
    """A bounded planar support surface (a table top, a shelf).

    Attributes
    ----------
    name : str
    center : ndarray, shape (3,)
        Centre of the surface, metres, world frame.
    normal : ndarray, shape (3,)
        Unit normal pointing away from the support (up for a table).
    size : ndarray, shape (2,)
        Extent along the surface's two in-plane axes, metres; ``inf`` for unbounded.
    """

    name: str
    center: np.ndarray
    normal: np.ndarray
    size: np.ndarray = field(default_factory=lambda: np.array([np.inf, np.inf]))

    def __post_init__(self):
        c = np.asarray(self.center, float).reshape(-1)
        n = np.asarray(self.normal, float).reshape(-1)
        s = np.asarray(self.size, float).reshape(-1)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise ConfigurationError(f"surface {self.name!r}: center must be 3 finite numbers, got {self.center!r}")
        if n.shape != (3,) or not np.isfinite(n).all() or np.linalg.norm(n) == 0:
            raise ConfigurationError(f"surface {self.name!r}: normal must be a non-zero 3-vector, got {self.normal!r}")
        if s.shape != (2,) or (s <= 0).any():
            raise ConfigurationError(f"surface {self.name!r}: size must be 2 positive numbers, got {self.size!r}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "normal", n / np.linalg.norm(n))
        object.__setattr__(self, "size", s)

    def to_dict(self) -> dict:
        """JSON-safe fields: ``name``, ``center``, ``normal``, ``size`` (an unbounded extent is ``None``)."""
        return {"name": self.name, "center": [float(v) for v in self.center],
                "normal": [float(v) for v in self.normal],
                "size": [float(v) if np.isfinite(v) else None for v in self.size]}

    def in_plane_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Two unit vectors spanning the plane, shape (3,) each (first as close to world x as possible)."""
        ref = np.array([1.0, 0.0, 0.0])
        if abs(float(self.normal @ ref)) > 0.9:
            ref = np.array([0.0, 1.0, 0.0])
        u = ref - (ref @ self.normal) * self.normal
        u /= np.linalg.norm(u)
        v = np.cross(self.normal, u)
        return u, v

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance of points above the plane along its normal, metres.

        Parameters
        ----------
        points : ndarray, shape (T, 3)

        Returns
        -------
        ndarray, shape (T,)
        """
        return (np.asarray(points, float) - self.center) @ self.normal

    def contains_projection(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether each point projects inside the surface's extent (plus ``margin`` metres).

        Parameters
        ----------
        points : ndarray, shape (T, 3)

        Returns
        -------
        ndarray of bool, shape (T,)
        """
        u, v = self.in_plane_axes()
        d = np.asarray(points, float) - self.center
        return (np.abs(d @ u) <= self.size[0] / 2 + margin) & (np.abs(d @ v) <= self.size[1] / 2 + margin)


@dataclass(frozen=True)
class ObjectSpec:
    """What the scene file says about one tracked object.

    Attributes
    ----------
    class_name : str or None
        Atlas class (e.g. ``"cup"``).
    grasp : str or None
        Grasp type used on it (e.g. ``"handle"``), when known.
    """

    class_name: str | None = None
    grasp: str | None = None


@dataclass(frozen=True, eq=False)
class RobotBase:
    """Where the scene file puts the robot's base (``robot: {base, yaw_deg}``).

    Attributes
    ----------
    position : ndarray, shape (3,)
        Origin of the base frame, metres, world frame.
    yaw_rad : float
        Rotation of the base frame about the world's z axis, rad; the base's x
        axis (where the robot faces) is ``[cos yaw, sin yaw, 0]``.
    """

    position: np.ndarray
    yaw_rad: float = 0.0

    def __post_init__(self):
        p = np.asarray(self.position, float).reshape(-1)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ConfigurationError(f"robot base must be 3 finite numbers, got {self.position!r}")
        yaw = float(self.yaw_rad)
        if not math.isfinite(yaw):
            raise ConfigurationError(f"robot yaw must be a finite number, got {self.yaw_rad!r}")
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "yaw_rad", yaw)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RobotBase):
            return NotImplemented
        return bool(np.array_equal(self.position, other.position)) and self.yaw_rad == other.yaw_rad

    @property
    def yaw_deg(self) -> float:
        """The yaw in degrees, as the scene file gives it."""
        return math.degrees(self.yaw_rad)

    def to_dict(self) -> dict:
        """JSON-safe fields: ``base`` [x, y, z] (m) and ``yaw_deg`` (the scene file's ``robot:``)."""
        return {"base": [float(v) for v in self.position], "yaw_deg": self.yaw_deg}

    @classmethod
    def from_dict(cls, d: dict) -> RobotBase:
        """Inverse of :meth:`to_dict`."""
        return cls(np.asarray(d["base"], float), math.radians(float(d.get("yaw_deg", 0.0))))


@dataclass(frozen=True)
class Scene:
    """A scene description.

    Attributes
    ----------
    name : str
        Scene id in the Working Memory.
    gravity : ndarray, shape (3,)
        Unit vector of gravity in the world frame (default ``[0, 0, -1]``).
    surfaces : tuple of Surface
    objects : dict of str to ObjectSpec
        Empty means every tracked body that is not a hand is an object.
    hands : tuple of str
        Names of tracked hands; used to segment grasps, never treated as objects.
    robot_base : RobotBase or None
        Where the robot's base stands (the scene file's ``robot:``); ``None``: the
        simulation's default placement at the table's edge.
    """

    name: str = "scene"
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    surfaces: tuple[Surface, ...] = ()
    objects: dict[str, ObjectSpec] = field(default_factory=dict)
    hands: tuple[str, ...] = ()
    robot_base: RobotBase | None = None

    def __post_init__(self):
        g = np.asarray(self.gravity, float).reshape(-1)
        if g.shape != (3,) or not np.isfinite(g).all() or np.linalg.norm(g) == 0:
            raise ConfigurationError(f"scene {self.name!r}: gravity must be a non-zero 3-vector, got {self.gravity!r}")
        object.__setattr__(self, "gravity", g / np.linalg.norm(g))
        object.__setattr__(self, "surfaces", tuple(self.surfaces))
        object.__setattr__(self, "hands", tuple(self.hands))

    @property
    def up(self) -> np.ndarray:
        """Unit vector opposite to gravity, shape (3,)."""
        return -self.gravity

    def is_object(self, body_name: str) -> bool:
        """Whether a tracked body is to be treated as a manipulated object."""
        if body_name in self.hands:
            return False
        return not self.objects or body_name in self.objects
