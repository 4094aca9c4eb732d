"""Initial schema: sessions, trials, trajectory samples, trial messages, events.

Revision ID: 0001
Revises:
Create Date: 2026-12-13
"""

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

# The outcomes as they were when this revision was written. A migration is frozen history: it spells them
# out instead of importing domain.task.Outcome, so a later change to the vocabulary cannot rewrite what this
# revision creates (such a change needs a new revision that alters the CHECK constraints).
OUTCOMES = ("success", "collision", "timeout", "aborted", "interrupted")
BIG_ID = sa.BigInteger().with_variant(sa.Integer(), "sqlite")
UTC_TIME = sa.DateTime(timezone=True)


def _outcome(name: str) -> sa.Enum:
    return sa.Enum(*OUTCOMES, name=name, native_enum=False, create_constraint=True, length=16)


def upgrade() -> None:
    op.create_table(
        "sessions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("world", sa.String(64), nullable=False),
        sa.Column("algorithm", sa.String(32), nullable=False),
        sa.Column("model_id", sa.String(200), nullable=False),
        sa.Column("model_hash", sa.String(128), nullable=False),
        sa.Column("robot_namespace", sa.String(64), nullable=False),
        sa.Column("operator", sa.String(100), nullable=False),
        sa.Column("notes", sa.Text(), nullable=False),
        sa.Column("plan", sa.JSON(), nullable=False),
        sa.Column("created_at", UTC_TIME, nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_sessions")),
    )
    op.create_index(op.f("ix_sessions_algorithm"), "sessions", ["algorithm"])
    op.create_index(op.f("ix_sessions_world"), "sessions", ["world"])

    op.create_table(
        "trials",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("goal_index", sa.Integer(), nullable=False),
        sa.Column("goal_x", sa.Double(), nullable=False),
        sa.Column("goal_y", sa.Double(), nullable=False),
        sa.Column("repetition", sa.Integer(), nullable=False),
        sa.Column("start_x", sa.Double(), nullable=False),
        sa.Column("start_y", sa.Double(), nullable=False),
        sa.Column("start_yaw", sa.Double(), nullable=False),
        sa.Column("started_at", UTC_TIME, nullable=False),
        sa.Column("ended_at", UTC_TIME, nullable=True),
        sa.Column("outcome", _outcome("outcome"), nullable=True),
        sa.Column("auto_outcome", _outcome("auto_outcome"), nullable=True),
        sa.Column("override_reason", sa.Text(), nullable=True),
        sa.Column("episode_time", sa.Double(), nullable=True),
        sa.Column("path_length", sa.Double(), nullable=True),
        sa.Column("min_clearance", sa.Double(), nullable=True),
        sa.Column("n_commands", sa.Integer(), nullable=True),
        sa.Column("shortest_path", sa.Double(), nullable=True),
        sa.ForeignKeyConstraint(["session_id"], ["sessions.id"], name=op.f("fk_trials_session_id_sessions"), ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_trials")),
    )
    op.create_index(op.f("ix_trials_outcome"), "trials", ["outcome"])
    op.create_index(op.f("ix_trials_session_id"), "trials", ["session_id"])

    op.create_table(
        "events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("at", UTC_TIME, nullable=False),
        sa.Column("actor", sa.String(100), nullable=False),
        sa.Column("kind", sa.String(40), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=True),
        sa.Column("trial_id", sa.Integer(), nullable=True),
        sa.Column("detail", sa.JSON(), nullable=False),
        sa.ForeignKeyConstraint(["session_id"], ["sessions.id"], name=op.f("fk_events_session_id_sessions"), ondelete="CASCADE"),
        sa.ForeignKeyConstraint(["trial_id"], ["trials.id"], name=op.f("fk_events_trial_id_trials"), ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_events")),
    )
    op.create_index(op.f("ix_events_at"), "events", ["at"])
    op.create_index(op.f("ix_events_session_id"), "events", ["session_id"])
    op.create_index(op.f("ix_events_trial_id"), "events", ["trial_id"])

    for table, columns in (
        ("trajectory_samples", [sa.Column("x", sa.Double(), nullable=False), sa.Column("y", sa.Double(), nullable=False),
                                sa.Column("yaw", sa.Double(), nullable=False),
                                sa.Column("source", sa.String(32), nullable=False)]),
        ("trial_messages", [sa.Column("topic", sa.String(64), nullable=False),
                            sa.Column("msgtype", sa.String(100), nullable=False),
                            sa.Column("data", sa.LargeBinary(), nullable=False)]),
    ):
        op.create_table(
            table,
            sa.Column("id", BIG_ID, nullable=False),
            sa.Column("trial_id", sa.Integer(), nullable=False),
            sa.Column("t", sa.Double(), nullable=False),
            *columns,
            sa.ForeignKeyConstraint(["trial_id"], ["trials.id"], name=op.f(f"fk_{table}_trial_id_trials"), ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id", name=op.f(f"pk_{table}")),
        )
        op.create_index(f"ix_{table}_trial_t", table, ["trial_id", "t"])


def downgrade() -> None:
    for table in ("trial_messages", "trajectory_samples", "events", "trials", "sessions"):
        op.drop_table(table)
