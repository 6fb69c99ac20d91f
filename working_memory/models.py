"""Relational schema of the Working Memory (SQLAlchemy 2.0 typed ORM).

One row of :class:`Scene` owns everything learned in that scene: its support
surfaces, the objects seen in it, the recordings replayed into it, the actions
found in them, the Location Areas and Functionality Map edges, the surprises, the
hypotheses they opened and an append-only log of :class:`Revision` rows. Every child table references
``scenes.id`` with ``ON DELETE CASCADE``, so deleting a scene deletes its knowledge.

Storage rules
-------------
* Nothing is pickled. Structured values are ``JSON`` columns (plain lists, dicts,
  numbers and strings); numeric arrays are ``LargeBinary`` columns holding
  little-endian IEEE floats, see :func:`encode_trajectory` and
  :func:`decode_trajectory`.
* Constraint and index names follow :data:`NAMING_CONVENTION`, so Alembic can
  address them (batch mode on SQLite needs named constraints).
* Opaque JSON records (``Scene.state``, ``SceneObject.container``,
  ``AreaRow.data``, ``EdgeRow.data``) belong to the learning core; this module
  only stores them.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

import numpy as np
from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
    event,
    false,
    func,
    text,
    true,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, Mapper, mapped_column, object_session

from working_memory.engine import StoreError

__all__ = [
    "NAMING_CONVENTION",
    "Action",
    "AreaRow",
    "Base",
    "EdgeRow",
    "Recording",
    "Revision",
    "Scene",
    "SceneObject",
    "SurpriseRow",
    "Surface",
    "decode_trajectory",
    "encode_trajectory",
]

NAMING_CONVENTION: dict[str, str] = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}
"""Names of constraints and indexes (Alembic batch mode on SQLite needs them)."""

#: A JSON column whose Python ``None`` is stored as SQL ``NULL`` (not JSON ``null``).
NullableJSON = JSON(none_as_null=True)

_EMPTY_JSON_OBJECT = text("'{}'")


class Base(DeclarativeBase):
    """Declarative base of every Working Memory table."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)


def _scene_fk() -> Mapped[int]:
    """``scene_id`` column: not null, cascades the deletion of its scene."""
    return mapped_column(ForeignKey("scenes.id", ondelete="CASCADE"), nullable=False)


def _json_object() -> Mapped[dict[str, Any]]:
    """Not-null JSON column defaulting to the empty object ``{}``."""
    return mapped_column(JSON, nullable=False, default=dict, server_default=_EMPTY_JSON_OBJECT)


def _active() -> Mapped[bool]:
    """Not-null flag defaulting to true: the row is part of the scene's knowledge at its head."""
    return mapped_column(Boolean, nullable=False, default=True, server_default=true())


def _count(default: int = 0) -> Mapped[int]:
    """Not-null integer counter defaulting to ``default``."""
    return mapped_column(
        Integer, nullable=False, default=default, server_default=text(str(default))
    )


class Scene(Base):
    """A scene: the unit of knowledge (one kitchen, one workbench).

    ``revision`` is the scene's head revision number (the ``number`` of its newest
    :class:`Revision`); ``state`` is the scene-level learned state kept by the
    learning core.
    """

    __tablename__ = "scenes"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True, nullable=False)
    gravity: Mapped[list[float] | None] = mapped_column(NullableJSON)
    #: The scene file's ``robot:`` (``{"base": [x, y, z], "yaw_deg": θ}``), or ``None``:
    #: the simulation's default placement (migration 0004).
    robot_base: Mapped[dict[str, Any] | None] = mapped_column(NullableJSON)
    preset: Mapped[str] = mapped_column(
        String(50), nullable=False, default="default", server_default="default"
    )
    revision: Mapped[int] = _count()
    n_actions: Mapped[int] = _count()
    state: Mapped[dict[str, Any]] = _json_object()
    created_at: Mapped[dt.datetime] = mapped_column(
        DateTime(timezone=True), nullable=False, server_default=func.now()
    )
    updated_at: Mapped[dt.datetime] = mapped_column(
        DateTime(timezone=True), nullable=False, server_default=func.now(), onupdate=func.now()
    )

    def __repr__(self) -> str:
        return f"Scene(id={self.id!r}, name={self.name!r}, revision={self.revision!r})"


class Surface(Base):
    """A support surface of a scene (table top, shelf board), as given by the scene file."""

    __tablename__ = "surfaces"
    __table_args__ = (UniqueConstraint("scene_id", "name"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = _scene_fk()
    name: Mapped[str] = mapped_column(String(200), nullable=False)
    center: Mapped[list[float] | None] = mapped_column(NullableJSON)
    normal: Mapped[list[float] | None] = mapped_column(NullableJSON)
    size: Mapped[list[float] | None] = mapped_column(NullableJSON)


class SceneObject(Base):
    """An object of a scene in one state, with its Object Container as a JSON record.

    ``active`` is false for an object a revert took out of the knowledge (it was
    registered after the revision reverted to); the row stays for its actions.
    """

    __tablename__ = "objects"
    __table_args__ = (UniqueConstraint("scene_id", "name"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = _scene_fk()
    name: Mapped[str] = mapped_column(String(200), nullable=False)
    class_name: Mapped[str | None] = mapped_column(String(100))
    state: Mapped[str] = mapped_column(
        String(50), nullable=False, default="default", server_default="default"
    )
    grasp: Mapped[str | None] = mapped_column(String(100))
    container: Mapped[dict[str, Any]] = _json_object()
    n_actions: Mapped[int] = _count()
    registered_revision: Mapped[int] = _count()
    active: Mapped[bool] = _active()  # migration 0003


class Recording(Base):
    """A recording replayed into a scene, identified by the sha256 of its content.

    ``actions_done`` counts the actions already stored, so an interrupted replay
    resumes where it stopped; ``complete`` is set once all ``n_actions`` are stored.
    """

    __tablename__ = "recordings"
    __table_args__ = (UniqueConstraint("scene_id", "digest"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = _scene_fk()
    digest: Mapped[str] = mapped_column(String(64), nullable=False)
    source: Mapped[str | None] = mapped_column(String(1000))
    format: Mapped[str | None] = mapped_column(String(20))
    t_start: Mapped[float | None] = mapped_column(Float)
    t_end: Mapped[float | None] = mapped_column(Float)
    n_actions: Mapped[int | None] = mapped_column(Integer)
    actions_done: Mapped[int] = _count()
    complete: Mapped[bool] = mapped_column(
        Boolean, nullable=False, default=False, server_default=false()
    )
    created_at: Mapped[dt.datetime] = mapped_column(
        DateTime(timezone=True), nullable=False, server_default=func.now()
    )
    completed_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))


class Action(Base):
    """One action (pick-up to put-down) of one object, with its trajectory.

    The trajectory is stored as two little-endian float arrays:
    ``trajectory_t`` (float64, shape ``(T,)``, seconds) and ``trajectory_pose``
    (float32, shape ``(T, 7)``: x, y, z in metres, then qx, qy, qz, qw; world
    frame). Use :func:`encode_trajectory` / :func:`decode_trajectory`.

    ``active`` is false for an action a revert took out of the knowledge (it was
    learned after the revision reverted to); the row stays, as history.
    """

    __tablename__ = "actions"
    __table_args__ = (
        UniqueConstraint("recording_id", "index"),
        Index(None, "scene_id", "object_id"),
        Index(None, "scene_id", "start_area"),  # migration 0002: a split reads an area's actions
        Index(None, "scene_id", "end_area"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = _scene_fk()
    recording_id: Mapped[int] = mapped_column(ForeignKey("recordings.id"), nullable=False)
    object_id: Mapped[int] = mapped_column(ForeignKey("objects.id"), nullable=False)
    index: Mapped[int] = mapped_column(Integer, nullable=False)
    t_start: Mapped[float | None] = mapped_column(Float)
    t_end: Mapped[float | None] = mapped_column(Float)
    start_area: Mapped[str | None] = mapped_column(String(20))
    end_area: Mapped[str | None] = mapped_column(String(20))
    mode: Mapped[str | None] = mapped_column(String(10))
    path: Mapped[str | None] = mapped_column(String(12))
    rotation: Mapped[bool | None] = mapped_column(Boolean)
    max_acceleration: Mapped[float | None] = mapped_column(Float)
    acceleration_class: Mapped[int | None] = mapped_column(Integer)
    pickup_speed: Mapped[float | None] = mapped_column(Float)
    grasp: Mapped[str | None] = mapped_column(String(100))
    start_position: Mapped[list[float] | None] = mapped_column(NullableJSON)
    end_position: Mapped[list[float] | None] = mapped_column(NullableJSON)
    n_samples: Mapped[int | None] = mapped_column(Integer)
    trajectory_t: Mapped[bytes | None] = mapped_column(LargeBinary)
    trajectory_pose: Mapped[bytes | None] = mapped_column(LargeBinary)
    revision: Mapped[int] = mapped_column(Integer, nullable=False)
    active: Mapped[bool] = _active()  # migration 0003


class AreaRow(Base):
    """A Location Area of a scene (label such as ``"LA3"``) and its clustering state.

    Retired areas (fused into another or split) keep their row with
    ``active = False``, ``retired_revision`` and, for a fusion, ``merged_into``.
    """

    __tablename__ = "location_areas"
    __table_args__ = (UniqueConstraint("scene_id", "label"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = _scene_fk()
    label: Mapped[str] = mapped_column(String(20), nullable=False)
    center: Mapped[list[float] | None] = mapped_column(NullableJSON)
    covariance: Mapped[list[list[float]] | None] = mapped_column(NullableJSON)
    radius: Mapped[float | None] = mapped_column(Float)
    count: Mapped[int | None] = mapped_column(Integer)
    data: Mapped[dict[str, Any]] = _json_object()
    active: Mapped[bool] = _active()
    created_revision: Mapped[int | None] = mapped_column(Integer)
    retired_revision: Mapped[int | None] = mapped_column(Integer)
    merged_into: Mapped[str | None] = mapped_column(String(20))


class EdgeRow(Base):
    """A Functionality Map edge ``source -> target`` for one ``object|grasp`` key.

    The counters mirror the edge's summary for SQL queries; ``data`` holds the
    full edge attribute record.
    """

    __tablename__ = "map_edges"
    __table_args__ = (UniqueConstraint("scene_id", "source", "target", "key"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = _scene_fk()
    source: Mapped[str] = mapped_column(String(20), nullable=False)
    target: Mapped[str] = mapped_column(String(20), nullable=False)
    key: Mapped[str] = mapped_column(String(320), nullable=False)
    object: Mapped[str] = mapped_column(String(200), nullable=False)
    grasp: Mapped[str | None] = mapped_column(String(100))
    count: Mapped[int] = _count()
    mode_lift: Mapped[int] = _count()
    mode_push: Mapped[int] = _count()
    path_constrained: Mapped[int] = _count()
    path_arbitrary: Mapped[int] = _count()
    rotation_true: Mapped[int] = _count()
    rotation_false: Mapped[int] = _count()
    data: Mapped[dict[str, Any]] = _json_object()


class Revision(Base):
    """One entry of a scene's append-only change log.

    ``number`` counts up from 1 within a scene; ``kind`` is one of
    :data:`knowledge.maps.revisions.REVISION_KINDS` (``"action"``,
    ``"object_registered"``, ``"area_created"``, ``"area_fused"``,
    ``"area_split"``, ``"hypothesis_confirmed"``, ``"reverted"``). ``action_id``
    is the action whose learning step wrote it (``None`` for a registration or
    a revert; ``docs/revisions.md``). Updating or deleting a revision through the ORM raises
    :class:`~working_memory.engine.StoreError`.
    """

    __tablename__ = "revisions"
    __table_args__ = (UniqueConstraint("scene_id", "number"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = _scene_fk()
    number: Mapped[int] = mapped_column(Integer, nullable=False)
    kind: Mapped[str] = mapped_column(String(40), nullable=False)  # REVISION_KINDS
    reason: Mapped[str | None] = mapped_column(Text)
    action_id: Mapped[int | None] = mapped_column(ForeignKey("actions.id"), index=True)
    changes: Mapped[dict[str, Any]] = _json_object()
    created_at: Mapped[dt.datetime] = mapped_column(
        DateTime(timezone=True), nullable=False, server_default=func.now()
    )


class SurpriseRow(Base):
    """A surprise event raised by an action (an observation the knowledge did not predict).

    ``revision`` is the action's; ``details`` holds ``expected`` (the predictive
    distribution) and ``observed``; ``hypothesis`` the id of the hypothesis the
    surprise opened or supports (migration 0003, as ``object``).
    """

    __tablename__ = "surprises"
    __table_args__ = (Index(None, "scene_id", "action_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = _scene_fk()
    action_id: Mapped[int] = mapped_column(ForeignKey("actions.id"), nullable=False)
    revision: Mapped[int | None] = mapped_column(Integer)
    kind: Mapped[str | None] = mapped_column(String(40))
    score: Mapped[float | None] = mapped_column(Float)
    details: Mapped[dict[str, Any] | None] = mapped_column(NullableJSON)
    object: Mapped[str | None] = mapped_column(String(200))
    hypothesis: Mapped[str | None] = mapped_column(String(20))


class HypothesisRow(Base):
    """A hypothesis of a scene (``hid`` ``"H1"``, ...) in its current status (migration 0003).

    ``revision`` is the revision of its last status change (the action's for
    ``open`` and ``refuted``, the ``hypothesis_confirmed`` revision for
    ``confirmed``); ``data`` is :meth:`knowledge.surprise.events.Hypothesis.to_dict`.
    """

    __tablename__ = "hypotheses"
    __table_args__ = (UniqueConstraint("scene_id", "hid"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = _scene_fk()
    hid: Mapped[str] = mapped_column(String(20), nullable=False)
    object: Mapped[str] = mapped_column(String(200), nullable=False)
    kind: Mapped[str] = mapped_column(String(40), nullable=False)
    property: Mapped[str | None] = mapped_column(String(40))
    from_value: Mapped[str | None] = mapped_column(String(200))
    to_value: Mapped[str | None] = mapped_column(String(200))
    status: Mapped[str] = mapped_column(String(20), nullable=False)
    opened_revision: Mapped[int | None] = mapped_column(Integer)
    revision: Mapped[int | None] = mapped_column(Integer)
    data: Mapped[dict[str, Any]] = _json_object()


@event.listens_for(Revision, "before_update")
def _refuse_revision_update(mapper: Mapper[Any], connection: Any, target: Revision) -> None:
    """Revisions are append-only: refuse an ORM UPDATE that would change a column."""
    session = object_session(target)
    if session is not None and not session.is_modified(target, include_collections=False):
        return  # marked dirty without a net change: nothing would be written
    raise StoreError(
        f"revisions are append-only: revision {target.number} of scene {target.scene_id} "
        "cannot be changed; record a new revision instead"
    )


@event.listens_for(Revision, "before_delete")
def _refuse_revision_delete(mapper: Mapper[Any], connection: Any, target: Revision) -> None:
    """Revisions are append-only: refuse an ORM DELETE (deleting the scene removes them)."""
    raise StoreError(
        f"revisions are append-only: revision {target.number} of scene {target.scene_id} "
        "cannot be deleted; delete the whole scene to drop its history"
    )


def encode_trajectory(
    t: np.ndarray, position: np.ndarray, orientation: np.ndarray
) -> tuple[bytes, bytes]:
    """Encode a trajectory for :attr:`Action.trajectory_t` and :attr:`Action.trajectory_pose`.

    Parameters
    ----------
    t : numpy.ndarray, shape (T,)
        Sample times in seconds; stored as float64 (exact).
    position : numpy.ndarray, shape (T, 3)
        x, y, z in metres, world frame; stored as float32.
    orientation : numpy.ndarray, shape (T, 4)
        Unit quaternions qx, qy, qz, qw, world frame; stored as float32.

    Returns
    -------
    t_bytes : bytes
        ``8 T`` bytes, little-endian float64.
    pose_bytes : bytes
        ``28 T`` bytes, little-endian float32, row-major ``(T, 7)``.

    Raises
    ------
    ValueError
        If the shapes are not ``(T,)``, ``(T, 3)`` and ``(T, 4)`` with one ``T``.
    """
    t = np.asarray(t, dtype=float)
    position = np.asarray(position, dtype=float)
    orientation = np.asarray(orientation, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"trajectory times must have shape (T,), got {t.shape}")
    n = t.shape[0]
    if position.shape != (n, 3):
        raise ValueError(f"positions must have shape ({n}, 3) to match the times, got {position.shape}")
    if orientation.shape != (n, 4):
        raise ValueError(
            f"orientations must have shape ({n}, 4) to match the times, got {orientation.shape}"
        )
    pose = np.concatenate([position, orientation], axis=1)
    return t.astype("<f8").tobytes(), np.ascontiguousarray(pose.astype("<f4")).tobytes()


def decode_trajectory(
    t_bytes: bytes, pose_bytes: bytes
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode what :func:`encode_trajectory` produced.

    Parameters
    ----------
    t_bytes : bytes
        Little-endian float64 sample times.
    pose_bytes : bytes
        Little-endian float32 poses, ``(T, 7)`` row-major.

    Returns
    -------
    t : numpy.ndarray, shape (T,), float64
    position : numpy.ndarray, shape (T, 3), float64
    orientation : numpy.ndarray, shape (T, 4), float64
        Fresh writable arrays in native byte order.

    Raises
    ------
    ValueError
        If a byte string is not a whole number of samples or the two disagree on ``T``.
    """
    if len(t_bytes) % 8:
        raise ValueError(f"trajectory times: {len(t_bytes)} bytes is not a whole number of float64")
    if len(pose_bytes) % 28:
        raise ValueError(
            f"trajectory poses: {len(pose_bytes)} bytes is not a whole number of 7-float32 samples"
        )
    t = np.frombuffer(t_bytes, dtype="<f8").astype(np.float64)
    pose = np.frombuffer(pose_bytes, dtype="<f4").reshape(-1, 7).astype(np.float64)
    if pose.shape[0] != t.shape[0]:
        raise ValueError(
            f"trajectory has {t.shape[0]} sample times but {pose.shape[0]} poses"
        )
    return t, pose[:, :3].copy(), pose[:, 3:].copy()
