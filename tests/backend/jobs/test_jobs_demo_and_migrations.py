"""The demo's media (built through the real job functions, idempotent) and migration 0002."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import create_engine, func, inspect, select

from backend.captures import demo
from backend.captures.models import Capture, Segment, Stimulus
from backend.jobs.models import Job
from backend.media import MediaObject, MediaStore

MY_TABLES = {
    "media_objects",
    "captures",
    "capture_artifacts",
    "segments",
    "segment_faps",
    "stimuli",
    "jobs",
}


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)
def test_demo_media_is_built_once_and_reused(
    settings, session_factory, monkeypatch, synthetic_capture
):
    # The suite's 38 s noise-free capture stands in for the 48 s render (same
    # render_capture, made once per session); everything after it is the demo's own path.
    import shutil

    import worker.synth

    renders = []

    def render_again(out_dir, *, seconds, seed, noise=True, **_):
        renders.append((seconds, seed, noise))
        shutil.copytree(synthetic_capture.out_dir, out_dir)
        return type(
            "Rendered",
            (),
            {"video_path": Path(out_dir) / "video.mkv", "audio_path": Path(out_dir) / "audio.wav"},
        )

    monkeypatch.setattr(worker.synth, "render_capture", render_again)
    monkeypatch.setattr(demo, "DEMO_SEGMENTS", (("S1", 3.0, 5.0), ("S2", 33.0, 35.0)))
    with session_factory() as session:
        media = demo.build_demo_media(session=session, settings=settings, owner_id=None)
    assert [sorted(stimuli) for _, stimuli in media.segments] == [sorted(demo.DEMO_CONDITIONS)] * 2
    with session_factory() as session:
        capture = session.get(Capture, media.capture_id)
        assert (capture.status, capture.source, capture.n_frames) == ("processed", "demo", 1140)
        assert [
            (j.kind, j.status, j.attempts) for j in session.scalars(select(Job).order_by(Job.id))
        ] == [("process_capture", "done", 1), ("stimuli", "done", 1), ("stimuli", "done", 1)]
        counts = [
            session.scalar(select(func.count()).select_from(m))
            for m in (Capture, Segment, Stimulus, Job, MediaObject)
        ]
    assert counts[:4] == [1, 2, 8, 3]
    with session_factory() as session:
        again = demo.build_demo_media(session=session, settings=settings, owner_id=None)
    assert again == media
    assert renders == [(demo.DEMO_SECONDS, demo.DEMO_SEED, demo.DEMO_NOISE)]  # rendered once
    with session_factory() as session:
        assert [
            session.scalar(select(func.count()).select_from(m))
            for m in (Capture, Segment, Stimulus, Job, MediaObject)
        ] == counts
    store = MediaStore(settings.media_dir)
    assert len(store.stored_files()) == counts[4] and store.leftover_temp_files() == []


def test_migration_0002_matches_the_models_and_downgrades(database_url):
    from alembic.autogenerate import compare_metadata
    from alembic.runtime.migration import MigrationContext

    import backend.models  # noqa: F401 (the app's whole metadata)
    from backend.db import Base
    from migrations.runner import downgrade, upgrade

    upgrade(database_url, "head")
    engine = create_engine(database_url)
    try:
        assert MY_TABLES <= set(inspect(engine).get_table_names())
        with engine.connect() as conn:
            diffs = compare_metadata(MigrationContext.configure(conn), Base.metadata)

        # autogenerate's diff entries name their table: keep those that touch ours
        mine = [d for d in diffs if any(f"'{t}'" in repr(d) for t in MY_TABLES)]
        assert mine == []
        downgrade(database_url, "0001_users")
        assert not (MY_TABLES & set(inspect(engine).get_table_names()))
        assert "users" in inspect(engine).get_table_names()
    finally:
        engine.dispose()
