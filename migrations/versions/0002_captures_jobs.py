"""media objects, captures and their artifacts, segments, uploaded FAPs, stimuli, jobs

Revision ID: 0002_captures_jobs
Revises: 0001_users
Create Date: 2025-01-01
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002_captures_jobs"
down_revision = "0001_users"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def _media_fk(column: str, table: str) -> sa.ForeignKeyConstraint:
    return sa.ForeignKeyConstraint(
        [column], ["media_objects.id"], name=f"fk_{table}_{column}_media_objects"
    )


def upgrade() -> None:
    op.create_table(
        "media_objects",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("size_bytes", sa.BigInteger(), nullable=False),
        sa.Column("content_type", sa.String(100), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_media_objects"),
        sa.UniqueConstraint("sha256", name="uq_media_objects_sha256"),
    )
    op.create_table(
        "captures",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("source", sa.String(20), nullable=False),
        sa.Column("video_media_id", sa.Integer(), nullable=False),
        sa.Column("audio_media_id", sa.Integer(), nullable=True),
        sa.Column("video_filename", sa.String(255), nullable=False),
        sa.Column("audio_filename", sa.String(255), nullable=True),
        sa.Column("width", sa.Integer(), nullable=False),
        sa.Column("height", sa.Integer(), nullable=False),
        sa.Column("n_frames", sa.Integer(), nullable=False),
        sa.Column("fps", sa.Float(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("codec", sa.String(40), nullable=False),
        sa.Column("quality", sa.JSON(), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("created_by_id", sa.Integer(), nullable=True),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("updated_at", TZ, nullable=False),
        _media_fk("video_media_id", "captures"),
        _media_fk("audio_media_id", "captures"),
        sa.ForeignKeyConstraint(
            ["created_by_id"],
            ["users.id"],
            ondelete="SET NULL",
            name="fk_captures_created_by_id_users",
        ),
        sa.PrimaryKeyConstraint("id", name="pk_captures"),
    )
    op.create_index("ix_captures_status", "captures", ["status"])
    op.create_table(
        "capture_artifacts",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("capture_id", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(30), nullable=False),
        sa.Column("media_id", sa.Integer(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.ForeignKeyConstraint(
            ["capture_id"],
            ["captures.id"],
            ondelete="CASCADE",
            name="fk_capture_artifacts_capture_id_captures",
        ),
        _media_fk("media_id", "capture_artifacts"),
        sa.PrimaryKeyConstraint("id", name="pk_capture_artifacts"),
        sa.UniqueConstraint("capture_id", "kind", name="uq_capture_artifacts_kind"),
    )
    op.create_table(
        "segments",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("capture_id", sa.Integer(), nullable=False),
        sa.Column("label", sa.String(200), nullable=False),
        sa.Column("start_s", sa.Float(), nullable=False),
        sa.Column("end_s", sa.Float(), nullable=False),
        sa.Column("start_frame", sa.Integer(), nullable=False),
        sa.Column("n_frames", sa.Integer(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.ForeignKeyConstraint(
            ["capture_id"],
            ["captures.id"],
            ondelete="CASCADE",
            name="fk_segments_capture_id_captures",
        ),
        sa.PrimaryKeyConstraint("id", name="pk_segments"),
    )
    op.create_index("ix_segments_capture_id", "segments", ["capture_id"])
    op.create_table(
        "segment_faps",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("segment_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(40), nullable=False),
        sa.Column("media_id", sa.Integer(), nullable=False),
        sa.Column("filename", sa.String(255), nullable=False),
        sa.Column("n_frames", sa.Integer(), nullable=False),
        sa.Column("fps", sa.Float(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.ForeignKeyConstraint(
            ["segment_id"],
            ["segments.id"],
            ondelete="CASCADE",
            name="fk_segment_faps_segment_id_segments",
        ),
        _media_fk("media_id", "segment_faps"),
        sa.PrimaryKeyConstraint("id", name="pk_segment_faps"),
        sa.UniqueConstraint("segment_id", "name", name="uq_segment_faps_name"),
    )
    op.create_table(
        "stimuli",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("segment_id", sa.Integer(), nullable=False),
        sa.Column("condition", sa.String(40), nullable=False),
        sa.Column("variant", sa.String(60), nullable=False),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("fap_media_id", sa.Integer(), nullable=False),
        sa.Column("csv_media_id", sa.Integer(), nullable=False),
        sa.Column("audio_media_id", sa.Integer(), nullable=False),
        sa.Column("n_frames", sa.Integer(), nullable=False),
        sa.Column("fps", sa.Float(), nullable=False),
        sa.Column("metrics", sa.JSON(), nullable=True),
        sa.Column("job_id", sa.Integer(), nullable=True),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("updated_at", TZ, nullable=False),
        sa.ForeignKeyConstraint(
            ["segment_id"],
            ["segments.id"],
            ondelete="CASCADE",
            name="fk_stimuli_segment_id_segments",
        ),
        _media_fk("fap_media_id", "stimuli"),
        _media_fk("csv_media_id", "stimuli"),
        _media_fk("audio_media_id", "stimuli"),
        sa.PrimaryKeyConstraint("id", name="pk_stimuli"),
        sa.UniqueConstraint("segment_id", "condition", "variant", name="uq_stimuli_key"),
    )
    op.create_index("ix_stimuli_segment_id", "stimuli", ["segment_id"])
    op.create_table(
        "jobs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(40), nullable=False),
        sa.Column("target_type", sa.String(40), nullable=False),
        sa.Column("target_id", sa.Integer(), nullable=False),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("status", sa.String(10), nullable=False),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("max_attempts", sa.Integer(), nullable=False),
        sa.Column("progress", sa.Integer(), nullable=False),
        sa.Column("progress_total", sa.Integer(), nullable=True),
        sa.Column("claim_token", sa.String(32), nullable=True),
        sa.Column("worker", sa.String(120), nullable=True),
        sa.Column("heartbeat_at", TZ, nullable=True),
        sa.Column("run_after", TZ, nullable=False),
        sa.Column("enqueued_at", TZ, nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("result", sa.JSON(), nullable=True),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("started_at", TZ, nullable=True),
        sa.Column("finished_at", TZ, nullable=True),
        sa.Column("updated_at", TZ, nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_jobs"),
        sa.CheckConstraint(
            "status IN ('queued', 'running', 'done', 'failed')", name="ck_jobs_status"
        ),
    )
    op.create_index("ix_jobs_target", "jobs", ["target_type", "target_id"])
    op.create_index("ix_jobs_status_run_after", "jobs", ["status", "run_after"])


def downgrade() -> None:
    op.drop_index("ix_jobs_status_run_after", table_name="jobs")
    op.drop_index("ix_jobs_target", table_name="jobs")
    op.drop_table("jobs")
    op.drop_index("ix_stimuli_segment_id", table_name="stimuli")
    op.drop_table("stimuli")
    op.drop_table("segment_faps")
    op.drop_index("ix_segments_capture_id", table_name="segments")
    op.drop_table("segments")
    op.drop_table("capture_artifacts")
    op.drop_index("ix_captures_status", table_name="captures")
    op.drop_table("captures")
    op.drop_table("media_objects")
