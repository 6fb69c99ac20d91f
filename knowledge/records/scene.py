"""What the module is told about a scene: surfaces, gravity, objects, hands.

Plain data; the YAML scene file (see ``interfaces.md``) is parsed in
``integration.scene_file``.
"""

from __future__ import annotations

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
    """

    name: str = "scene"
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    surfaces: tuple[Surface, ...] = ()
    objects: dict[str, ObjectSpec] = field(default_factory=dict)
    hands: tuple[str, ...] = ()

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
