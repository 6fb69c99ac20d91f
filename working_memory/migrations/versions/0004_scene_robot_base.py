"""The robot's base pose of a scene, as its scene file gives it.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-20

* ``scenes.robot_base``: the scene file's ``robot:`` as JSON,
  ``{"base": [x, y, z], "yaw_deg": θ}`` (metres, world frame; yaw about z,
  degrees), or ``NULL``: no pose given, and the simulation (``knowledge plan``)
  places the robot at the table's edge by default. Existing scenes get ``NULL``,
  so they keep the default placement.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

# revision identifiers, used by Alembic.
revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Add the nullable ``scenes.robot_base`` column (existing scenes: ``NULL``)."""
    # a nullable column without a default: SQLite adds it in place (ALTER TABLE ... ADD
    # COLUMN), no copy of ``scenes``, which every other table references
    with op.batch_alter_table("scenes") as batch:
        batch.add_column(sa.Column("robot_base", sa.JSON(none_as_null=True), nullable=True))


def downgrade() -> None:
    """Drop it again (the stored robot poses are lost).

    Dropped in place (``ALTER TABLE ... DROP COLUMN``, SQLite 3.35 or newer), as
    0003 does: copying ``scenes`` is refused by SQLite's foreign keys once rows
    reference it.
    """
    op.drop_column("scenes", "robot_base")
