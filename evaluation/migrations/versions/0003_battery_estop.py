"""Battery voltage at the start and end of each trial; a session's pause (emergency stop, low battery).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-17
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.add_column(sa.Column("battery_start", sa.Double(), nullable=True))
        batch.add_column(sa.Column("battery_end", sa.Double(), nullable=True))
    with op.batch_alter_table("sessions") as batch:
        batch.add_column(sa.Column("paused_reason", sa.String(40), nullable=True))
        batch.add_column(sa.Column("paused_at", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("paused_by", sa.String(100), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("sessions") as batch:
        for column in ("paused_by", "paused_at", "paused_reason"):
            batch.drop_column(column)
    with op.batch_alter_table("trials") as batch:
        batch.drop_column("battery_end")
        batch.drop_column("battery_start")
