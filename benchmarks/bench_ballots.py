"""Ballot throughput: 200 concurrent simulated participants against a real uvicorn server.

Measures ballot submissions per second and p50/p99 latency on loopback with PostgreSQL,
beside a bare endpoint that does one insert with the same stack (FastAPI, the app's
session dependency, SQLAlchemy, psycopg, one commit); the ratio of the two is the protocol's
overhead. Then checks that no ballot was lost or doubled. About 10% of ballots are sent
twice (a client retry after a lost response), which must store nothing new.

    .venv/bin/python benchmarks/bench_ballots.py [--participants 200] [--trials 36]

Creates a fresh database on the PostgreSQL server (``--pg-url``), drops it at the end.
Bounded: at most ``participants x trials`` ballots and ``--timeout-s`` per phase; the
server binds 127.0.0.1 only.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import secrets
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

from pydantic import BaseModel
from sqlalchemy import Column, Integer, MetaData, String, Table, insert

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from backend.db import SessionDep  # noqa: E402

DEFAULT_PG = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
CONDITIONS = ("NO_PROSODY", "RANDOM", "SPEECH_DRIVEN", "GROUND_TRUTH")


# --------------------------------------------------------------------------- server side


BARE = Table(
    "bench_bare",
    MetaData(),
    Column("id", Integer, primary_key=True),
    Column("session_id", Integer),
    Column("trial_index", Integer),
    Column("choice", String(5)),
)


class BareIn(BaseModel):
    session_id: int
    trial_index: int
    choice: str


def bare_insert(body: BareIn, session: SessionDep) -> dict:
    """The baseline: parse a body, one INSERT, one COMMIT, a JSON answer."""
    session.execute(insert(BARE).values(**body.model_dump()))
    session.commit()
    return {"stored": True}


def build_server_app(database_url: str, data_dir: str):
    """The real app plus ``POST /bench/bare``: one insert, same stack."""
    from backend.app import create_app
    from backend.settings import Settings

    app = create_app(
        Settings(environment="test", data_dir=Path(data_dir), database_url=database_url)
    )
    app.add_api_route("/bench/bare", bare_insert, methods=["POST"], status_code=201)

    # the catch-all SPA route was added first; move ours ahead of it
    app.router.routes.insert(0, app.router.routes.pop())
    return app


def serve(args) -> int:
    import uvicorn

    app = build_server_app(args.serve, args.data_dir)
    uvicorn.run(app, host="127.0.0.1", port=args.port, log_level="warning", access_log=False)
    return 0


# --------------------------------------------------------------------------- set-up


def prepare(database_url: str, data_dir: Path) -> dict:
    """Migrate, then create an experimenter, stimuli and an open study (2 x 16 + checks)."""
    from backend.auth import service as auth_service
    from backend.captures.models import Capture, Segment, Stimulus
    from backend.db import make_engine, make_sessionmaker
    from backend.media import MediaStore, register
    from backend.studies import service as study_service
    from backend.studies.schemas import BlockIn, StudyCreate
    from migrations import runner

    runner.upgrade(database_url)
    engine = make_engine(database_url)
    BARE.create(engine)
    store = MediaStore(data_dir / "media")
    with make_sessionmaker(engine)() as s:
        user = auth_service.create_user(
            session=s,
            email="bench@example.org",
            password="bench-password",
            role="experimenter",
            cheap_hash=True,
        )

        def media(data: bytes, kind: str):
            return register(s, store.put_bytes(data), content_type=kind)

        video = media(b"video" + secrets.token_bytes(8), "video/x-matroska")
        cap = Capture(
            name="bench",
            status="processed",
            source="demo",
            video_media_id=video.id,
            width=640,
            height=480,
            n_frames=600,
            fps=30.0,
            duration_s=20.0,
            codec="ffv1",
        )
        s.add(cap)
        s.flush()
        blocks = []
        for k in range(2):
            seg = Segment(
                capture_id=cap.id,
                label=f"S{k + 1}",
                start_s=10.0 * k,
                end_s=10.0 * k + 8,
                start_frame=300 * k,
                n_frames=240,
            )
            s.add(seg)
            s.flush()
            audio = media(b"RIFF" + secrets.token_bytes(16), "audio/wav")
            ids = {}
            for cond in CONDITIONS:
                fap = media(f"{cond}{k}".encode() + secrets.token_bytes(8), "text/plain")
                stim = Stimulus(
                    segment_id=seg.id,
                    condition=cond,
                    variant="default",
                    params={},
                    fap_media_id=fap.id,
                    csv_media_id=fap.id,
                    audio_media_id=audio.id,
                    n_frames=240,
                    fps=30.0,
                )
                s.add(stim)
                s.flush()
                ids[cond] = stim.id
            blocks.append(BlockIn(label=f"S{k + 1}", segment_id=seg.id, stimuli=ids))
        s.commit()
        study = study_service.create_study(
            session=s,
            owner=user,
            study_in=StudyCreate(
                title="bench",
                slug="bench-study",
                blocks=blocks,
                practice_trials=2,
                attention_checks=1,
            ),
        )
        study = study_service.publish_study(session=s, study=study, media_root=data_dir / "media")
        out = {"slug": study.slug, "trials": study_service.trials_per_session(study)}
    engine.dispose()
    return out


# --------------------------------------------------------------------------- load


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[k]


async def _run_phase(base: str, jobs, *, concurrency: int, timeout_s: float):
    """Run ``jobs`` (one coroutine factory per participant) ``concurrency`` at a time."""
    import httpx

    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    latencies: list[float] = []
    statuses: dict[int, int] = {}
    async with httpx.AsyncClient(base_url=base, limits=limits, timeout=30.0) as client:

        async def timed(method, url, **kw):
            t0 = time.perf_counter()
            resp = await client.request(method, url, **kw)
            latencies.append(time.perf_counter() - t0)
            statuses[resp.status_code] = statuses.get(resp.status_code, 0) + 1
            return resp

        t0 = time.perf_counter()
        await asyncio.wait_for(asyncio.gather(*(job(timed) for job in jobs)), timeout_s)
        elapsed = time.perf_counter() - t0
    return latencies, statuses, elapsed


def _summary(name: str, latencies: list[float], elapsed: float, statuses: dict) -> dict:
    return {
        "name": name,
        "requests": len(latencies),
        "seconds": elapsed,
        "per_s": len(latencies) / elapsed,
        "p50_ms": 1000 * statistics.median(latencies),
        "p99_ms": 1000 * _percentile(latencies, 99),
        "statuses": statuses,
    }


async def load(
    base: str, slug: str, *, participants: int, trials: int, timeout_s: float
) -> tuple[list[str], dict, dict]:
    import httpx

    async with httpx.AsyncClient(base_url=base, timeout=30.0) as c:
        tokens = []
        for _ in range(participants):
            r = await c.post(f"/api/studies/{slug}/sessions")
            r.raise_for_status()
            tokens.append(r.json()["token"])

    def participant(token: str, k: int):
        async def run(timed):
            for i in range(trials):
                body = {
                    "trial_index": i,
                    "choice": "left" if (i + k) % 2 else "right",
                    "response_ms": 1800,
                    "plays": 1,
                    "drift": {"mean_ms": 2.0, "max_ms": 9.0, "samples": 240},
                }
                r = await timed("POST", f"/api/sessions/{token}/ballots", json=body)
                assert r.status_code == 201, r.text
                if (i * 7 + k) % 10 == 0:  # a retry after a "lost" response
                    r = await timed("POST", f"/api/sessions/{token}/ballots", json=body)
                    assert r.status_code == 200, r.text

        return run

    lat, st, el = await _run_phase(
        base,
        [participant(t, k) for k, t in enumerate(tokens)],
        concurrency=participants,
        timeout_s=timeout_s,
    )
    ballots = _summary("ballots", lat, el, st)

    def bare(k: int):
        async def run(timed):
            for i in range(trials):
                r = await timed(
                    "POST",
                    "/bench/bare",
                    json={"session_id": k, "trial_index": i, "choice": "left"},
                )
                assert r.status_code == 201, r.text
                if (i * 7 + k) % 10 == 0:
                    await timed(
                        "POST",
                        "/bench/bare",
                        json={"session_id": k, "trial_index": i, "choice": "left"},
                    )

        return run

    lat, st, el = await _run_phase(
        base, [bare(k) for k in range(participants)], concurrency=participants, timeout_s=timeout_s
    )
    return tokens, ballots, _summary("bare insert", lat, el, st)


def verify(database_url: str, tokens: list[str], trials: int) -> dict:
    from sqlalchemy import func, select

    from backend.db import make_engine
    from backend.sessions.models import Ballot, ParticipantSession

    engine = make_engine(database_url)
    with engine.connect() as conn:
        total = conn.scalar(select(func.count()).select_from(Ballot))
        distinct = conn.scalar(
            select(func.count()).select_from(
                select(Ballot.session_id, Ballot.trial_index).distinct().subquery()
            )
        )
        answered = conn.scalar(select(func.sum(ParticipantSession.answered)))
    engine.dispose()
    expected = len(tokens) * trials
    return {
        "expected": expected,
        "stored": total,
        "distinct": distinct,
        "answered_counters": int(answered or 0),
        "ok": total == distinct == expected == answered,
    }


# --------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--participants", type=int, default=200)
    p.add_argument(
        "--trials",
        type=int,
        default=0,
        help="ballots per participant (default: every trial of the study, 36)",
    )
    p.add_argument("--pg-url", default=os.environ.get("VISPRO_BENCH_PG_URL", DEFAULT_PG))
    p.add_argument("--port", type=int, default=18765)
    p.add_argument("--timeout-s", type=float, default=300.0)
    p.add_argument("--serve", help=argparse.SUPPRESS)  # internal: run the server
    p.add_argument("--data-dir", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.serve:
        return serve(args)
    if not 1 <= args.participants <= 1000:
        p.error("--participants must be 1..1000")

    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    name = f"vispro_bench_{uuid.uuid4().hex[:8]}"
    admin = create_engine(args.pg_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    url = make_url(args.pg_url).set(database=name).render_as_string(hide_password=False)
    server = None
    try:
        with tempfile.TemporaryDirectory() as data_dir:
            info = prepare(url, Path(data_dir))
            trials = min(args.trials or info["trials"], info["trials"])
            server = subprocess.Popen(
                [
                    sys.executable,
                    __file__,
                    "--serve",
                    url,
                    "--data-dir",
                    data_dir,
                    "--port",
                    str(args.port),
                ],
                cwd=ROOT,
            )
            base = f"http://127.0.0.1:{args.port}"
            _wait_ready(base)
            tokens, ballots, bare = asyncio.run(
                load(
                    base,
                    info["slug"],
                    participants=args.participants,
                    trials=trials,
                    timeout_s=args.timeout_s,
                )
            )
            check = verify(url, tokens, trials)
    finally:
        if server is not None:
            server.terminate()
            server.wait(10)
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()

    print(
        f"{args.participants} concurrent participants x {trials} ballots "
        f"(+~10% retries), uvicorn on 127.0.0.1, PostgreSQL"
    )
    for row in (ballots, bare):
        print(
            f"  {row['name']:<12} {row['requests']:6d} requests in {row['seconds']:6.2f} s: "
            f"{row['per_s']:7.1f}/s  p50 {row['p50_ms']:6.1f} ms  p99 {row['p99_ms']:6.1f} ms"
            f"  statuses {row['statuses']}"
        )
    ratio = ballots["per_s"] / bare["per_s"]
    print(
        f"  ratio ballots/bare: {ratio:.2f} (target >= 0.5); ballot p99 "
        f"{ballots['p99_ms']:.1f} ms (target < 100)"
    )
    print(
        f"  stored {check['stored']} of {check['expected']} ballots, "
        f"{check['distinct']} distinct (session, trial), session counters "
        f"{check['answered_counters']}: {'OK' if check['ok'] else 'MISMATCH'}"
    )
    return 0 if check["ok"] else 1


def _wait_ready(base: str, *, timeout_s: float = 30.0) -> None:
    import httpx

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{base}/api/health", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.2)
    raise RuntimeError(f"the server at {base} did not start within {timeout_s} s")


if __name__ == "__main__":
    sys.exit(main())
