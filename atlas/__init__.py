"""A-priori object classes (the Atlas): YAML data, loader and schema.

The Atlas (paper Sections I and II-A, its ref. [1]) holds what is known about an
object class before anything is observed: mass, centre of mass, whether it is
fragile or holds a liquid, and per physical state (``empty``, ``filled``...) how
it is usually handled. The Working Memory registers an observed object with a
class and seeds its Object Container with :meth:`ObjectClass.prior`.

Quick tour::

    from atlas import default_atlas
    atlas = default_atlas()
    atlas["cup"].prior("filled", "handle")   # HandlingPrior(max_acceleration=1.5, ...)
    atlas.is_a("cup", "container")           # True
    atlas.ancestors("cup")                   # ['drinking_vessel', 'container', 'object']

File format
-----------
A class file is UTF-8 YAML (read with the safe loader only) with one top-level
key, ``classes``, mapping class names (lower case, digits, ``_``) to fields::

    classes:
      cup:
        parent: drinking_vessel        # default: object (the root); null: a root class
        abstract: false                # not inherited; abstract classes may lack states
        description: A drinking cup with a handle.
        mass_kg: [0.1, 0.4]            # [min, max], content included; 0 < min <= max <= 100
        center_of_mass_m: [0, 0, 0.04] # object frame, metres, each within 1 m
        fragile: true
        holds_liquid: true
        default_state: empty           # must name one of the states
        prior_weight: 3                # pseudo-observations the priors count for, 0..1000
        states:
          empty:  {max_acceleration: 4.0, allow_rotation: true, mode: lift}
          filled: {max_acceleration: 1.5, allow_rotation: false, mode: lift}
        shape: {kind: cylinder, radius: 0.04, height: 0.095}   # optional, metres
        grasps:                        # preferred first
          - {name: handle, taxonomy: medium_wrap, approach: [-1, 0, 0]}
          - {name: top, taxonomy: precision_sphere, approach: [0, 0, -1]}

* ``max_acceleration`` is in m/s^2, 0.01..50; ``mode`` is ``lift`` or ``push``
  (default ``lift``); a state may also have a ``description``.
* ``taxonomy`` is one of the 33 GRASP taxonomy types of Feix et al.
  (:data:`GRASP_TYPES`, attributes in :data:`GRASP_TAXONOMY`); ``name`` is the
  optional alias scene files use (``handle``, ``side``); names within a class
  are unique. ``approach`` is the direction the hand moves in while
  approaching, in the object frame (z up; a handle points along +x), normalised
  on load: ``[0, 0, -1]`` is from above.
* ``shape`` (optional) is the simple collision shape a simulation builds the
  class as, in metres, the object frame's origin at the centre of its base:
  ``{kind: box, size: [x, y, z]}`` or ``{kind: cylinder, radius: r, height: h}``
  (each length 0 < x <= 5); :attr:`ObjectClass.shape` is a :class:`Shape`.
* Inheritance: what a class does not write it takes from its parent. Scalars
  and lists (``grasps``, vectors) are replaced as a whole; ``states`` merge per
  state and per field, so ``states: {filled: {max_acceleration: 1.8}}`` keeps
  the parent's ``allow_rotation`` and ``mode`` of ``filled``. ``abstract`` and
  ``description`` are not inherited.
* A file may hold one class or several; a folder holds ``*.yaml`` / ``*.yml``.

Where classes come from
-----------------------
The packaged files (``atlas/classes/``), then the folders of the
``KNOWLEDGE_ATLAS_PATH`` environment variable (``os.pathsep``-separated), then
``load_atlas(extra_dirs=...)``. A later source replaces a class of the same name
(logged at INFO; ``parent: cup`` in a replacing ``cup`` extends the replaced
one); the same class twice within one source is an error naming both files.

Errors
------
Every problem is an :class:`AtlasError` (a ``ConfigurationError``, hence a
``ValueError``) with ``source``, ``key_path`` and ``line``; ``str()`` reads
``classes/cup.yaml:14: cup.states.filled.max_acceleration: expected a number in
0.01..50 m/s^2, got 300``. :func:`load_atlas` raises the first;
:func:`check_files` returns them all.
"""

from atlas.errors import AtlasError
from atlas.loader import (
    ENV_VAR,
    Atlas,
    check_atlas,
    check_files,
    default_atlas,
    env_dirs,
    load_atlas,
)
from atlas.schema import Grasp, ObjectClass, Shape, StatePrior
from atlas.taxonomy import GRASP_TAXONOMY, GRASP_TYPES, GraspType

__all__ = [
    "ENV_VAR", "GRASP_TAXONOMY", "GRASP_TYPES", "Atlas", "AtlasError", "Grasp", "GraspType",
    "ObjectClass", "Shape", "StatePrior", "check_atlas", "check_files", "default_atlas", "env_dirs",
    "load_atlas",
]
