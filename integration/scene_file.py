"""Reading the YAML scene file of ``interfaces.md`` into a :class:`knowledge.records.scene.Scene`.

Errors name the file, the line and the key path (``surfaces[0].normal``) and say
what was expected. Only safe YAML loading is used.
"""

from __future__ import annotations

import math
import re
from numbers import Real
from pathlib import Path
from typing import Any

import yaml

from knowledge.errors import ConfigurationError, RecordingError
from knowledge.records.scene import ObjectSpec, RobotBase, Scene, Surface

_TOP_KEYS = {"scene", "gravity", "surfaces", "objects", "hands", "robot"}
_SURFACE_KEYS = {"name", "center", "normal", "size"}
_OBJECT_KEYS = {"class", "grasp"}
_ROBOT_KEYS = {"base", "yaw_deg"}

#: A scene name: it names files (``analyze --export``), so no path separator, no ``..``.
SCENE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
#: What :data:`SCENE_NAME` allows, as the error says it.
SCENE_NAME_RULE = "up to 100 letters, digits, '.', '_', '-', the first a letter or digit; no '/'"


def is_scene_name(name: str) -> bool:
    """Whether ``name`` is a valid scene name (:data:`SCENE_NAME`): safe as a file name."""
    return SCENE_NAME.fullmatch(name) is not None


def _plain(value: Any) -> str:
    """A YAML value for a message: numbers plainly (``6.32``), strings quoted, lists as ``[a, b]``."""
    if isinstance(value, bool) or value is None:
        return repr(value)
    if isinstance(value, Real):
        return str(value.item() if hasattr(value, "item") else value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_plain(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_plain(k)}: {_plain(v)}" for k, v in value.items()) + "}"
    return repr(value) if isinstance(value, str) else repr(str(value))


def _line(node: yaml.Node | None, path: tuple) -> int | None:
    """1-based line of the YAML node at ``path`` (keys and list indices), if found."""
    for key in path:
        if node is None:
            return None
        if isinstance(node, yaml.MappingNode):
            nxt = None
            for k, v in node.value:
                if k.value == key:
                    nxt = v
                    break
            node = nxt
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            node = node.value[key]
        else:
            return None
    return node.start_mark.line + 1 if node is not None else None


def _fmt(path: tuple) -> str:
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out


def _vector(value: Any, n: int) -> list[float] | None:
    if not isinstance(value, list | tuple) or len(value) != n:
        return None
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        return None
    if any(isinstance(v, bool) for v in value):
        return None
    return out


def _finite(values: list[float] | None) -> list[float] | None:
    return values if values is not None and all(math.isfinite(v) for v in values) else None


def parse_scene(data: Any, source: str = "<scene>", root: yaml.Node | None = None) -> Scene:
    """Build a Scene from parsed YAML data.

    Parameters
    ----------
    data : object
        Result of ``yaml.safe_load`` on a scene file.
    source : str
        File name for error messages.
    root : yaml.Node, optional
        The composed node tree, for line numbers.

    Raises
    ------
    RecordingError
        Naming the file, line and key path.
    """

    def fail(path: tuple, msg: str):
        raise RecordingError(f"{_fmt(path) or 'scene file'}: {msg}", source=source,
                             line=_line(root, path) if path else None)

    if not isinstance(data, dict):
        fail((), f"expected a mapping with at least 'scene:', got {type(data).__name__}")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        k = sorted(map(str, unknown))[0]
        fail((k,), f"unknown key; expected one of {', '.join(sorted(_TOP_KEYS))}")
    name = data.get("scene")
    if not isinstance(name, str | int) or isinstance(name, bool) or not str(name).strip():
        fail(("scene",) if "scene" in data else (), "required: the scene id (a non-empty string)")
    if not is_scene_name(str(name)):
        fail(("scene",), f"{str(name)!r} is not a valid scene name ({SCENE_NAME_RULE})")
    gravity = [0.0, 0.0, -1.0]
    if "gravity" in data:
        g = _vector(data["gravity"], 3)
        if g is None or not any(g):
            fail(("gravity",), f"expected 3 numbers, not all zero; got {_plain(data['gravity'])}")
        gravity = g
    surfaces = []
    raw_surfaces = data.get("surfaces") or []
    if not isinstance(raw_surfaces, list):
        fail(("surfaces",), "expected a list of surfaces")
    for i, s in enumerate(raw_surfaces):
        if not isinstance(s, dict):
            fail(("surfaces", i), "expected a mapping {name, center, normal, size}")
        unknown = set(s) - _SURFACE_KEYS
        if unknown:
            fail(("surfaces", i, sorted(map(str, unknown))[0]),
                 f"unknown key; expected {', '.join(sorted(_SURFACE_KEYS))}")
        sname = s.get("name", f"surface-{i}")
        center = _vector(s.get("center"), 3)
        if center is None:
            fail(("surfaces", i, "center"), f"required: 3 numbers in metres, got {_plain(s.get('center'))}")
        normal = _vector(s.get("normal", [0, 0, 1]), 3)
        if normal is None or not any(normal):
            fail(("surfaces", i, "normal"), f"expected a non-zero 3-vector, got {_plain(s.get('normal'))}")
        size = s.get("size")
        size_v = [float("inf")] * 2 if size is None else _vector(size, 2)
        if size_v is None or min(size_v) <= 0:
            fail(("surfaces", i, "size"), f"expected 2 positive numbers in metres, got {_plain(size)}")
        try:
            surfaces.append(Surface(str(sname), center, normal, size_v))
        except ConfigurationError as exc:
            fail(("surfaces", i), str(exc))
    objects = {}
    raw_objects = data.get("objects") or {}
    if not isinstance(raw_objects, dict):
        fail(("objects",), "expected a mapping of object name to {class, grasp}")
    for oname, spec in raw_objects.items():
        spec = spec or {}
        if not isinstance(spec, dict):
            fail(("objects", oname), "expected a mapping {class, grasp}")
        unknown = set(spec) - _OBJECT_KEYS
        if unknown:
            fail(("objects", oname, sorted(map(str, unknown))[0]), "unknown key; expected class, grasp")
        for key in ("class", "grasp"):
            if key in spec and spec[key] is not None and not isinstance(spec[key], str):
                fail(("objects", oname, key), f"expected a string, got {_plain(spec[key])}")
        objects[str(oname)] = ObjectSpec(spec.get("class"), spec.get("grasp"))
    hands = data.get("hands") or []
    if not isinstance(hands, list) or not all(isinstance(h, str) for h in hands):
        fail(("hands",), "expected a list of tracked hand names")
    overlap = set(hands) & set(objects)
    if overlap:
        fail(("hands",), f"{sorted(overlap)[0]!r} is listed both as a hand and as an object")
    robot = None
    if data.get("robot") is not None:
        raw = data["robot"]
        if not isinstance(raw, dict):
            fail(("robot",), f"expected a mapping {{base: [x, y, z], yaw_deg: θ}}, got {_plain(raw)}")
        unknown = set(raw) - _ROBOT_KEYS
        if unknown:
            fail(("robot", sorted(map(str, unknown))[0]),
                 f"unknown key; expected {', '.join(sorted(_ROBOT_KEYS))}")
        if "base" not in raw:
            fail(("robot",), "required: base, the robot base's position [x, y, z] in metres")
        base = _finite(_vector(raw["base"], 3))
        if base is None:
            fail(("robot", "base"), f"expected 3 finite numbers in metres, got {_plain(raw['base'])}")
        yaw = raw.get("yaw_deg", 0.0)
        if isinstance(yaw, bool) or not isinstance(yaw, Real) or not math.isfinite(float(yaw)):
            fail(("robot", "yaw_deg"), f"expected a finite number of degrees, got {_plain(yaw)}")
        robot = RobotBase(base, math.radians(float(yaw)))
    return Scene(name=str(name), gravity=gravity, surfaces=tuple(surfaces), objects=objects,
                 hands=tuple(hands), robot_base=robot)


def load_scene(path: str | Path) -> Scene:
    """Read a scene file.

    Raises
    ------
    RecordingError
        Missing file, YAML syntax error (with its line) or a bad field.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RecordingError(f"cannot read scene file: {exc.strerror or exc}", source=str(path)) from exc
    except UnicodeDecodeError as exc:
        raise RecordingError(f"not a UTF-8 text file (byte {exc.start}): expected a YAML scene file",
                             source=str(path)) from exc
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise RecordingError(f"invalid YAML: {getattr(exc, 'problem', None) or exc}", source=str(path),
                             line=mark.line + 1 if mark else None) from exc
    return parse_scene(data, str(path), root)


def scene_to_dict(scene: Scene) -> dict:
    """The scene file's content for a Scene (inverse of :func:`parse_scene`)."""
    out: dict[str, Any] = {"scene": scene.name, "gravity": [float(v) for v in scene.gravity]}
    if scene.surfaces:
        out["surfaces"] = [
            {"name": s.name, "center": [float(v) for v in s.center],
             "normal": [float(v) for v in s.normal], "size": [float(v) for v in s.size]}
            for s in scene.surfaces
        ]
    if scene.objects:
        out["objects"] = {
            k: {kk: vv for kk, vv in (("class", v.class_name), ("grasp", v.grasp)) if vv is not None}
            for k, v in scene.objects.items()
        }
    if scene.hands:
        out["hands"] = list(scene.hands)
    if scene.robot_base is not None:
        out["robot"] = scene.robot_base.to_dict()
    return out
