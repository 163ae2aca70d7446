"""docker-compose.yml is valid (Debian's docker-compose v1 parses and resolves it)."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from .conftest import ROOT


def test_docker_compose_config_validates():
    if shutil.which("docker-compose") is None:
        pytest.skip("docker-compose is not installed")
    env = {"PATH": "/usr/bin:/bin", "VISPRO_SECRET_KEY": "x" * 48, "POSTGRES_PASSWORD": "pw"}
    r = subprocess.run(
        ["docker-compose", "-f", str(ROOT / "docker-compose.yml"), "config"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    for service in ("db:", "redis:", "migrate:", "api:", "worker:"):
        assert f"  {service}" in r.stdout
    assert "--proxy-headers" in r.stdout and "healthcheck" in r.stdout


def test_docker_compose_refuses_to_start_without_secrets():
    if shutil.which("docker-compose") is None:
        pytest.skip("docker-compose is not installed")
    r = subprocess.run(
        ["docker-compose", "-f", str(ROOT / "docker-compose.yml"), "config"],
        capture_output=True,
        text=True,
        env={"PATH": "/usr/bin:/bin"},
        timeout=60,
    )
    assert r.returncode != 0
    assert "set VISPRO_SECRET_KEY" in r.stderr or "set POSTGRES_PASSWORD" in r.stderr
