"""The Atlas class schema: the resolved class objects and the checks of one class's fields.

Validation runs in two passes (see :mod:`atlas.loader`):

1. :func:`validate_class` checks the fields a class's YAML entry *writes*
   (types, ranges, units, unknown keys) where they are written, so an error has
   the file's line;
2. after the class is merged with its ancestors, :func:`check_resolved` checks
   what only the whole class can tell (a field nobody gives, a default state
   that is no state, two grasps of the same name) and :func:`build_class`
   turns the merged fields into an :class:`ObjectClass`.

A field that failed pass 1 is kept as the :data:`INVALID` marker so pass 2 does
not report it again as missing.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from atlas.taxonomy import GRASP_TAXONOMY, GRASP_TYPES, GraspType
from knowledge.errors import UnknownNameError
from knowledge.maps.handling_prior import HandlingPrior
from knowledge.records.action import MODES

#: Keys of one class entry.
CLASS_KEYS = ("parent", "abstract", "description", "mass_kg", "center_of_mass_m", "fragile",
              "holds_liquid", "default_state", "states", "grasps", "prior_weight", "shape")
#: Keys of one state entry.
STATE_KEYS = ("max_acceleration", "allow_rotation", "mode", "description")
#: Keys of one grasp entry.
GRASP_KEYS = ("name", "taxonomy", "approach", "description")
#: Keys of a ``shape`` entry, per kind.
SHAPE_KEYS = {"box": ("kind", "size"), "cylinder": ("kind", "radius", "height")}
#: Largest extent of a class's shape (any side, radius or height), m.
SHAPE_MAX_M = 5.0
#: Fields every resolved class has (given by the class or an ancestor).
REQUIRED_FIELDS = ("mass_kg", "center_of_mass_m", "fragile", "holds_liquid", "prior_weight")

#: Largest mass any class may name, kg.
MASS_MAX_KG = 100.0
#: Largest distance of the centre of mass from the object frame origin, per axis, m.
COM_MAX_M = 1.0
#: Allowed range of a state's maximal acceleration, m/s^2.
ACCELERATION_RANGE = (0.01, 50.0)
#: Largest prior weight (pseudo-observations).
PRIOR_WEIGHT_MAX = 1000.0
#: Parent of a class that names none.
ROOT_CLASS = "object"

#: Class, state and grasp names.
NAME_RE = re.compile(r"[a-z][a-z0-9_]*\Z")


class _Invalid:
    """Marker for a field that failed validation (reported already)."""

    def __repr__(self) -> str:
        return "INVALID"


#: Stands for a field that failed validation.
INVALID: Any = _Invalid()

#: ``report(key_path, message)``; ``key_path`` is a tuple of keys and list indices.
Reporter = Callable[[tuple, str], None]


# --------------------------------------------------------------------------- helpers

def suggest(word: str, choices: Any) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``choices``, or ``""``."""
    near = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1, cutoff=0.6)
    return f"; did you mean {near[0]!r}?" if near else ""


def near_names(word: str, choices: Any, n: int = 3) -> list[str]:
    """Up to ``n`` of ``choices`` closest to ``word``."""
    return difflib.get_close_matches(str(word), [str(c) for c in choices], n=n, cutoff=0.5)


def got(value: Any) -> str:
    """Short description of a wrong value for an error message."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return _num(value)
    if isinstance(value, str):
        return f"the text {value!r}"
    if isinstance(value, list):
        if len(value) <= 6 and all(_is_scalar(v) for v in value):
            return "[" + ", ".join(got(v) if not isinstance(v, str) else repr(v) for v in value) + "]"
        return f"a list of {len(value)} items"
    if isinstance(value, dict):
        return "a mapping"
    return f"a {type(value).__name__}"


def _is_scalar(v: Any) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


def _num(v: float) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    return f"{v:g}"


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _numbers(v: Any, n: int) -> list[float] | None:
    if not isinstance(v, list) or len(v) != n or not all(_is_number(x) for x in v):
        return None
    return [float(x) for x in v]


def _length_hint(magnitude: float) -> str:
    if magnitude > 100:
        return " (millimetres? lengths are in metres)"
    if magnitude > COM_MAX_M:
        return " (centimetres? lengths are in metres)"
    return ""


def _check_keys(raw: dict, allowed: tuple[str, ...], path: tuple, report: Reporter, what: str) -> None:
    for key in raw:
        if not isinstance(key, str):
            report(path + (str(key),), f"keys must be text, got {got(key)}")
        elif key not in allowed:
            report(path + (key,), f"unknown {what} key {key!r}{suggest(key, allowed)} "
                                  f"(allowed: {', '.join(allowed)})")


def _check_name(value: Any, path: tuple, report: Reporter, what: str) -> Any:
    if not isinstance(value, str) or not NAME_RE.match(value):
        report(path, f"expected a {what} name in lower case letters, digits and '_' "
                     f"(e.g. milk_carton), got {got(value)}")
        return INVALID
    return value


def _check_bool(value: Any, path: tuple, report: Reporter) -> Any:
    if not isinstance(value, bool):
        report(path, f"expected true or false, got {got(value)}")
        return INVALID
    return value


def _check_text(value: Any, path: tuple, report: Reporter) -> Any:
    if not isinstance(value, str):
        report(path, f"expected text, got {got(value)}")
        return INVALID
    return value


# --------------------------------------------------------------------------- pass 1

def validate_class(name: str, raw: Any, report: Reporter) -> dict[str, Any] | None:
    """Check the fields one class entry writes; return them normalised.

    Parameters
    ----------
    name : str
        Class name (the entry's key).
    raw : Any
        The entry's value as read from YAML.
    report : callable
        Called as ``report(key_path, message)`` for every problem; key paths
        start with ``name``.

    Returns
    -------
    dict or None
        The fields the entry gives (a failed field is :data:`INVALID`; unknown
        keys are dropped); ``None`` when the entry is not a mapping at all.
        Vectors are tuples; grasp approach directions are unit vectors.
    """
    path = (name,)
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        report(path, f"expected a mapping of class fields ({', '.join(CLASS_KEYS)}), got {got(raw)}")
        return None
    _check_keys(raw, CLASS_KEYS, path, report, "class")
    out: dict[str, Any] = {}
    for key, value in raw.items():
        p = path + (key,)
        if key == "parent":
            out[key] = None if value is None else _check_name(value, p, report, "class")
        elif key in ("abstract", "fragile", "holds_liquid"):
            out[key] = _check_bool(value, p, report)
        elif key == "description":
            out[key] = _check_text(value, p, report)
        elif key == "default_state":
            out[key] = _check_name(value, p, report, "state")
        elif key == "mass_kg":
            out[key] = _check_mass(value, p, report)
        elif key == "center_of_mass_m":
            out[key] = _check_com(value, p, report)
        elif key == "prior_weight":
            if not _is_number(value) or not 0 <= value <= PRIOR_WEIGHT_MAX:
                report(p, f"expected a number of pseudo-observations in 0..{PRIOR_WEIGHT_MAX:g}, "
                          f"got {got(value)}")
                out[key] = INVALID
            else:
                out[key] = float(value)
        elif key == "states":
            out[key] = _check_states(value, p, report)
        elif key == "grasps":
            out[key] = _check_grasps(value, p, report)
        elif key == "shape":
            out[key] = _check_shape(value, p, report)
    return out


def _check_shape(value: Any, path: tuple, report: Reporter) -> Any:
    """``{kind: box, size: [x, y, z]}`` or ``{kind: cylinder, radius, height}``, metres."""
    if not isinstance(value, dict) or value.get("kind") not in SHAPE_KEYS:
        kind = value.get("kind") if isinstance(value, dict) else None
        hint = suggest(kind, SHAPE_KEYS) if isinstance(kind, str) else ""
        report(path, "expected {kind: box, size: [x, y, z]} or {kind: cylinder, radius: r, "
                     "height: h} in metres, got "
                     f"{got(kind if isinstance(value, dict) else value)}{hint}")
        return INVALID
    kind = value["kind"]
    allowed = SHAPE_KEYS[kind]
    _check_keys(value, allowed, path, report, f"{kind} shape")

    def length(v: Any, q: tuple) -> float | None:
        if not _is_number(v) or not 0 < v <= SHAPE_MAX_M:
            hint = _length_hint(v) if _is_number(v) and v > SHAPE_MAX_M else ""
            report(q, f"expected a length in metres, 0 < x <= {SHAPE_MAX_M:g}, got {got(v)}{hint}")
            return None
        return float(v)

    for key in allowed[1:]:
        if key not in value:
            report(path, f"{kind} shape: missing {key!r}")
            return INVALID
    if kind == "box":
        size = value["size"]
        if not isinstance(size, list) or len(size) != 3:
            report(path + ("size",), f"expected [x, y, z] side lengths in metres, got {got(size)}")
            return INVALID
        sides = [length(v, path + ("size", i)) for i, v in enumerate(size)]
        if any(v is None for v in sides):
            return INVALID
        return Shape("box", tuple(sides))
    radius = length(value["radius"], path + ("radius",))
    height = length(value["height"], path + ("height",))
    if radius is None or height is None:
        return INVALID
    return Shape("cylinder", (2 * radius, 2 * radius, height))


def _check_mass(value: Any, path: tuple, report: Reporter) -> Any:
    pair = _numbers(value, 2)
    if pair is None:
        report(path, f"expected a [min, max] pair of masses in kg, got {got(value)}")
        return INVALID
    lo, hi = pair
    if not 0 < lo <= hi <= MASS_MAX_KG:
        hint = " (grams? masses are in kg)" if hi > MASS_MAX_KG else ""
        report(path, f"expected [min, max] in kg with 0 < min <= max <= {MASS_MAX_KG:g}, "
                     f"got {got(value)}{hint}")
        return INVALID
    return (lo, hi)


def _check_com(value: Any, path: tuple, report: Reporter) -> Any:
    vec = _numbers(value, 3)
    if vec is None:
        report(path, f"expected an [x, y, z] position in metres, got {got(value)}")
        return INVALID
    biggest = max(abs(x) for x in vec)
    if biggest > COM_MAX_M:
        report(path, f"expected an [x, y, z] position in metres within {COM_MAX_M:g} m of the "
                     f"object frame origin, got {got(value)}{_length_hint(biggest)}")
        return INVALID
    return tuple(vec)


def _check_states(value: Any, path: tuple, report: Reporter) -> Any:
    if not isinstance(value, dict):
        report(path, "expected a mapping of state name to {max_acceleration, allow_rotation, mode}, "
                     f"got {got(value)}")
        return INVALID
    out: dict[str, Any] = {}
    for sname, spec in value.items():
        p = path + (str(sname),)
        if _check_name(sname, p, report, "state") is INVALID:
            continue
        if not isinstance(spec, dict):
            report(p, f"expected a mapping {{{', '.join(STATE_KEYS[:3])}}}, got {got(spec)}")
            out[sname] = INVALID
            continue
        _check_keys(spec, STATE_KEYS, p, report, "state")
        st: dict[str, Any] = {}
        for key, v in spec.items():
            q = p + (key,)
            if key == "max_acceleration":
                lo, hi = ACCELERATION_RANGE
                if not _is_number(v) or not lo <= v <= hi:
                    report(q, f"expected a number in {lo:g}..{hi:g} m/s^2, got {got(v)}")
                    st[key] = INVALID
                else:
                    st[key] = float(v)
            elif key == "allow_rotation":
                st[key] = _check_bool(v, q, report)
            elif key == "mode":
                if v not in MODES:
                    report(q, f"expected one of {', '.join(MODES)}, got {got(v)}"
                              f"{suggest(v, MODES) if isinstance(v, str) else ''}")
                    st[key] = INVALID
                else:
                    st[key] = v
            elif key == "description":
                st[key] = _check_text(v, q, report)
        out[sname] = st
    return out


def _check_grasps(value: Any, path: tuple, report: Reporter) -> Any:
    if not isinstance(value, list):
        report(path, f"expected a list of grasps {{name, taxonomy, approach}}, got {got(value)}")
        return INVALID
    out: list[Any] = []
    for i, spec in enumerate(value):
        p = path + (i,)
        if not isinstance(spec, dict):
            report(p, f"expected a mapping {{name, taxonomy, approach}}, got {got(spec)}")
            out.append(INVALID)
            continue
        _check_keys(spec, GRASP_KEYS, p, report, "grasp")
        g: dict[str, Any] = {"name": None, "description": ""}
        for key in ("taxonomy", "approach"):
            if key not in spec:
                what = ("one of the 33 GRASP taxonomy types, e.g. medium_wrap" if key == "taxonomy"
                        else "the direction the hand moves in, object frame, e.g. [0, 0, -1]")
                report(p, f"missing {key!r} ({what})")
                g[key] = INVALID
        for key, v in spec.items():
            q = p + (key,)
            if key == "name":
                g[key] = None if v is None else _check_name(v, q, report, "grasp")
            elif key == "description":
                g[key] = _check_text(v, q, report)
            elif key == "taxonomy":
                if not isinstance(v, str) or v not in GRASP_TAXONOMY:
                    hint = ""
                    if isinstance(v, str):
                        hint = suggest(v.strip().lower().replace(" ", "_").replace("-", "_"),
                                       GRASP_TYPES)
                    report(q, f"expected one of the 33 GRASP taxonomy types (Feix et al.; "
                              f"atlas.GRASP_TYPES), got {got(v)}{hint}")
                    g[key] = INVALID
                else:
                    g[key] = v
            elif key == "approach":
                vec = _numbers(v, 3)
                norm = math.sqrt(sum(x * x for x in vec)) if vec is not None else 0.0
                if vec is None or norm < 1e-9:
                    report(q, f"expected a non-zero [x, y, z] direction in the object frame, "
                              f"got {got(v)}")
                    g[key] = INVALID
                else:
                    g[key] = tuple(x / norm for x in vec)
        out.append(g)
    return out


# --------------------------------------------------------------------------- merging

def merge(base: dict[str, Any], own: dict[str, Any]) -> dict[str, Any]:
    """Fields of a class: its ancestors' ``base`` overlaid with its ``own``.

    Scalars and lists (``grasps``, vectors) are replaced; ``states`` merge per
    state and per field, so a child that writes one field of a state keeps the
    ancestors' other fields of that state. ``abstract``, ``description`` and
    ``parent`` are the class's own (not inherited).
    """
    out = {k: v for k, v in base.items() if k not in ("abstract", "description", "parent")}
    for key, value in own.items():
        if key != "states":
            out[key] = value
    base_states = base.get("states", {})
    own_states = own.get("states", {})
    if base_states is INVALID or own_states is INVALID:
        out["states"] = INVALID
        return out
    states = {k: dict(v) if isinstance(v, dict) else v for k, v in base_states.items()}
    for sname, spec in own_states.items():
        old = states.get(sname, {})
        states[sname] = INVALID if spec is INVALID or old is INVALID else {**old, **spec}
    out["states"] = states
    return out


# --------------------------------------------------------------------------- pass 2

def check_resolved(name: str, fields: dict[str, Any], ancestors: list[str],
                   report: Reporter) -> None:
    """Check a merged class for what only the whole class can tell.

    Parameters
    ----------
    name : str
    fields : dict
        :func:`merge` result.
    ancestors : list of str
        Parent chain, nearest first (named in messages).
    report : callable
        ``report(key_path, message)``.
    """
    chain = f" nor its ancestors ({', '.join(ancestors)})" if ancestors else ""
    for key in REQUIRED_FIELDS:
        if key not in fields:
            report((name,), f"missing {key!r}: neither the class{chain} give it")
    states = fields.get("states", {})
    abstract = fields.get("abstract", False) is True
    if states is not INVALID:
        for sname, spec in states.items():
            if spec is INVALID:
                continue
            for key in ("max_acceleration", "allow_rotation"):
                if key not in spec:
                    report((name, "states", sname),
                           f"state {sname!r} has no {key!r}: neither the class{chain} give it")
        default = fields.get("default_state")
        if not states and not abstract:
            report((name,), "a concrete class needs at least one state "
                            "(states: {name: {max_acceleration, allow_rotation, mode}}), "
                            "or mark it abstract: true")
        if states and default is None:
            report((name,), f"missing 'default_state' (one of {', '.join(states)})")
        elif default is not None and default is not INVALID and default not in states:
            known = f"the class's states are {', '.join(states)}" if states else "the class has no states"
            report((name, "default_state"), f"unknown state {default!r}{suggest(default, states)}; {known}")
    grasps = fields.get("grasps", [])
    if grasps is not INVALID:
        seen: dict[str, int] = {}
        for i, g in enumerate(grasps):
            if g is INVALID or g.get("name") is INVALID or g.get("taxonomy") is INVALID:
                continue
            label = g.get("name") or g.get("taxonomy")
            if label in seen:
                report((name, "grasps", i),
                       f"grasp name {label!r} is used twice (grasps[{seen[label]}] and grasps[{i}]); "
                       "give each grasp a distinct 'name'")
            else:
                seen[label] = i


def has_invalid(value: Any) -> bool:
    """Whether ``value`` (nested dicts / lists) holds an :data:`INVALID` marker."""
    if value is INVALID:
        return True
    if isinstance(value, dict):
        return any(has_invalid(v) for v in value.values())
    if isinstance(value, list | tuple):
        return any(has_invalid(v) for v in value)
    return False


# --------------------------------------------------------------------------- resolved classes

@dataclass(frozen=True)
class Shape:
    """A simple collision shape of a class (what a simulation builds it as).

    Attributes
    ----------
    kind : {"box", "cylinder"}
    extent : tuple of 3 floats
        Axis-aligned extent in the object frame, metres (z up, the frame's origin at the
        centre of the base): a box's side lengths; a cylinder's ``(2 r, 2 r, h)``.
    """

    kind: str
    extent: tuple[float, float, float]

    @property
    def radius(self) -> float:
        """A cylinder's radius (half the x extent), m."""
        return self.extent[0] / 2

    @property
    def height(self) -> float:
        """Extent along z, m."""
        return self.extent[2]

    def to_dict(self) -> dict[str, Any]:
        """The YAML form: ``{kind, size}`` or ``{kind, radius, height}``."""
        if self.kind == "box":
            return {"kind": "box", "size": list(self.extent)}
        return {"kind": "cylinder", "radius": self.radius, "height": self.height}


@dataclass(frozen=True)
class StatePrior:
    """Handling priors of a class in one physical state.

    Attributes
    ----------
    name : str
        E.g. ``"filled"``.
    max_acceleration : float
        Largest acceleration the object should see, m/s^2.
    allow_rotation : bool
        Whether the object may be tilted against gravity.
    mode : {"lift", "push"}
        How the object is usually moved.
    description : str
    """

    name: str
    max_acceleration: float
    allow_rotation: bool
    mode: str = "lift"
    description: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields (without ``name``)."""
        return {"max_acceleration": self.max_acceleration, "allow_rotation": self.allow_rotation,
                "mode": self.mode, "description": self.description}


@dataclass(frozen=True)
class Grasp:
    """One way a class is usually grasped.

    Attributes
    ----------
    taxonomy : str
        GRASP taxonomy type (one of :data:`atlas.GRASP_TYPES`).
    approach : tuple of 3 floats
        Unit direction the hand moves in while approaching, object frame
        (``(0, 0, -1)``: from above).
    name : str or None
        Alias the scene files use (``"handle"``, ``"side"``).
    description : str
    """

    taxonomy: str
    approach: tuple[float, float, float]
    name: str | None = None
    description: str = ""

    @property
    def label(self) -> str:
        """The alias, else the taxonomy type."""
        return self.name or self.taxonomy

    @property
    def grasp_type(self) -> GraspType:
        """The taxonomy entry (opposition, power / precision, virtual finger, thumb)."""
        return GRASP_TAXONOMY[self.taxonomy]

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields."""
        return {"name": self.name, "taxonomy": self.taxonomy, "approach": list(self.approach),
                "description": self.description}


@dataclass(frozen=True)
class ObjectClass:
    """An Atlas object class with every field resolved through its ancestors.

    Attributes
    ----------
    name : str
    parent : str or None
        Direct parent class (``None`` for the root ``object``).
    abstract : bool
        A grouping class (``container``); objects are registered with concrete ones.
    description : str
    mass_kg : tuple of 2 floats
        ``(min, max)`` mass, kg, content included.
    center_of_mass_m : tuple of 3 floats
        Centre of mass in the object frame, metres.
    fragile : bool
    holds_liquid : bool
    default_state : str or None
        State assumed when none is observed (``None`` only for an abstract
        class without states).
    states : tuple of StatePrior
        In the order the files give them (ancestors' first).
    grasps : tuple of Grasp
        Preferred first.
    prior_weight : float
        Pseudo-observations the priors count for.
    shape : Shape or None
        Simple collision shape (box or cylinder), when the class gives one.
    source : str
        File the class was defined in (not compared).
    """

    name: str
    parent: str | None
    abstract: bool
    description: str
    mass_kg: tuple[float, float]
    center_of_mass_m: tuple[float, float, float]
    fragile: bool
    holds_liquid: bool
    default_state: str | None
    states: tuple[StatePrior, ...]
    grasps: tuple[Grasp, ...]
    prior_weight: float
    shape: Shape | None = None
    source: str = field(default="", compare=False)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the class's states."""
        return tuple(s.name for s in self.states)

    def state(self, name: str | None = None) -> StatePrior:
        """The priors of state ``name`` (``None``: the default state).

        Raises
        ------
        UnknownNameError
            No such state (the message names the known ones).
        """
        if name is None:
            name = self.default_state
            if name is None:
                raise UnknownNameError(f"class {self.name!r} has no states (it is abstract)")
        for s in self.states:
            if s.name == name:
                return s
        raise UnknownNameError(f"class {self.name!r} has no state {name!r}{suggest(name, self.state_names)}; "
                               f"known states: {', '.join(self.state_names) or 'none'}")

    def grasp(self, name: str) -> Grasp:
        """The grasp of alias ``name`` (``"handle"``), else the first of taxonomy type ``name``.

        Raises
        ------
        UnknownNameError
            No such grasp (the message names the known ones).
        """
        for g in self.grasps:
            if g.name == name:
                return g
        for g in self.grasps:
            if g.taxonomy == name:
                return g
        known = ", ".join(f"{g.name} ({g.taxonomy})" if g.name else g.taxonomy for g in self.grasps)
        choices = [g.name for g in self.grasps if g.name] + [g.taxonomy for g in self.grasps]
        raise UnknownNameError(f"class {self.name!r} has no grasp {name!r}{suggest(name, choices)}; "
                               f"known grasps: {known or 'none'}")

    def prior(self, state: str | None = None, grasp: str | None = None) -> HandlingPrior:
        """Handling prior for registering an object of this class.

        Parameters
        ----------
        state : str, optional
            State name; ``None``: :attr:`default_state`.
        grasp : str, optional
            Grasp alias (``"handle"``) or GRASP taxonomy type; ``None``: the
            class's first grasp (``grasp`` and ``approach_vector`` are ``None``
            when the class has no grasps).

        Returns
        -------
        HandlingPrior
            ``grasp`` is the taxonomy type, ``approach_vector`` the grasp's
            unit approach direction (object frame), ``weight`` :attr:`prior_weight`.

        Raises
        ------
        UnknownNameError
            Unknown state or grasp.
        """
        st = self.state(state)
        g = self.grasp(grasp) if grasp is not None else (self.grasps[0] if self.grasps else None)
        return HandlingPrior(class_name=self.name, state=st.name,
                             max_acceleration=st.max_acceleration, allow_rotation=st.allow_rotation,
                             mode=st.mode, grasp=None if g is None else g.taxonomy,
                             approach_vector=None if g is None else g.approach,
                             weight=self.prior_weight)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields (states as a mapping name -> fields)."""
        return {
            "name": self.name, "parent": self.parent, "abstract": self.abstract,
            "description": self.description, "mass_kg": list(self.mass_kg),
            "center_of_mass_m": list(self.center_of_mass_m), "fragile": self.fragile,
            "holds_liquid": self.holds_liquid, "default_state": self.default_state,
            "states": {s.name: s.to_dict() for s in self.states},
            "grasps": [g.to_dict() for g in self.grasps], "prior_weight": self.prior_weight,
            "shape": None if self.shape is None else self.shape.to_dict(), "source": self.source,
        }


def build_class(name: str, parent: str | None, fields: dict[str, Any], source: str) -> ObjectClass:
    """An :class:`ObjectClass` from merged fields that passed :func:`check_resolved`."""
    states = tuple(StatePrior(name=s, max_acceleration=spec["max_acceleration"],
                              allow_rotation=spec["allow_rotation"], mode=spec.get("mode", "lift"),
                              description=spec.get("description", ""))
                   for s, spec in fields.get("states", {}).items())
    grasps = tuple(Grasp(taxonomy=g["taxonomy"], approach=tuple(g["approach"]), name=g.get("name"),
                         description=g.get("description", ""))
                   for g in fields.get("grasps", []))
    return ObjectClass(
        name=name, parent=parent, abstract=bool(fields.get("abstract", False)),
        description=fields.get("description", ""), mass_kg=tuple(fields["mass_kg"]),
        center_of_mass_m=tuple(fields["center_of_mass_m"]), fragile=fields["fragile"],
        holds_liquid=fields["holds_liquid"], default_state=fields.get("default_state"),
        states=states, grasps=grasps, prior_weight=float(fields["prior_weight"]),
        shape=fields.get("shape"), source=source)
