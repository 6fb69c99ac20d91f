"""Indexes on the areas of actions.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-12

When a Location Area splits, the Working Memory reads the scene's actions that
start or end in it (``SceneKnowledge`` recounts the area's connections from
them). These two indexes keep that read proportional to the area's actions
rather than to the scene's.
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

# revision identifiers, used by Alembic.
revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_index(op.f("ix_actions_scene_id_start_area"), "actions", ["scene_id", "start_area"],
                    unique=False)
    op.create_index(op.f("ix_actions_scene_id_end_area"), "actions", ["scene_id", "end_area"],
                    unique=False)


def downgrade() -> None:
    op.drop_index(op.f("ix_actions_scene_id_end_area"), table_name="actions")
    op.drop_index(op.f("ix_actions_scene_id_start_area"), table_name="actions")
