"""studies, blocks, pairs, participant sessions, ballots

Revision ID: 0003_studies
Revises: 0002_captures_jobs
Create Date: 2025-01-01
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003_studies"
down_revision = "0002_captures_jobs"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "studies",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("owner_id", sa.Integer(), nullable=False),
        sa.Column("title", sa.String(200), nullable=False),
        sa.Column("slug", sa.String(64), nullable=False),
        sa.Column("question", sa.Text(), nullable=False),
        sa.Column("status", sa.String(10), nullable=False),
        sa.Column("conditions", sa.JSON(), nullable=False),
        sa.Column("practice_trials", sa.Integer(), nullable=False),
        sa.Column("attention_checks", sa.Integer(), nullable=False),
        sa.Column("max_replays", sa.Integer(), nullable=False),
        sa.Column("participant_target", sa.Integer(), nullable=True),
        sa.Column("completion_code", sa.String(64), nullable=True),
        sa.Column("redirect_url", sa.String(2000), nullable=True),
        sa.Column("exclusions", sa.JSON(), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("session_counter", sa.Integer(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("published_at", TZ, nullable=True),
        sa.Column("closed_at", TZ, nullable=True),
        sa.ForeignKeyConstraint(["owner_id"], ["users.id"], name="fk_studies_owner_id_users"),
        sa.PrimaryKeyConstraint("id", name="pk_studies"),
        sa.UniqueConstraint("slug", name="uq_studies_slug"),
        sa.CheckConstraint("status IN ('draft', 'open', 'closed')", name="ck_studies_status"),
    )
    op.create_index("ix_studies_owner_id", "studies", ["owner_id"])

    op.create_table(
        "study_blocks",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=False),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("label", sa.String(100), nullable=False),
        sa.Column("segment_id", sa.Integer(), nullable=True),
        sa.ForeignKeyConstraint(
            ["study_id"],
            ["studies.id"],
            ondelete="CASCADE",
            name="fk_study_blocks_study_id_studies",
        ),
        sa.ForeignKeyConstraint(
            ["segment_id"],
            ["segments.id"],
            ondelete="SET NULL",
            name="fk_study_blocks_segment_id_segments",
        ),
        sa.PrimaryKeyConstraint("id", name="pk_study_blocks"),
        sa.UniqueConstraint("study_id", "position", name="uq_study_blocks_study_id"),
    )
    op.create_index("ix_study_blocks_study_id", "study_blocks", ["study_id"])

    op.create_table(
        "block_stimuli",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("block_id", sa.Integer(), nullable=False),
        sa.Column("condition", sa.String(64), nullable=False),
        sa.Column("stimulus_id", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["block_id"],
            ["study_blocks.id"],
            ondelete="CASCADE",
            name="fk_block_stimuli_block_id_study_blocks",
        ),
        sa.ForeignKeyConstraint(
            ["stimulus_id"], ["stimuli.id"], name="fk_block_stimuli_stimulus_id_stimuli"
        ),
        sa.PrimaryKeyConstraint("id", name="pk_block_stimuli"),
        sa.UniqueConstraint("block_id", "condition", name="uq_block_stimuli_block_id"),
    )
    op.create_index("ix_block_stimuli_block_id", "block_stimuli", ["block_id"])
    op.create_index("ix_block_stimuli_stimulus_id", "block_stimuli", ["stimulus_id"])

    op.create_table(
        "study_pairs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=False),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("left_condition", sa.String(64), nullable=False),
        sa.Column("right_condition", sa.String(64), nullable=False),
        sa.ForeignKeyConstraint(
            ["study_id"], ["studies.id"], ondelete="CASCADE", name="fk_study_pairs_study_id_studies"
        ),
        sa.PrimaryKeyConstraint("id", name="pk_study_pairs"),
        sa.UniqueConstraint("study_id", "position", name="uq_study_pairs_study_id"),
    )
    op.create_index("ix_study_pairs_study_id", "study_pairs", ["study_id"])

    op.create_table(
        "participant_sessions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=False),
        sa.Column("ordinal", sa.Integer(), nullable=False),
        sa.Column("token", sa.String(64), nullable=False),
        sa.Column("external_id", sa.String(200), nullable=True),
        sa.Column("counterbalance_group", sa.Integer(), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("trials", sa.JSON(), nullable=False),
        sa.Column("trial_count", sa.Integer(), nullable=False),
        sa.Column("answered", sa.Integer(), nullable=False),
        sa.Column("status", sa.String(12), nullable=False),
        sa.Column("started_at", TZ, nullable=False),
        sa.Column("last_seen_at", TZ, nullable=False),
        sa.Column("completed_at", TZ, nullable=True),
        sa.Column("completion_code", sa.String(64), nullable=True),
        sa.ForeignKeyConstraint(
            ["study_id"],
            ["studies.id"],
            ondelete="CASCADE",
            name="fk_participant_sessions_study_id_studies",
        ),
        sa.PrimaryKeyConstraint("id", name="pk_participant_sessions"),
        sa.UniqueConstraint("token", name="uq_participant_sessions_token"),
        sa.UniqueConstraint("study_id", "ordinal", name="uq_participant_sessions_ordinal"),
        sa.UniqueConstraint("study_id", "external_id", name="uq_participant_sessions_external_id"),
        sa.CheckConstraint(
            "status IN ('active', 'completed')", name="ck_participant_sessions_status"
        ),
    )
    op.create_index("ix_participant_sessions_study_id", "participant_sessions", ["study_id"])

    op.create_table(
        "ballots",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("trial_index", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(12), nullable=False),
        sa.Column("block_position", sa.Integer(), nullable=False),
        sa.Column("left_condition", sa.String(64), nullable=False),
        sa.Column("right_condition", sa.String(64), nullable=False),
        sa.Column("choice", sa.String(5), nullable=False),
        sa.Column("expected", sa.String(5), nullable=True),
        sa.Column("response_ms", sa.Integer(), nullable=False),
        sa.Column("plays", sa.Integer(), nullable=False),
        sa.Column("drift_mean_ms", sa.Float(), nullable=True),
        sa.Column("drift_max_ms", sa.Float(), nullable=True),
        sa.Column("diagnostics", sa.JSON(), nullable=True),
        sa.Column("created_at", TZ, nullable=False),
        sa.ForeignKeyConstraint(
            ["session_id"],
            ["participant_sessions.id"],
            ondelete="CASCADE",
            name="fk_ballots_session_id_participant_sessions",
        ),
        sa.PrimaryKeyConstraint("id", name="pk_ballots"),
        # the idempotency key: one ballot per (session, trial), enforced by the database
        sa.UniqueConstraint("session_id", "trial_index", name="uq_ballots_session_id"),
        sa.CheckConstraint("choice IN ('left', 'right')", name="ck_ballots_choice"),
    )
    op.create_index("ix_ballots_session_id", "ballots", ["session_id"])


def downgrade() -> None:
    op.drop_table("ballots")
    op.drop_table("participant_sessions")
    op.drop_table("study_pairs")
    op.drop_table("block_stimuli")
    op.drop_table("study_blocks")
    op.drop_table("studies")
