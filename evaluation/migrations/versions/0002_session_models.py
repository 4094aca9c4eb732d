"""Sessions of several models: each trial records the model that drove it (algorithm, model_id, model_hash).

Existing trials get their session's model, so Table I and the exports read the same as before.
(The plan's new keys, models, order, order_seed and assignment, live in its JSON column: no DDL.)

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-17
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None

COLUMNS = (("algorithm", 32), ("model_id", 200), ("model_hash", 128))


def upgrade() -> None:
    # NOT NULL with a server default: SQLite adds such a column in place (no table rebuild, which with
    # foreign keys on would cascade-delete every trial's samples).
    for name, length in COLUMNS:
        op.add_column("trials", sa.Column(name, sa.String(length), nullable=False, server_default=""))
    op.create_index(op.f("ix_trials_algorithm"), "trials", ["algorithm"])
    for name, _ in COLUMNS:
        op.execute(f"UPDATE trials SET {name} = (SELECT sessions.{name} FROM sessions "
                   "WHERE sessions.id = trials.session_id)")


def downgrade() -> None:
    op.drop_index(op.f("ix_trials_algorithm"), table_name="trials")
    for name, _ in COLUMNS:
        op.drop_column("trials", name)  # in place on SQLite >= 3.35, as the upgrade added them
