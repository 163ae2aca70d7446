#!/usr/bin/env python3
"""Load generator: simulated participants speaking the participant protocol.

Each simulated participant starts a session, fetches each trial and the media the participant
page loads for it (each distinct URL once, as a browser cache would), posts a ballot per
trial and completes. Ballots are retried on connection errors and 5xx with backoff, exactly
as the browser's retry queue does; a ballot counts as acknowledged when the server answered
201 or 200. The run prints sessions
and ballots per second, p50/p95/p99 latency per endpoint and the errors, and returns the
acknowledged ballots so a caller can check the database: every one stored exactly once.

Loopback only, bounded in participants and time::

    .venv/bin/python benchmarks/load_participants.py --base-url http://127.0.0.1:8100 \
        --slug demo --participants 500 --concurrency 500 --time-limit 300 --think-s 2

``--think-s`` is the mean pause before each answer (uniform in 0.5x..1.5x): a real
participant watches two heads for seconds per trial; 0 measures the server at saturation.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import random
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from urllib.parse import urlparse

import numpy as np

try:  # run as a script (benchmarks/ on sys.path) or imported as benchmarks.load_participants
    from load_http import HttpError, HttpPool
except ImportError:  # pragma: no cover
    from benchmarks.load_http import HttpError, HttpPool

LOOPBACK = {"127.0.0.1", "localhost", "::1", "[::1]"}


@dataclass
class LoadResult:
    started: int = 0
    completed: int = 0
    acked: dict[tuple[str, int], str] = field(default_factory=dict)  # -> acknowledged choice
    latencies: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    errors: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    retries: int = 0
    wall_s: float = 0.0
    statuses: dict[str, dict[int, int]] = field(
        default_factory=lambda: defaultdict(lambda: defaultdict(int))
    )
    #: when each ballot was sent, in seconds since the run began (parallel to its latency)
    ballot_sent_s: list[float] = field(default_factory=list)
    t0: float = field(default_factory=time.perf_counter)

    def ballot_p99_by_window(self, window_s: float = 10.0) -> list[dict]:
        """The ballots' p99 per ``window_s`` of the run: where in time the tail is."""
        sent = np.asarray(self.ballot_sent_s)
        latency = np.asarray(self.latencies.get("POST ballot", [])) * 1000.0
        windows = []
        for start in np.arange(0.0, float(sent.max(initial=0.0)) + window_s, window_s):
            inside = latency[(sent >= start) & (sent < start + window_s)]
            if inside.size:
                windows.append(
                    {
                        "from_s": float(start),
                        "n": int(inside.size),
                        "p99_ms": round(float(np.percentile(inside, 99)), 1),
                    }
                )
        return windows

    def summary(self) -> dict:
        endpoints = {}
        for name, values in sorted(self.latencies.items()):
            arr = np.asarray(values) * 1000.0
            endpoints[name] = {
                "n": int(arr.size),
                "p50_ms": round(float(np.percentile(arr, 50)), 2),
                "p95_ms": round(float(np.percentile(arr, 95)), 2),
                "p99_ms": round(float(np.percentile(arr, 99)), 2),
            }
        return {
            "participants_started": self.started,
            "participants_completed": self.completed,
            "ballots_acknowledged": len(self.acked),
            "wall_s": round(self.wall_s, 2),
            "sessions_per_s": round(self.completed / self.wall_s, 2) if self.wall_s else 0.0,
            "ballots_per_s": round(len(self.acked) / self.wall_s, 1) if self.wall_s else 0.0,
            "retries": self.retries,
            "statuses": {k: dict(sorted(v.items())) for k, v in sorted(self.statuses.items())},
            "errors": dict(self.errors),
            "endpoints": endpoints,
            "ballot_p99_by_10s": self.ballot_p99_by_window(),
        }


def _media_urls(trial: dict) -> list[str]:
    """The files the participant page loads for a trial (frontend/src/player/media.ts):
    each head's FAP stream as CSV and the audio clip. (The ``.fap`` form is for other
    tools; a browser never fetches it.)"""
    return [trial["left"]["csv_url"], trial["right"]["csv_url"], trial["audio_url"]]


async def _request(client, result, name, method, url, *, deadline, retry=True, **kwargs):
    delay = 0.05
    while True:
        t0 = time.perf_counter()
        try:
            resp = await client.request(method, url, **kwargs)
        except HttpError as exc:
            result.errors[f"{name}: {type(exc).__name__}"] += 1
            resp = None
        else:
            result.latencies[name].append(time.perf_counter() - t0)
            if name == "POST ballot":
                result.ballot_sent_s.append(t0 - result.t0)
            result.statuses[name][resp.status_code] += 1
            if resp.status_code < 500:
                return resp
            result.errors[f"{name}: HTTP {resp.status_code}"] += 1
        if not retry or time.monotonic() > deadline:
            return resp
        result.retries += 1
        await asyncio.sleep(delay * (0.5 + random.random()))
        delay = min(delay * 2, 2.0)


async def _participant(
    client, result, slug, index, deadline, rng, think_s=0.0, id_prefix="load"
) -> None:
    resp = await _request(
        client,
        result,
        "POST sessions",
        "POST",
        f"/api/studies/{slug}/sessions",
        json={"external_id": f"{id_prefix}-{index}"},
        deadline=deadline,
    )
    if resp is None or resp.status_code not in (200, 201):
        result.errors["session not started"] += 1
        return
    result.started += 1
    session = resp.json()
    token = session["token"]
    await _request(
        client, result, "GET session", "GET", f"/api/sessions/{token}", deadline=deadline
    )
    fetched: set[str] = set()
    for trial_index in range(session["trial_count"]):
        resp = await _request(
            client,
            result,
            "GET trial",
            "GET",
            f"/api/sessions/{token}/trials/{trial_index}",
            deadline=deadline,
        )
        if resp is None or resp.status_code != 200:
            result.errors["trial not fetched"] += 1
            return
        for url in _media_urls(resp.json()):
            if url not in fetched:
                fetched.add(url)
                await _request(client, result, "GET media", "GET", url, deadline=deadline)
        if think_s > 0:
            await asyncio.sleep(think_s * rng.uniform(0.5, 1.5))
        ballot = {
            "trial_index": trial_index,
            "choice": rng.choice(("left", "right")),
            "response_ms": int(rng.uniform(800, 4000)),
            "plays": 1,
            "drift": {
                "mean_ms": round(rng.uniform(0, 5), 2),
                "max_ms": round(rng.uniform(5, 20), 2),
                "samples": 300,
                "dropped_frames": rng.randrange(3),
            },
        }
        resp = await _request(
            client,
            result,
            "POST ballot",
            "POST",
            f"/api/sessions/{token}/ballots",
            json=ballot,
            deadline=deadline,
        )
        if resp is not None and resp.status_code in (200, 201):
            result.acked[(token, trial_index)] = ballot["choice"]
        else:
            code = None if resp is None else resp.status_code
            result.errors[f"ballot not acknowledged ({code})"] += 1
    resp = await _request(
        client,
        result,
        "POST complete",
        "POST",
        f"/api/sessions/{token}/complete",
        deadline=deadline,
    )
    if resp is not None and resp.status_code == 200:
        result.completed += 1


async def run_load(
    base_url: str,
    slug: str,
    *,
    participants: int,
    concurrency: int,
    time_limit_s: float = 300.0,
    seed: int = 0,
    think_s: float = 0.0,
    id_prefix: str = "load",
    arrival_s: float = 0.0,
) -> LoadResult:
    """Run ``participants`` simulated participants, ``concurrency`` at a time.

    ``arrival_s`` spreads their arrivals uniformly over that many seconds (0: all at the
    same instant, a herd no real study sees; a panel's launch brings tens per second).
    """
    parsed = urlparse(base_url)
    host = parsed.hostname or ""
    if host not in LOOPBACK and not host.startswith("127."):
        raise SystemExit(f"refusing to load {host}: the load generator targets loopback only")
    result = LoadResult()
    sem = asyncio.Semaphore(concurrency)
    deadline = time.monotonic() + time_limit_s
    client = HttpPool(host, parsed.port or 80, max_connections=concurrency, timeout_s=30.0)
    try:

        async def one(i: int) -> None:
            if arrival_s > 0:
                await asyncio.sleep(arrival_s * i / participants)
            async with sem:
                if time.monotonic() < deadline:
                    await _participant(
                        client,
                        result,
                        slug,
                        i,
                        deadline,
                        random.Random(seed * 1_000_003 + i),
                        think_s=think_s,
                        id_prefix=id_prefix,
                    )

        result.t0 = time.perf_counter()
        await asyncio.gather(*(one(i) for i in range(participants)))
        result.wall_s = time.perf_counter() - result.t0
    finally:
        await client.aclose()
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Simulated participants (loopback only).")
    parser.add_argument("--base-url", default="http://127.0.0.1:8100")
    parser.add_argument("--slug", required=True)
    parser.add_argument("--participants", type=int, default=200)
    parser.add_argument("--concurrency", type=int, default=200)
    parser.add_argument("--time-limit", type=float, default=300.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--think-s",
        type=float,
        default=0.0,
        help="mean pause before each answer, seconds (0: saturation)",
    )
    parser.add_argument(
        "--arrival-s", type=float, default=0.0, help="spread arrivals over this many seconds"
    )
    args = parser.parse_args(argv)
    result = asyncio.run(
        run_load(
            args.base_url,
            args.slug,
            participants=args.participants,
            concurrency=args.concurrency,
            time_limit_s=args.time_limit,
            seed=args.seed,
            think_s=args.think_s,
            arrival_s=args.arrival_s,
        )
    )
    print(json.dumps(result.summary(), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
