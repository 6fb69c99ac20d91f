"""The handled objects: geometry, where they are tracked and grasped, and how people handle them.

Frames
------
Each object has its own frame: origin at the centre of its base (the point
that touches the support), z along the object's up axis (vertical when it
stands upright). A spoon "stands upright" when it lies flat on the table.
The sensor does not see that frame: it sees a *tracked frame* (an ART marker
target, or a vision model's frame) at ``tracked_point`` with a fixed rotation
``tracked_frame`` relative to the object frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from integration.demonstrations.rotations import random_rotation, yaw_rotation
from knowledge.trajectories.quaternion import multiply


@dataclass(frozen=True)
class HandlingStyle:
    """How one person handles one kind of object (ranges are drawn per action).

    Attributes
    ----------
    duration_factor : float
        Multiplies the nominal action duration (> 1: slower, gentler).
    lift_height : (float, float)
        Clearance above the higher support while carrying, m.
    peak_tilt_deg : (float, float)
        Peak tilt relative to gravity in actions with rotation, degrees.
    wobble_deg : (float, float)
        Peak unintended tilt while carrying without rotation, degrees.
    tremor : (float, float)
        Peak physiological tremor amplitude at the object, m.
    bow : (float, float)
        Sideways bow of curved paths, m.
    profile_exponent : (float, float)
        Exponent of the bell-shaped velocity profile ``tau^a (1 - tau)^b``
        (minimum jerk is 2; smaller is broader with more abrupt starts, larger more peaked).
    """

    duration_factor: float = 1.0
    lift_height: tuple[float, float] = (0.03, 0.15)
    peak_tilt_deg: tuple[float, float] = (25.0, 110.0)
    wobble_deg: tuple[float, float] = (1.0, 3.5)
    tremor: tuple[float, float] = (0.2e-3, 1.0e-3)
    bow: tuple[float, float] = (0.05, 0.25)
    profile_exponent: tuple[float, float] = (1.1, 1.9)


def _attached_pose(base: np.ndarray, orientation: np.ndarray, offset: np.ndarray,
                   frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose of a frame fixed to the object at ``offset`` (3,), m, rotated by ``frame`` (4,), xyzw.

    ``base``, ``orientation`` and the returned pose as in :meth:`ObjectModel.tracked_pose`.
    """
    return Rotation.from_quat(orientation).apply(offset) + base, multiply(orientation, frame)


@dataclass(frozen=True)
class ObjectModel:
    """One tracked object as the generator sees it.

    Attributes
    ----------
    name : str
        Tracked body name.
    class_name : str
        Atlas class.
    grasp : str or None
        Grasp label reported for it.
    height : float
        Height of the object, m.
    grasp_point : ndarray, shape (3,)
        Centre of the hand's hold in the object frame, m (the pivot of tilts).
    tracked_point : ndarray, shape (3,)
        Origin of the tracked frame in the object frame, m.
    tracked_frame : ndarray, shape (4,)
        Rotation of the tracked frame relative to the object frame, xyzw.
    hand_offset : ndarray, shape (3,)
        Tracked hand target relative to the object while holding it, object frame, m.
    hand_frame : ndarray, shape (4,)
        Hand target rotation relative to the object frame while holding it, xyzw.
    style : HandlingStyle
    """

    name: str
    class_name: str
    grasp: str | None
    height: float
    grasp_point: np.ndarray
    tracked_point: np.ndarray
    tracked_frame: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    hand_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    hand_frame: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    style: HandlingStyle = field(default_factory=HandlingStyle)

    def tracked_pose(self, base: np.ndarray, orientation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pose of the tracked frame given the object's pose.

        Parameters
        ----------
        base : ndarray, shape (T, 3)
            Object frame origin, world, m.
        orientation : ndarray, shape (T, 4)
            Object frame rotation, xyzw.

        Returns
        -------
        position : ndarray, shape (T, 3)
        orientation : ndarray, shape (T, 4)
        """
        return _attached_pose(base, orientation, self.tracked_point, self.tracked_frame)

    def hand_pose(self, base: np.ndarray, orientation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pose of the holding hand's target given the object's pose, shapes as :meth:`tracked_pose`."""
        return _attached_pose(base, orientation, self.hand_offset, self.hand_frame)


# --- catalogue ---------------------------------------------------------------------------------
# Heights: 1 l milk carton 0.245 m (7 x 7 cm), a table spoon lying flat, a 0.1 l cup
# (r 4 cm, handle 2.5 cm out), a 0.25 m vase (r 6 cm). ART targets are a few cm
# tall and sit on top, so the tracked point is ~1 cm above the object.

#: Styles of the tracking-protocol objects: the vase handled slowest and most gently,
#: the spoon quickest and with the most visible tremor (light object, precision grip).
TRACKING_STYLES: dict[str, HandlingStyle] = {
    "milk": HandlingStyle(1.0, (0.04, 0.14), (45.0, 110.0), (1.0, 3.5), (0.2e-3, 0.8e-3)),
    "spoon": HandlingStyle(0.8, (0.04, 0.15), (30.0, 100.0), (1.5, 3.5), (0.4e-3, 1.0e-3),
                           (0.05, 0.25), (1.0, 1.6)),
    "cup-handle": HandlingStyle(0.95, (0.03, 0.12), (30.0, 100.0), (1.0, 3.0), (0.3e-3, 0.9e-3)),
    "cup-side": HandlingStyle(1.0, (0.03, 0.12), (25.0, 90.0), (1.0, 3.0), (0.2e-3, 0.8e-3)),
    "vase": HandlingStyle(1.3, (0.02, 0.10), (25.0, 70.0), (0.8, 2.5), (0.2e-3, 0.5e-3),
                          (0.05, 0.20), (1.5, 2.3)),
}

_TRACKING_GEOMETRY = {
    # name: (class, grasp, height, grasp point, tracked point)
    "milk": ("milk_carton", "power", 0.245, (0.0, -0.035, 0.13), (0.006, -0.004, 0.255)),
    "spoon": ("spoon", "precision", 0.012, (0.08, 0.0, 0.008), (0.03, 0.003, 0.02)),
    "cup-handle": ("cup", "handle", 0.095, (0.065, 0.0, 0.055), (0.0, 0.008, 0.105)),
    "cup-side": ("cup", "side", 0.095, (0.0, -0.04, 0.05), (0.0, 0.008, 0.105)),
    "vase": ("vase", "power", 0.25, (0.0, -0.055, 0.12), (-0.005, 0.004, 0.26)),
}

#: Tracking-protocol objects in Table I order.
TRACKING_OBJECTS = tuple(_TRACKING_GEOMETRY)

_VISION_GEOMETRY = {
    # The paper does not name its vision objects; these are plausible stand-ins.
    "object-1": ("box", 0.14, (0.0, -0.04, 0.08), HandlingStyle(0.95)),
    "object-2": ("bottle", 0.24, (0.0, -0.035, 0.12),
                 HandlingStyle(1.15, (0.03, 0.12), (40.0, 110.0), (1.0, 3.0), (0.2e-3, 0.7e-3))),
    "object-3": ("mug", 0.10, (0.0, -0.045, 0.05), HandlingStyle(1.0, (0.03, 0.12), (30.0, 100.0))),
    "object-4": ("can", 0.12, (0.0, -0.033, 0.06), HandlingStyle(0.9, (0.03, 0.15), (30.0, 100.0))),
}

#: Vision-protocol objects, 1..4.
VISION_OBJECTS = tuple(_VISION_GEOMETRY)

#: Classes of the continuous log's objects, cycled: (short name, class, grasp, geometry key).
CONTINUOUS_KINDS = (
    ("cup", "cup", "handle", "cup-handle"),
    ("milk", "milk_carton", "power", "milk"),
    ("spoon", "spoon", "precision", "spoon"),
    ("vase", "vase", "power", "vase"),
)


def _hand_for(grasp_point: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A hand target ~4 cm outside the grasp point, with a fixed arbitrary rotation."""
    g = np.asarray(grasp_point, float)
    out = np.array([g[0], g[1], 0.0])
    n = np.linalg.norm(out)
    out = out / n if n > 1e-6 else np.array([0.0, -1.0, 0.0])
    return g + 0.04 * out + np.array([0.0, 0.0, 0.03]), random_rotation(rng)


def tracking_object(name: str, rng: np.random.Generator) -> ObjectModel:
    """A tracking-protocol object with a marker target mounted at an arbitrary rotation.

    Parameters
    ----------
    name : str
        One of :data:`TRACKING_OBJECTS`.
    rng : numpy.random.Generator
        Draws the marker mounting and the hand target rotation.
    """
    cls, grasp, h, gp, tp = _TRACKING_GEOMETRY[name]
    hand_offset, hand_frame = _hand_for(np.array(gp), rng)
    return ObjectModel(name, cls, grasp, h, np.array(gp, float), np.array(tp, float),
                       random_rotation(rng), hand_offset, hand_frame, TRACKING_STYLES[name])


def vision_object(name: str, rng: np.random.Generator) -> ObjectModel:
    """A vision-protocol object; tracked at its centre, model frame z-up with arbitrary heading.

    Parameters
    ----------
    name : str
        One of :data:`VISION_OBJECTS`.
    rng : numpy.random.Generator
    """
    cls, h, gp, style = _VISION_GEOMETRY[name]
    hand_offset, hand_frame = _hand_for(np.array(gp), rng)
    frame = yaw_rotation(rng.uniform(-np.pi, np.pi)).as_quat()
    return ObjectModel(name, cls, "power", h, np.array(gp, float), np.array([0.0, 0.0, h / 2]),
                       frame, hand_offset, hand_frame, style)


def continuous_object(index: int, rng: np.random.Generator) -> ObjectModel:
    """Object ``index`` (0-based) of the continuous log, named ``<kind>-<index + 1>``."""
    short, cls, grasp, key = CONTINUOUS_KINDS[index % len(CONTINUOUS_KINDS)]
    model = tracking_object(key, rng)
    return replace(model, name=f"{short}-{index + 1}", class_name=cls, grasp=grasp)
