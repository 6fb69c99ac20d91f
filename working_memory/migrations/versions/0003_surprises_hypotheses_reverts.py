"""Surprises stored with their object and hypothesis; hypotheses; reverts.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-14

* ``hypotheses``: one row per hypothesis of a scene (``hid`` ``"H1"``, ...),
  its current status and the revisions it was opened and last changed at;
  ``data`` is ``Hypothesis.to_dict()``.
* ``surprises.object`` and ``surprises.hypothesis``: the object the surprising
  action moved and the hypothesis the surprise opened or supports
  (``details`` keeps ``expected`` and ``observed``).
* ``actions.active`` and ``objects.active``: whether the action (object) is
  part of the scene's knowledge at its head. A revert (``knowledge revert``)
  takes the actions and objects after its target out of the knowledge; their
  rows stay, as history.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

# revision identifiers, used by Alembic.
revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _active() -> sa.Column:
    # A literal default ("1" is true on SQLite and PostgreSQL alike), so that SQLite adds the
    # column in place (ALTER TABLE ... ADD COLUMN) instead of copying the table, which its
    # foreign keys (revisions and surprises reference actions) would refuse with rows in it.
    return sa.Column("active", sa.Boolean(), server_default="1", nullable=False)


def upgrade() -> None:
    """Add the ``hypotheses`` table and the new columns (existing rows: active, no hypothesis)."""
    op.create_table(
        "hypotheses",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("scene_id", sa.Integer(), nullable=False),
        sa.Column("hid", sa.String(length=20), nullable=False),
        sa.Column("object", sa.String(length=200), nullable=False),
        sa.Column("kind", sa.String(length=40), nullable=False),
        sa.Column("property", sa.String(length=40), nullable=True),
        sa.Column("from_value", sa.String(length=200), nullable=True),
        sa.Column("to_value", sa.String(length=200), nullable=True),
        sa.Column("status", sa.String(length=20), nullable=False),
        sa.Column("opened_revision", sa.Integer(), nullable=True),
        sa.Column("revision", sa.Integer(), nullable=True),
        sa.Column("data", sa.JSON(), server_default=sa.text("'{}'"), nullable=False),
        sa.ForeignKeyConstraint(["scene_id"], ["scenes.id"],
                                name=op.f("fk_hypotheses_scene_id_scenes"), ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_hypotheses")),
        sa.UniqueConstraint("scene_id", "hid", name=op.f("uq_hypotheses_scene_id_hid")),
    )
    with op.batch_alter_table("surprises") as batch:  # in place on SQLite too: add_column only
        batch.add_column(sa.Column("object", sa.String(length=200), nullable=True))
        batch.add_column(sa.Column("hypothesis", sa.String(length=20), nullable=True))
    with op.batch_alter_table("actions") as batch:
        batch.add_column(_active())
    with op.batch_alter_table("objects") as batch:
        batch.add_column(_active())


def downgrade() -> None:
    """Drop them again (stored hypotheses, and which actions a revert took out, are lost).

    The columns are dropped in place (``ALTER TABLE ... DROP COLUMN``, SQLite 3.35 or
    newer): none is part of a constraint, and copying ``actions`` is refused by
    SQLite's foreign keys once rows reference it.
    """
    for table, column in (("objects", "active"), ("actions", "active"),
                          ("surprises", "hypothesis"), ("surprises", "object")):
        op.drop_column(table, column)
    op.drop_table("hypotheses")
