"""`vispro migrate | createuser | demo` on a fresh data directory (SQLite)."""

from __future__ import annotations

import io
import json

import pytest

from backend.cli import main


def test_migrate_and_createuser(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DATABASE_URL", raising=False)
    data = tmp_path / "d"
    assert main(["migrate", "--data-dir", str(data)]) == 0
    assert (data / "vispro.db").is_file()
    monkeypatch.setattr("sys.stdin", io.StringIO("a long admin password\n"))
    assert (
        main(
            [
                "createuser",
                "root@lab.org",
                "--role",
                "admin",
                "--password-stdin",
                "--data-dir",
                str(data),
            ]
        )
        == 0
    )
    assert "created admin root@lab.org" in capsys.readouterr().out
    monkeypatch.setattr("sys.stdin", io.StringIO("short\n"))
    assert (
        main(
            [
                "createuser",
                "b@lab.org",
                "--role",
                "experimenter",
                "--password-stdin",
                "--data-dir",
                str(data),
            ]
        )
        == 2
    )
    assert "at least 10 characters" in capsys.readouterr().err


@pytest.mark.slow  # processes a synthetic capture end to end (~50 s on 2 busy cores)
def test_demo_is_ready_and_idempotent(tmp_path, monkeypatch, capsys):
    pytest.importorskip("backend.captures.demo")
    monkeypatch.delenv("DATABASE_URL", raising=False)
    data = str(tmp_path / "demo")
    assert main(["demo", "--data-dir", data, "--json", "--port", "8123"]) == 0
    first = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert first["participant_link"] == "http://127.0.0.1:8123/study/demo"
    assert first["slug"] == "demo" and first["trials_per_session"] == 2 + 2 * 17
    assert main(["demo", "--data-dir", data, "--json", "--port", "8123"]) == 0
    second = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert second == first
