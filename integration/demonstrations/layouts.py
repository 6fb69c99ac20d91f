"""Similar and dissimilar scenes for transfer (issue 10): a layout moved, turned and scaled.

A robot that moves to a second kitchen of the same layout sees the same
surfaces and places, moved and turned about the vertical as a whole, perhaps
built to another scale, with other objects of the same classes. This module
makes that second kitchen from a generated one, with its ground truth:

* :class:`LayoutChange` - the similarity transform ``x' = s Rz(yaw) x + t``
  (world frame, metres; a :class:`~knowledge.transfer.similarity.SimilarityTransform`)
  that carries the source layout into the target;
* :func:`draw_layout_change` - a seeded one (turn up to 45 degrees either way,
  scale 0.75-1.3, a shift of up to 2 m);
* :func:`moved_scene`, :func:`moved_recording`, :func:`moved_actions` - the
  scene file, an observation log and its true actions carried through it,
  objects renamed (hands keep their names);
* :func:`dissimilar_scene` - the same objects in a kitchen of other surfaces
  at other heights (what a transfer must refuse).

The scene format gives a surface's extent along the world's in-plane axes and
no orientation of its own, so a turned surface keeps its (scaled) extents:
the layout's rectangles do not turn with it. The places and everything the
log shows turn exactly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from knowledge.errors import ConfigurationError
from knowledge.records.scene import ObjectSpec, Scene, Surface
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory
from knowledge.transfer.similarity import SimilarityTransform

from .continuous import GroundTruthAction

__all__ = ["LayoutChange", "draw_layout_change", "moved_scene", "moved_recording",
           "moved_actions", "renamed_objects", "dissimilar_scene"]


class LayoutChange(SimilarityTransform):
    """A similarity transform of a whole layout: ``x' = scale * Rz(yaw_rad) @ x + translation_m``.

    :class:`knowledge.transfer.similarity.SimilarityTransform` (what a transfer
    estimates), made with the yaw first, plus :meth:`turn_orientations` for a
    log's body orientations.

    Parameters
    ----------
    yaw_rad : float
        Turn about the world's vertical (z) axis, radians, counter-clockwise seen from above.
    scale : float
        Uniform scale, > 0.
    translation_m : array_like, shape (3,), optional
        Shift after turning and scaling, metres, world frame (default none).
    """

    def __init__(self, yaw_rad: float = 0.0, scale: float = 1.0,
                 translation_m: np.ndarray | None = None):
        super().__init__(scale, yaw_rad, np.zeros(3) if translation_m is None else translation_m)

    def turn_orientations(self, orientation_xyzw: np.ndarray) -> np.ndarray:
        """Turn body-to-world orientations with the layout.

        Parameters
        ----------
        orientation_xyzw : array_like, shape (n, 4)
            Unit quaternions, xyzw, body to world.

        Returns
        -------
        ndarray, shape (n, 4)
            ``Rz(yaw) * q`` (xyzw); scaling does not change an orientation.
        """
        q = np.array(orientation_xyzw, dtype=float)  # a writable copy (scipy wants one)
        return (Rotation.from_euler("z", self.yaw_rad) * Rotation.from_quat(q)).as_quat()


def draw_layout_change(seed: int, *, max_yaw_deg: float = 45.0,
                       scale_range: tuple[float, float] = (0.75, 1.3),
                       max_shift_m: float = 2.0) -> LayoutChange:
    """A seeded layout change: yaw uniform in ``±max_yaw_deg``, scale log-uniform in ``scale_range``.

    Parameters
    ----------
    seed : int
    max_yaw_deg : float
        Largest turn either way, degrees.
    scale_range : (float, float)
        Smallest and largest scale.
    max_shift_m : float
        Largest horizontal shift, metres (the height is shifted by up to a tenth of it).

    Returns
    -------
    LayoutChange
    """
    lo, hi = (float(v) for v in scale_range)
    if not (0 < lo <= hi):
        raise ConfigurationError(f"scale_range: expected 0 < low <= high, got {scale_range!r}")
    rng = np.random.default_rng([int(seed), 10, 0])
    yaw = np.deg2rad(rng.uniform(-max_yaw_deg, max_yaw_deg))
    scale = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    shift = np.array([*rng.uniform(-max_shift_m, max_shift_m, 2),
                      rng.uniform(-0.1 * max_shift_m, 0.1 * max_shift_m)])
    return LayoutChange(float(yaw), scale, shift)


def renamed_objects(scene: Scene, prefix: str = "other-") -> dict[str, str]:
    """A new name for every object of ``scene``: ``prefix`` before the old one."""
    return {name: f"{prefix}{name}" for name in scene.objects}


def moved_scene(scene: Scene, change: LayoutChange, *, name: str,
                rename: Mapping[str, str] | None = None) -> Scene:
    """The scene carried through ``change``: surfaces moved, objects renamed.

    Parameters
    ----------
    scene : Scene
    change : LayoutChange
    name : str
        The new scene's name.
    rename : mapping of str to str, optional
        Old object name to new (objects not listed keep theirs).

    Returns
    -------
    Scene
        Surface centres through the transform, extents scaled (not turned: the
        format has no surface orientation), normals turned; gravity and hands as before.
    """
    rename = dict(rename or {})
    surfaces = tuple(Surface(s.name, change.apply(s.center), change.turn(s.normal),
                             np.where(np.isfinite(s.size), s.size * change.scale, s.size))
                     for s in scene.surfaces)
    objects = {rename.get(o, o): ObjectSpec(spec.class_name, spec.grasp)
               for o, spec in scene.objects.items()}
    return Scene(name, gravity=scene.gravity.copy(), surfaces=surfaces, objects=objects,
                 hands=scene.hands)


def moved_recording(recording: Recording, change: LayoutChange,
                    rename: Mapping[str, str] | None = None, *, source: str | None = None) -> Recording:
    """An observation log carried through ``change``: every pose moved and turned, bodies renamed.

    Parameters
    ----------
    recording : Recording
    change : LayoutChange
    rename : mapping of str to str, optional
        Old body name to new (hands are usually not listed and keep theirs).
    source : str, optional
        The new recording's source label (default: the old one with ``:moved``).

    Returns
    -------
    Recording
        Same clock, grasp flags and grasp types. Speeds and accelerations scale
        with ``change.scale``.
    """
    rename = dict(rename or {})
    bodies: dict[str, TrackedBody] = {}
    for name, body in recording.bodies.items():
        new = rename.get(name, name)
        tr = body.trajectory
        moved = Trajectory(tr.t.copy(), change.apply(tr.position), change.turn_orientations(tr.orientation),
                           name=new)
        bodies[new] = TrackedBody(new, moved, body.grasped, body.grasp_type)
    return Recording(source or f"{recording.source}:moved", bodies, list(recording.issues))


def moved_actions(actions: Sequence[GroundTruthAction],
                  rename: Mapping[str, str] | None = None) -> list[GroundTruthAction]:
    """The true actions of a moved log: objects renamed (places keep their names)."""
    rename = dict(rename or {})
    return [replace(a, object=rename.get(a.object, a.object)) for a in actions]


def dissimilar_scene(scene: Scene, *, name: str, seed: int = 0,
                     rename: Mapping[str, str] | None = None) -> Scene:
    """The scene's objects in a kitchen of other surfaces at other heights.

    Three to five boards of random sizes (0.3-1.5 m) at heights 0.4-1.6 m,
    none at a source surface's height, spread over 4 m; the same objects
    (renamed by ``rename``) and hands.

    Parameters
    ----------
    scene : Scene
        The source scene (its objects, hands and surface heights).
    name : str
    seed : int
    rename : mapping of str to str, optional

    Returns
    -------
    Scene
    """
    rng = np.random.default_rng([int(seed), 10, 1])
    heights = [float(s.center[2]) for s in scene.surfaces]
    n_surfaces = int(rng.integers(3, 6))
    surfaces: list[Surface] = []
    while len(surfaces) < n_surfaces:
        z = float(rng.uniform(0.4, 1.6))
        if any(abs(z - h) < 0.08 for h in heights):
            continue
        centre = np.array([*rng.uniform(-2.0, 2.0, 2), z])
        surfaces.append(Surface(f"board-{len(surfaces) + 1}", centre, np.array([0.0, 0.0, 1.0]),
                                rng.uniform(0.3, 1.5, 2)))
    rename = dict(rename or {})
    objects = {rename.get(o, o): ObjectSpec(spec.class_name, spec.grasp)
               for o, spec in scene.objects.items()}
    return Scene(name, gravity=scene.gravity.copy(), surfaces=tuple(surfaces), objects=objects,
                 hands=scene.hands)
