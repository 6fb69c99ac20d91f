"""Initial Working Memory schema.

Revision ID: 0001
Revises:
Create Date: 2026-12-12

Generated with ``alembic revision --autogenerate`` and reviewed by hand: server
defaults are written in dialect-neutral form (``sa.false()``, ``sa.func.now()``)
so the same migration creates the schema on SQLite and PostgreSQL.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

# revision identifiers, used by Alembic.
revision: str = "0001"
down_revision: str | Sequence[str] | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_JSON_NULL = sa.JSON(none_as_null=True)
_EMPTY = sa.text("'{}'")
_ZERO = sa.text("0")


def _id() -> sa.Column:
    return sa.Column("id", sa.Integer(), nullable=False)


def _scene_id(table: str) -> tuple[sa.Column, sa.ForeignKeyConstraint]:
    return (
        sa.Column("scene_id", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["scene_id"], ["scenes.id"], name=op.f(f"fk_{table}_scene_id_scenes"), ondelete="CASCADE"
        ),
    )


def _counter(name: str) -> sa.Column:
    return sa.Column(name, sa.Integer(), server_default=_ZERO, nullable=False)


def _json_object(name: str) -> sa.Column:
    return sa.Column(name, sa.JSON(), server_default=_EMPTY, nullable=False)


def _timestamp(name: str) -> sa.Column:
    return sa.Column(name, sa.DateTime(timezone=True), server_default=sa.func.now(), nullable=False)


def upgrade() -> None:
    """Create every table of the Working Memory."""
    op.create_table(
        "scenes",
        _id(),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("gravity", _JSON_NULL, nullable=True),
        sa.Column("preset", sa.String(length=50), server_default="default", nullable=False),
        _counter("revision"),
        _counter("n_actions"),
        _json_object("state"),
        _timestamp("created_at"),
        _timestamp("updated_at"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_scenes")),
        sa.UniqueConstraint("name", name=op.f("uq_scenes_name")),
    )
    scene_id, scene_fk = _scene_id("surfaces")
    op.create_table(
        "surfaces",
        _id(),
        scene_id,
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("center", _JSON_NULL, nullable=True),
        sa.Column("normal", _JSON_NULL, nullable=True),
        sa.Column("size", _JSON_NULL, nullable=True),
        scene_fk,
        sa.PrimaryKeyConstraint("id", name=op.f("pk_surfaces")),
        sa.UniqueConstraint("scene_id", "name", name=op.f("uq_surfaces_scene_id_name")),
    )
    scene_id, scene_fk = _scene_id("objects")
    op.create_table(
        "objects",
        _id(),
        scene_id,
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("class_name", sa.String(length=100), nullable=True),
        sa.Column("state", sa.String(length=50), server_default="default", nullable=False),
        sa.Column("grasp", sa.String(length=100), nullable=True),
        _json_object("container"),
        _counter("n_actions"),
        _counter("registered_revision"),
        scene_fk,
        sa.PrimaryKeyConstraint("id", name=op.f("pk_objects")),
        sa.UniqueConstraint("scene_id", "name", name=op.f("uq_objects_scene_id_name")),
    )
    scene_id, scene_fk = _scene_id("recordings")
    op.create_table(
        "recordings",
        _id(),
        scene_id,
        sa.Column("digest", sa.String(length=64), nullable=False),
        sa.Column("source", sa.String(length=1000), nullable=True),
        sa.Column("format", sa.String(length=20), nullable=True),
        sa.Column("t_start", sa.Float(), nullable=True),
        sa.Column("t_end", sa.Float(), nullable=True),
        sa.Column("n_actions", sa.Integer(), nullable=True),
        _counter("actions_done"),
        sa.Column("complete", sa.Boolean(), server_default=sa.false(), nullable=False),
        _timestamp("created_at"),
        sa.Column("completed_at", sa.DateTime(timezone=True), nullable=True),
        scene_fk,
        sa.PrimaryKeyConstraint("id", name=op.f("pk_recordings")),
        sa.UniqueConstraint("scene_id", "digest", name=op.f("uq_recordings_scene_id_digest")),
    )
    scene_id, scene_fk = _scene_id("actions")
    op.create_table(
        "actions",
        _id(),
        scene_id,
        sa.Column("recording_id", sa.Integer(), nullable=False),
        sa.Column("object_id", sa.Integer(), nullable=False),
        sa.Column("index", sa.Integer(), nullable=False),
        sa.Column("t_start", sa.Float(), nullable=True),
        sa.Column("t_end", sa.Float(), nullable=True),
        sa.Column("start_area", sa.String(length=20), nullable=True),
        sa.Column("end_area", sa.String(length=20), nullable=True),
        sa.Column("mode", sa.String(length=10), nullable=True),
        sa.Column("path", sa.String(length=12), nullable=True),
        sa.Column("rotation", sa.Boolean(), nullable=True),
        sa.Column("max_acceleration", sa.Float(), nullable=True),
        sa.Column("acceleration_class", sa.Integer(), nullable=True),
        sa.Column("pickup_speed", sa.Float(), nullable=True),
        sa.Column("grasp", sa.String(length=100), nullable=True),
        sa.Column("start_position", _JSON_NULL, nullable=True),
        sa.Column("end_position", _JSON_NULL, nullable=True),
        sa.Column("n_samples", sa.Integer(), nullable=True),
        sa.Column("trajectory_t", sa.LargeBinary(), nullable=True),
        sa.Column("trajectory_pose", sa.LargeBinary(), nullable=True),
        sa.Column("revision", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["object_id"], ["objects.id"], name=op.f("fk_actions_object_id_objects")
        ),
        sa.ForeignKeyConstraint(
            ["recording_id"], ["recordings.id"], name=op.f("fk_actions_recording_id_recordings")
        ),
        scene_fk,
        sa.PrimaryKeyConstraint("id", name=op.f("pk_actions")),
        sa.UniqueConstraint("recording_id", "index", name=op.f("uq_actions_recording_id_index")),
    )
    op.create_index(
        op.f("ix_actions_scene_id_object_id"), "actions", ["scene_id", "object_id"], unique=False
    )
    scene_id, scene_fk = _scene_id("location_areas")
    op.create_table(
        "location_areas",
        _id(),
        scene_id,
        sa.Column("label", sa.String(length=20), nullable=False),
        sa.Column("center", _JSON_NULL, nullable=True),
        sa.Column("covariance", _JSON_NULL, nullable=True),
        sa.Column("radius", sa.Float(), nullable=True),
        sa.Column("count", sa.Integer(), nullable=True),
        _json_object("data"),
        sa.Column("active", sa.Boolean(), server_default=sa.true(), nullable=False),
        sa.Column("created_revision", sa.Integer(), nullable=True),
        sa.Column("retired_revision", sa.Integer(), nullable=True),
        sa.Column("merged_into", sa.String(length=20), nullable=True),
        scene_fk,
        sa.PrimaryKeyConstraint("id", name=op.f("pk_location_areas")),
        sa.UniqueConstraint("scene_id", "label", name=op.f("uq_location_areas_scene_id_label")),
    )
    scene_id, scene_fk = _scene_id("map_edges")
    op.create_table(
        "map_edges",
        _id(),
        scene_id,
        sa.Column("source", sa.String(length=20), nullable=False),
        sa.Column("target", sa.String(length=20), nullable=False),
        sa.Column("key", sa.String(length=320), nullable=False),
        sa.Column("object", sa.String(length=200), nullable=False),
        sa.Column("grasp", sa.String(length=100), nullable=True),
        _counter("count"),
        _counter("mode_lift"),
        _counter("mode_push"),
        _counter("path_constrained"),
        _counter("path_arbitrary"),
        _counter("rotation_true"),
        _counter("rotation_false"),
        _json_object("data"),
        scene_fk,
        sa.PrimaryKeyConstraint("id", name=op.f("pk_map_edges")),
        sa.UniqueConstraint(
            "scene_id", "source", "target", "key",
            name=op.f("uq_map_edges_scene_id_source_target_key"),
        ),
    )
    scene_id, scene_fk = _scene_id("revisions")
    op.create_table(
        "revisions",
        _id(),
        scene_id,
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=40), nullable=False),
        sa.Column("reason", sa.Text(), nullable=True),
        sa.Column("action_id", sa.Integer(), nullable=True),
        _json_object("changes"),
        _timestamp("created_at"),
        sa.ForeignKeyConstraint(
            ["action_id"], ["actions.id"], name=op.f("fk_revisions_action_id_actions")
        ),
        scene_fk,
        sa.PrimaryKeyConstraint("id", name=op.f("pk_revisions")),
        sa.UniqueConstraint("scene_id", "number", name=op.f("uq_revisions_scene_id_number")),
    )
    op.create_index(op.f("ix_revisions_action_id"), "revisions", ["action_id"], unique=False)
    scene_id, scene_fk = _scene_id("surprises")
    op.create_table(
        "surprises",
        _id(),
        scene_id,
        sa.Column("action_id", sa.Integer(), nullable=False),
        sa.Column("revision", sa.Integer(), nullable=True),
        sa.Column("kind", sa.String(length=40), nullable=True),
        sa.Column("score", sa.Float(), nullable=True),
        sa.Column("details", _JSON_NULL, nullable=True),
        sa.ForeignKeyConstraint(
            ["action_id"], ["actions.id"], name=op.f("fk_surprises_action_id_actions")
        ),
        scene_fk,
        sa.PrimaryKeyConstraint("id", name=op.f("pk_surprises")),
    )
    op.create_index(
        op.f("ix_surprises_scene_id_action_id"), "surprises", ["scene_id", "action_id"], unique=False
    )


def downgrade() -> None:
    """Drop every table of the Working Memory (its knowledge is lost)."""
    op.drop_index(op.f("ix_surprises_scene_id_action_id"), table_name="surprises")
    op.drop_table("surprises")
    op.drop_index(op.f("ix_revisions_action_id"), table_name="revisions")
    op.drop_table("revisions")
    op.drop_table("map_edges")
    op.drop_table("location_areas")
    op.drop_index(op.f("ix_actions_scene_id_object_id"), table_name="actions")
    op.drop_table("actions")
    op.drop_table("recordings")
    op.drop_table("objects")
    op.drop_table("surfaces")
    op.drop_table("scenes")
