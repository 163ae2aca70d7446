"""Rate limits for the routes that anonymous clients can hammer: login, session creation and
ballots.

A fixed-window counter per (rule, key): the key is the client address for session creation
and login, the session token for ballots. With ``REDIS_URL`` set the counters live in Redis so
that every API process shares them (INCR + EXPIRE, one round trip); the embedded default keeps
them in the process, which is exact there because one process serves everything.

Login lockout (repeated failures on one account) is separate and durable: it is stored on the
user row by backend/auth, so it survives restarts and holds across processes.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from fastapi import HTTPException, Request


@dataclass(frozen=True)
class Rule:
    name: str
    limit: int  # requests allowed per window
    window_s: int


# A participant answers a trial every few seconds; a retry queue flushing after a network drop
# may send a few dozen at once. 120 per minute per session leaves room for both.
BALLOTS = Rule("ballots", limit=120, window_s=60)
# One lab or classroom behind one NAT can start many sessions at once.
SESSIONS = Rule("sessions", limit=300, window_s=60)
LOGIN = Rule("login", limit=20, window_s=60)


class RateLimitExceeded(HTTPException):
    def __init__(self, rule: Rule, retry_after_s: int) -> None:
        super().__init__(
            status_code=429,
            detail=f"too many {rule.name} requests: at most {rule.limit} per {rule.window_s} s; "
            f"retry in {retry_after_s} s",
            headers={"Retry-After": str(retry_after_s)},
        )


class RateLimiter:
    """Counts hits per (rule, key) in fixed windows; Redis-backed when a URL is given."""

    def __init__(self, redis_url: str | None = None, *, enabled: bool = True) -> None:
        self.enabled = enabled
        self._redis = None
        if redis_url:
            import redis

            self._redis = redis.Redis.from_url(redis_url, socket_timeout=0.5)
        self._lock = threading.Lock()
        self._counts: dict[tuple[str, str, int], int] = {}

    def hit(self, rule: Rule, key: str) -> None:
        """Count one request; raise :class:`RateLimitExceeded` past the rule's limit."""
        if not self.enabled:
            return
        now = time.time()
        window = int(now // rule.window_s)
        retry_after = max(1, int((window + 1) * rule.window_s - now))
        count = self._incr(rule, key, window)
        if count > rule.limit:
            raise RateLimitExceeded(rule, retry_after)

    def _incr(self, rule: Rule, key: str, window: int) -> int:
        if self._redis is not None:
            name = f"vispro:rl:{rule.name}:{key}:{window}"
            try:
                pipe = self._redis.pipeline()
                pipe.incr(name)
                pipe.expire(name, rule.window_s + 1)
                return int(pipe.execute()[0])
            except Exception:  # noqa: BLE001 - Redis down: limits must not take the API down
                pass
        with self._lock:
            if len(self._counts) > 100_000:  # drop old windows
                self._counts = {k: v for k, v in self._counts.items() if k[2] >= window}
            k = (rule.name, key, window)
            self._counts[k] = self._counts.get(k, 0) + 1
            return self._counts[k]


def client_key(request: Request) -> str:
    return request.client.host if request.client else "unknown"


def limit(request: Request, rule: Rule, key: str | None = None) -> None:
    """Apply ``rule`` to this request (no-op when the app has no limiter)."""
    limiter: RateLimiter | None = getattr(request.app.state, "rate_limiter", None)
    if limiter is not None:
        limiter.hit(rule, key or client_key(request))
