"""Recordings from robots: pose messages in ROS 1 and ROS 2 bags, read with ``rosbags``.

No ROS installation is needed. Inputs: ROS 1 ``.bag`` files, ROS 2 bag folders
(with ``metadata.yaml``) and single ROS 2 storage files (``.db3``, ``.mcap``).
Message definitions embedded in the bag are used; a bag without any falls back
to the built-in ROS 1 Noetic (``.bag``) or latest ROS 2 type store.

Pose carriers are found by message type, from each topic's definition:

======================================================  ===========================================
message type                                            body name
======================================================  ===========================================
``geometry_msgs/PoseStamped``,                          topic name without the leading ``/`` and
``geometry_msgs/PoseWithCovarianceStamped``             a trailing ``/pose`` (``/cup/pose`` ->
                                                        ``cup``, ``/robot/tool`` -> ``robot/tool``)
``geometry_msgs/TransformStamped``                      ``child_frame_id``
``tf2_msgs/TFMessage``, ``tf/tfMessage`` (``/tf``,      ``child_frame_id`` of each transform
``/tf_static``)
``nav_msgs/Odometry``                                   ``child_frame_id``, else as PoseStamped
any type with a sequence of elements that each hold     the element's name-like string field
a name-like string and a pose (motion-capture bridges,  (``name``, ``rigid_body_name``,
e.g. ``mocap4r2_msgs/RigidBodies``, or custom types)    ``body_name``, ``child_frame_id``, ...)
any other type holding a name-like string and a pose    that field, else as PoseStamped
======================================================  ===========================================

"A pose" is a field of type ``geometry_msgs/Pose``, ``PoseStamped``,
``PoseWithCovariance`` or ``Transform``. When an element has a boolean validity
flag (a ``bool`` field whose name contains ``valid``, or is ``tracked`` /
``is_tracked`` / ``tracking``), elements with the flag false are skipped as
issues. Frame ids have a leading ``/`` removed (ROS 1 tf style). Bodies of the
same name from several topics are merged.

Times are seconds: the ``std_msgs/Header`` stamp of the element, else of the
message, where there is one; else the time the bag recorded the message. Poses
are taken as published, in their header's frame; tf chains are not composed.
"""

from __future__ import annotations

import keyword
import logging
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Literal

import numpy as np

from knowledge.errors import RecordingError, TrajectoryError
from knowledge.formatting import plain, plural
from knowledge.trajectories.recording import Recording, RecordingIssue, TrackedBody
from knowledge.trajectories.trajectory import QUATERNION_NORM_TOLERANCE, Trajectory

logger = logging.getLogger(__name__)

#: File suffixes read as bags (a directory with ``metadata.yaml`` is one too).
BAG_SUFFIXES = (".bag", ".db3", ".mcap")

_HEADER = "std_msgs/msg/Header"
_POSE = "geometry_msgs/msg/Pose"
_POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
_POSE_COV = "geometry_msgs/msg/PoseWithCovariance"
_POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
_TRANSFORM = "geometry_msgs/msg/Transform"
_TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
_ODOMETRY = "nav_msgs/msg/Odometry"

#: Name-like string fields, most specific first.
_NAME_FIELDS = ("rigid_body_name", "body_name", "object_name", "child_frame_id", "name",
                "frame_id", "label", "id")
_VALID_NAMES = ("tracked", "is_tracked", "tracking", "is_tracking")

Values = tuple[float, float, float, float, float, float, float]


def _pose_values(pose) -> Values:
    """``(x, y, z, qx, qy, qz, qw)`` of a ``geometry_msgs/Pose``."""
    p, q = pose.position, pose.orientation
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def _transform_values(transform) -> Values:
    """``(x, y, z, qx, qy, qz, qw)`` of a ``geometry_msgs/Transform``."""
    p, q = transform.translation, transform.rotation
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


#: How to get the pose values out of a field of each pose-like type.
_POSE_GETTERS: dict[str, Callable[[object], Values]] = {
    _POSE: _pose_values,
    _POSE_STAMPED: lambda m: _pose_values(m.pose),
    _POSE_COV: lambda m: _pose_values(m.pose),
    _TRANSFORM: _transform_values,
}


def _attr(name: str) -> str:
    """Python attribute of a message field (rosbags appends ``_`` to keywords)."""
    return f"{name}_" if keyword.iskeyword(name) else name


def _stamp(header) -> float:
    """A ``std_msgs/Header`` stamp in seconds."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def topic_body_name(topic: str) -> str:
    """Body name for a topic-named carrier (``PoseStamped`` and the like).

    ``"/cup/pose"`` -> ``"cup"``; ``"/robot/tool"`` -> ``"robot/tool"``;
    ``"/pose"`` -> ``"pose"``.
    """
    name = topic.strip("/")
    if name.endswith("/pose"):
        name = name[: -len("/pose")]
    return name or topic.strip("/") or topic


@dataclass(frozen=True)
class _Element:
    """Where a named pose sits in one message (or sequence element) type."""

    pose_field: str  #: empty: the item itself is the pose
    pose_getter: Callable[[object], Values]
    name_field: str | None = None
    valid_field: str | None = None
    header_field: str | None = None


@dataclass(frozen=True)
class _Carrier:
    """How to pull ``(name, stamp, values, valid)`` samples out of one topic's messages."""

    topic: str
    msgtype: str
    element: _Element
    header_field: str | None = None
    list_fields: tuple[str, ...] = ()  #: empty: the message itself is the element
    fallback_name: str | None = None  #: used when the element has no (or an empty) name

    def samples(self, msg) -> Iterator[tuple[str, float | None, Values, bool, str]]:
        """Yield ``(name, header stamp s or None, values, valid, flag field)`` per body."""
        top = None
        if self.header_field is not None:
            top = _stamp(getattr(msg, self.header_field))
        elements = [msg] if not self.list_fields else [
            e for f in self.list_fields for e in getattr(msg, f)]
        el = self.element
        for item in elements:
            name = getattr(item, el.name_field).strip().lstrip("/") if el.name_field else ""
            if not name:
                name = self.fallback_name or ""
            stamp = _stamp(getattr(item, el.header_field)) if el.header_field else top
            valid = bool(getattr(item, el.valid_field)) if el.valid_field else True
            pose = getattr(item, el.pose_field) if el.pose_field else item
            yield name, stamp, el.pose_getter(pose), valid, el.valid_field or ""


def _fields(fielddefs: dict, typename: str) -> list[tuple[str, tuple]]:
    """The ``(name, descriptor)`` fields of a type, or ``[]`` if unknown."""
    entry = fielddefs.get(typename)
    return list(entry[1]) if entry else []


def _element_plan(fielddefs: dict, typename: str) -> _Element | None:
    """Find a pose field (and name, validity and header fields) in ``typename``."""
    from rosbags.interfaces import Nodetype

    pose = name = valid = header = None
    strings: list[str] = []
    for fname, desc in _fields(fielddefs, typename):
        kind, ref = desc
        if kind == Nodetype.NAME:
            if ref in _POSE_GETTERS and pose is None:
                pose = (fname, ref)
            elif ref == _HEADER and header is None:
                header = fname
        elif kind == Nodetype.BASE:
            base = ref[0]
            if base in ("string", "wstring"):
                strings.append(fname)
            elif base == "bool" and valid is None and (
                    "valid" in fname.lower() or fname.lower() in _VALID_NAMES):
                valid = fname
    if pose is None:
        return None
    lowered = {s.lower(): s for s in strings}
    name = next((lowered[n] for n in _NAME_FIELDS if n in lowered), None)
    if name is None:
        name = next((s for s in strings if "name" in s.lower()), strings[0] if strings else None)
    return _Element(pose_field=_attr(pose[0]), pose_getter=_POSE_GETTERS[pose[1]],
                    name_field=None if name is None else _attr(name),
                    valid_field=None if valid is None else _attr(valid),
                    header_field=None if header is None else _attr(header))


def plan_carrier(fielddefs: dict, topic: str, msgtype: str) -> _Carrier | None:
    """Decide how to read poses from a topic, from its message definition.

    Parameters
    ----------
    fielddefs : dict
        ``rosbags`` type store field definitions (``Typestore.fielddefs``).
    topic : str
        Topic name.
    msgtype : str
        Normalised message type, e.g. ``"geometry_msgs/msg/PoseStamped"``.

    Returns
    -------
    _Carrier or None
        ``None`` when the type carries no pose.
    """
    from rosbags.interfaces import Nodetype

    by_topic = topic_body_name(topic)
    if msgtype in _POSE_GETTERS:  # a bare Pose / Transform / ...: no name, no header
        getter = _POSE_GETTERS[msgtype]
        if msgtype == _POSE_STAMPED:
            return _Carrier(topic, msgtype, _Element("pose", _pose_values), header_field="header",
                            fallback_name=by_topic)
        return _Carrier(topic, msgtype, _Element("", getter), fallback_name=by_topic)
    if msgtype == _POSE_COV_STAMPED:
        return _Carrier(topic, msgtype, _Element("pose", _POSE_GETTERS[_POSE_COV]),
                        header_field="header", fallback_name=by_topic)
    if msgtype == _TRANSFORM_STAMPED:
        return _Carrier(topic, msgtype, _Element("transform", _transform_values, "child_frame_id"),
                        header_field="header")
    if msgtype == _ODOMETRY:
        return _Carrier(topic, msgtype,
                        _Element("pose", _POSE_GETTERS[_POSE_COV], "child_frame_id"),
                        header_field="header", fallback_name=by_topic)
    fields = _fields(fielddefs, msgtype)
    header = next((f for f, (k, r) in fields if k == Nodetype.NAME and r == _HEADER), None)
    header = None if header is None else _attr(header)
    lists: list[str] = []
    element: _Element | None = None
    for fname, (kind, ref) in fields:
        if kind in (Nodetype.SEQUENCE, Nodetype.ARRAY):
            (inner_kind, inner), _bound = ref
            if inner_kind != Nodetype.NAME:
                continue
            plan = _element_plan(fielddefs, inner)
            if plan is not None and plan.name_field is not None:
                if element is None or plan == element:
                    element = plan
                    lists.append(_attr(fname))
    if element is not None:
        return _Carrier(topic, msgtype, element, header_field=header, list_fields=tuple(lists))
    single = _element_plan(fielddefs, msgtype)
    if single is not None:
        # The message is one named pose; its own header is the element header.
        return _Carrier(topic, msgtype, single, header_field=None, fallback_name=by_topic)
    return None


@dataclass
class _Buffer:
    """Samples of one body as they come out of the bag."""

    t: list[float] = field(default_factory=list)
    values: list[Values] = field(default_factory=list)
    origin: list[tuple[str, int]] = field(default_factory=list)  #: (topic, message index)


class _Issues:
    """Collect skipped records; raise at the first one in strict mode."""

    def __init__(self, source: str, strict: bool):
        self.source = source
        self.strict = strict
        self.items: list[RecordingIssue] = []

    def add(self, topic: str, reason: str) -> None:
        where = f"{self.source}:{topic}"
        if self.strict:
            raise RecordingError(reason, source=where)
        self.items.append(RecordingIssue(where, None, reason))


def _describe(exc: BaseException) -> str:
    """One line naming a rosbags exception."""
    text = str(exc).strip() or repr(exc)
    return f"{type(exc).__name__}: {text}"


def _open_reader(path: Path, source: str):
    """Open an ``AnyReader`` on ``path``; wrap every failure as RecordingError."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    default = get_typestore(Stores.ROS1_NOETIC if path.suffix == ".bag" else Stores.LATEST)
    try:
        reader = AnyReader([path], default_typestore=default)
        reader.open()
    except Exception as exc:  # rosbags raises many kinds; none may escape raw
        raise RecordingError(f"cannot read bag ({_describe(exc)})", source=source) from None
    _complete_types(reader, default)
    return reader


def _complete_types(reader, default) -> None:
    """Register built-in definitions for connections whose bag carries none.

    ``AnyReader`` uses the embedded definitions only, if any connection has one;
    a bag mixing connections with and without them would leave the latter
    undecodable.
    """
    from rosbags.interfaces import Nodetype

    have = reader.typestore.fielddefs
    missing: dict = {}

    def need(name: str) -> None:
        if name in have or name in missing or name not in default.fielddefs:
            return
        missing[name] = default.fielddefs[name]
        for _f, (kind, ref) in default.fielddefs[name][1]:
            if kind == Nodetype.NAME:
                need(ref)
            elif kind in (Nodetype.SEQUENCE, Nodetype.ARRAY) and ref[0][0] == Nodetype.NAME:
                need(ref[0][1])

    for connection in reader.connections:
        need(connection.msgtype)
    if missing:
        try:
            reader.typestore.register(missing)
        except Exception as exc:  # conflicting definitions: leave those types undecodable
            logger.warning("could not add built-in definitions for %s: %s", sorted(missing),
                           _describe(exc))


def _wanted(topics: str | Iterable[str] | None) -> set[str] | None:
    """Requested topic names, each with and without the leading slash."""
    if topics is None:
        return None
    names = [topics] if isinstance(topics, str) else list(topics)
    return {n for t in names for n in (t, "/" + t.lstrip("/"))}


def read_rosbag(path: str | PathLike[str], *, topics: str | Iterable[str] | None = None,
                strict: bool = False,
                time_source: Literal["header", "bag"] = "header") -> Recording:
    """Read the tracked bodies of a ROS 1 or ROS 2 bag.

    Parameters
    ----------
    path : str or path-like
        A ``.bag`` file, a ROS 2 bag folder, or a ``.db3`` / ``.mcap`` file.
    topics : str or iterable of str, optional
        Read only these topics (leading ``/`` optional); default every topic
        that carries poses (see the module docstring for the supported types
        and how body names are made).
    strict : bool
        If true, the first skipped sample makes the read fail.
    time_source : {"header", "bag"}
        ``"header"`` (default): the header stamp where the message has one,
        else the bag's record time; ``"bag"``: always the record time.

    Returns
    -------
    Recording
        ``source=str(path)``; one :class:`TrackedBody` per body name, in order
        of first appearance, with ``t`` (T,) s sorted, ``position`` (T, 3) m,
        ``orientation`` (T, 4) xyzw, ``grasped=None``; ``issues`` name
        ``"<path>:<topic>"`` and the message index within the topic.

    Raises
    ------
    RecordingError
        Missing, unsupported or corrupt bag; unknown requested topic; no pose
        carrier (the message names the types found); no valid sample; or, in
        strict mode, any skipped sample.

    Notes
    -----
    Skipped as issues: messages that cannot be decoded; bodies flagged invalid;
    empty names; non-finite values; zero quaternions or quaternions whose norm
    is more than :data:`knowledge.trajectories.trajectory.QUATERNION_NORM_TOLERANCE` from 1
    (near-unit ones are normalised); after sorting each body's samples by time
    (stable, so the first-recorded wins), samples repeating the previous time;
    bodies left with fewer than two samples.
    """
    if time_source not in ("header", "bag"):
        raise RecordingError(f"time_source must be 'header' or 'bag', got {time_source!r}",
                             source=str(path))
    source = str(path)
    bag = Path(path)
    if not bag.exists():
        raise RecordingError("no such file or directory", source=source)
    if bag.is_dir():
        if not (bag / "metadata.yaml").is_file():
            raise RecordingError("directory is not a ROS 2 bag: expected a metadata.yaml in it",
                                 source=source)
    elif bag.suffix.lower() not in BAG_SUFFIXES:
        raise RecordingError(f"unsupported bag file suffix {bag.suffix!r}; expected one of "
                             f"{', '.join(BAG_SUFFIXES)} or a ROS 2 bag folder", source=source)

    issues = _Issues(source, strict)
    buffers: dict[str, _Buffer] = {}
    reader = _open_reader(bag, source)
    try:
        carriers, selected = _select(reader, source, _wanted(topics))
        counts: dict[tuple[str, str], int] = {}
        use_header = time_source == "header"
        try:
            for connection, bag_ns, raw in reader.messages(connections=selected):
                key = (connection.topic, connection.msgtype)
                carrier = carriers[key]
                index = counts.get(key, 0)
                counts[key] = index + 1
                bag_t = bag_ns * 1e-9
                try:
                    msg = reader.deserialize(raw, connection.msgtype)
                    samples = list(carrier.samples(msg))
                except Exception as exc:
                    issues.add(connection.topic, f"message {index} (bag time {bag_t:.9f} s) "
                                                 f"could not be decoded: {_describe(exc)}")
                    continue
                for name, stamp, values, valid, flag in samples:
                    if not name:
                        issues.add(connection.topic, f"message {index}: a body with an empty "
                                                     "name; expected a body name")
                        continue
                    if not valid:
                        issues.add(connection.topic, f"message {index}: body {name!r} is "
                                                     f"flagged invalid ({flag} = false)")
                        continue
                    buffer = buffers.get(name)
                    if buffer is None:
                        buffer = buffers[name] = _Buffer()
                    buffer.t.append(stamp if use_header and stamp is not None else bag_t)
                    buffer.values.append(values)
                    buffer.origin.append((connection.topic, index))
        except RecordingError:
            raise
        except Exception as exc:
            raise RecordingError(f"bag is corrupt; reading its messages failed "
                                 f"({_describe(exc)})", source=source) from None
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001 - closing a broken reader must not mask the error
            logger.debug("closing %s failed", source, exc_info=True)

    bodies: dict[str, TrackedBody] = {}
    for name, buffer in buffers.items():
        body = _finish(name, buffer, issues, source)
        if body is not None:
            bodies[name] = body
    if not bodies:
        first = f"; first problem: {issues.items[0]}" if issues.items else ""
        raise RecordingError(
            f"no valid pose samples on topics {', '.join(sorted({c.topic for c in selected}))}"
            f"{first}", source=source)
    if issues.items:
        n = len(issues.items)
        logger.warning("%s: skipped %s (first: %s)", source, plural(n, "sample"),
                       issues.items[0])
    return Recording(source=source, bodies=bodies, issues=issues.items)


def _select(reader, source: str, wanted: set[str] | None):
    """Pick the pose-carrying connections; explain what is missing."""
    connections = list(reader.connections)
    if not connections:
        raise RecordingError("bag contains no topics", source=source)
    if wanted is not None:
        present = {c.topic for c in connections}
        unknown = sorted(t for t in wanted if t.startswith("/") and t not in present
                         and t.lstrip("/") not in present)
        if unknown:
            raise RecordingError(
                f"requested topic(s) {', '.join(unknown)} not in the bag; it has "
                f"{', '.join(sorted(present))}", source=source)
        connections = [c for c in connections if c.topic in wanted]
    carriers: dict[tuple[str, str], _Carrier] = {}
    selected = []
    rejected: dict[str, str] = {}
    for connection in connections:
        key = (connection.topic, connection.msgtype)
        carrier = carriers.get(key) or plan_carrier(reader.typestore.fielddefs,
                                                    connection.topic, connection.msgtype)
        if carrier is None:
            rejected[connection.topic] = connection.msgtype
            continue
        carriers[key] = carrier
        selected.append(connection)
    if not selected:
        found = ", ".join(f"{t} ({m})" for t, m in sorted(rejected.items()))
        raise RecordingError(
            "no supported pose carrier (expected geometry_msgs/PoseStamped, TransformStamped, "
            "tf2_msgs/TFMessage, nav_msgs/Odometry or a list of named geometry_msgs/Pose); "
            f"found {found}", source=source)
    if rejected:
        logger.info("%s: ignoring topics without poses: %s", source, sorted(rejected))
    return carriers, selected


def _finish(name: str, buffer: _Buffer, issues: _Issues, source: str) -> TrackedBody | None:
    """Check, sort and de-duplicate one body's samples.

    Returns
    -------
    TrackedBody or None
        ``None`` when fewer than two valid samples remain.
    """
    t = np.asarray(buffer.t, dtype=float)
    values = np.asarray(buffer.values, dtype=float).reshape(-1, 7)
    keep = np.isfinite(t) & np.isfinite(values).all(axis=1)
    with np.errstate(invalid="ignore"):
        norm = np.linalg.norm(values[:, 3:], axis=1)
    for i in np.flatnonzero(~keep):
        topic, index = buffer.origin[i]
        issues.add(topic, f"message {index}: body {name!r} has a non-finite time or pose "
                          f"(t={plain(t[i])}, pose={values[i].tolist()})")
    bad_q = keep & (np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE)
    for i in np.flatnonzero(bad_q):
        topic, index = buffer.origin[i]
        kind = "zero quaternion" if norm[i] == 0 else f"quaternion of norm {norm[i]:.6g}"
        issues.add(topic, f"message {index}: body {name!r} has a {kind}; expected a unit "
                          f"quaternion (norm within {QUATERNION_NORM_TOLERANCE} of 1)")
    rows = np.flatnonzero(keep & ~bad_q)
    rows = rows[np.argsort(t[rows], kind="stable")]
    if len(rows) > 1:
        repeat = np.flatnonzero(np.diff(t[rows]) <= 0) + 1
        for j in repeat:
            topic, index = buffer.origin[rows[j]]
            issues.add(topic, f"message {index}: body {name!r} repeats time "
                              f"t={plain(t[rows[j]])}; expected strictly increasing times "
                              "per body")
        rows = np.delete(rows, repeat)
    if len(rows) < 2:
        topic = buffer.origin[0][0]
        count = plural(len(rows), "valid sample")
        issues.add(topic, f"body {name!r} has {count}; a trajectory needs at least 2, so the "
                          "body is dropped")
        return None
    try:
        trajectory = Trajectory(t[rows], values[rows, :3], values[rows, 3:], name=name)
    except TrajectoryError as exc:  # pragma: no cover - rows were checked above
        raise RecordingError(str(exc), source=source) from None
    return TrackedBody(name, trajectory, None)


__all__ = ["read_rosbag", "plan_carrier", "topic_body_name", "BAG_SUFFIXES"]
