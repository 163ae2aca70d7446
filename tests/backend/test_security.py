"""Rate limits and the login lockout (backend/ratelimit.py, backend/auth/service.py)."""

from __future__ import annotations

import uuid

import pytest
import redis
from conftest import PASSWORD, make_user

from backend.auth import service as auth_service
from backend.ratelimit import LOGIN, RateLimiter, RateLimitExceeded, Rule

REDIS_URL = "redis://127.0.0.1:6379/6"


def test_lockout_after_five_failed_logins_even_with_the_right_password(client, db):
    user = make_user(db, "experimenter")
    for _ in range(auth_service.MAX_FAILED_LOGINS):
        resp = client.post("/api/auth/login", json={"email": user.email, "password": "wrong!"})
        assert resp.status_code == 401
    resp = client.post("/api/auth/login", json={"email": user.email, "password": PASSWORD})
    assert resp.status_code == 429
    assert resp.json()["code"] == "account_locked"
    assert "locked after 5 failed logins" in resp.json()["detail"]
    db.refresh(user)
    assert user.locked_until is not None


def test_a_successful_login_resets_the_failure_count(client, db):
    user = make_user(db, "experimenter")
    for _ in range(auth_service.MAX_FAILED_LOGINS - 1):
        client.post("/api/auth/login", json={"email": user.email, "password": "wrong!"})
    ok = client.post("/api/auth/login", json={"email": user.email, "password": PASSWORD})
    assert ok.status_code == 200
    db.refresh(user)
    assert user.failed_logins == 0
    # four more failures do not lock: the count started again
    for _ in range(auth_service.MAX_FAILED_LOGINS - 1):
        client.post("/api/auth/login", json={"email": user.email, "password": "wrong!"})
    assert (
        client.post("/api/auth/login", json={"email": user.email, "password": PASSWORD}).status_code
        == 200
    )


def test_login_attempts_per_client_are_rate_limited(client, monkeypatch):
    # An hour-long window: a 60 s window could roll over mid-test on a loaded machine.
    rule = Rule(LOGIN.name, limit=6, window_s=3600)
    monkeypatch.setattr("backend.auth.router.LOGIN", rule)
    codes = [
        client.post(
            "/api/auth/login", json={"email": f"nobody{i}@example.org", "password": "x" * 12}
        ).status_code
        for i in range(rule.limit + 2)
    ]
    assert codes[: rule.limit] == [401] * rule.limit
    assert codes[rule.limit :] == [429, 429]


def test_limiter_counts_per_key_and_says_when_to_retry():
    limiter = RateLimiter()
    rule = Rule("ballots", limit=3, window_s=60)
    for _ in range(3):
        limiter.hit(rule, "token-a")
    limiter.hit(rule, "token-b")  # another key has its own count
    with pytest.raises(RateLimitExceeded) as info:
        limiter.hit(rule, "token-a")
    assert info.value.status_code == 429
    assert 1 <= int(info.value.headers["Retry-After"]) <= 60
    assert "at most 3 per 60 s" in info.value.detail


def test_redis_limiter_is_shared_by_api_processes():
    try:
        redis.Redis.from_url(REDIS_URL).ping()
    except redis.ConnectionError:
        pytest.skip("Redis not reachable")
    rule = Rule(f"t{uuid.uuid4().hex[:8]}", limit=4, window_s=60)
    first, second = RateLimiter(REDIS_URL), RateLimiter(REDIS_URL)
    first.hit(rule, "ip")
    second.hit(rule, "ip")
    first.hit(rule, "ip")
    second.hit(rule, "ip")
    with pytest.raises(RateLimitExceeded):
        first.hit(rule, "ip")


def test_disabled_limiter_never_refuses():
    limiter = RateLimiter(enabled=False)
    rule = Rule("x", limit=1, window_s=60)
    for _ in range(5):
        limiter.hit(rule, "k")
