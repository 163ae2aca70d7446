"""Fixtures of the security tests: an app on a migrated SQLite database with a published
study (benchmarks/load_study.py), a second study, and the users and sessions of every role."""

from __future__ import annotations

import secrets
import sys
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from backend.app import create_app  # noqa: E402
from backend.auth import service as auth_service  # noqa: E402
from backend.settings import Settings  # noqa: E402
from benchmarks.load_study import BuiltStudy, build_study  # noqa: E402
from migrations import runner as migrations  # noqa: E402


@dataclass
class World:
    app: object
    client: TestClient
    settings: Settings
    study: BuiltStudy  # owned by the "owner" experimenter
    other: BuiltStudy  # another experimenter's study
    participant_token: str  # a session of ``study``
    other_participant_token: str  # a session of ``other``

    def db(self):
        return self.app.state.sessionmaker()

    def fresh_token(self, email: str) -> str:
        """A new API token of the user ``email`` (routes like logout revoke the one used)."""
        with self.db() as db:
            user = auth_service.get_user_by_email(session=db, email=email)
            _, raw = auth_service.issue_token(
                session=db, user=user, kind="api", name="matrix", lifetime=timedelta(hours=1)
            )
        return raw


def make_world(tmp_path: Path, **settings_overrides) -> World:
    url = f"sqlite:///{tmp_path / 'vispro.db'}"
    migrations.upgrade(url)
    settings = Settings(
        environment="test", data_dir=tmp_path / "data", database_url=url, **settings_overrides
    )
    settings.ensure_dirs()
    study = build_study(database_url=url, media_dir=settings.media_dir, slug="matrix")
    other = build_study(database_url=url, media_dir=settings.media_dir, slug="other-study", seed=1)
    app = create_app(settings)
    client = TestClient(app)
    tokens = []
    for slug in (study.slug, other.slug):
        r = client.post(f"/api/studies/{slug}/sessions", json={})
        assert r.status_code == 201, r.text
        tokens.append(r.json()["token"])
    return World(app, client, settings, study, other, *tokens)


@pytest.fixture
def world(tmp_path) -> World:
    w = make_world(tmp_path)
    yield w
    w.client.close()
    w.app.state.engine.dispose()


def random_email() -> str:
    return f"user-{secrets.token_hex(4)}@example.org"
