#!/usr/bin/env python3
"""Fault figures of the scaled set-up, from one run (the tests in tests/load/test_faults.py
assert the behaviour; this prints how long things take).

    .venv/bin/python benchmarks/fault_scaled.py --participants 100 --out /tmp/faults.json

1. PostgreSQL stopped for ``--pg-down-s`` while participants vote: the 503s (count, the
   slowest), how long after PostgreSQL is back the API answers 200 again, and the ballots:
   acknowledged vs stored, lost, doubled.
2. Redis restarted (no persistence: every queued task lost) with three capture jobs queued or
   running: seconds until all are done, and their attempts.
3. A worker SIGKILLed mid-job: seconds from the kill until the job is done by a new worker.

Private PostgreSQL and Redis servers (tests/load/services.py), heartbeat 0.5 s and a job
stale after 3 s (production defaults: 5 s and 30 s).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.load_participants import run_load  # noqa: E402
from benchmarks.load_study import build_study, check_exactly_once, stored_ballots  # noqa: E402
from scripts.scaled import Scaled  # noqa: E402
from tests.load.services import PrivatePostgres, PrivateRedis, free_port  # noqa: E402

FAST_JOBS = {
    "VISPRO_JOB_HEARTBEAT_S": "0.5",
    "VISPRO_JOB_STALE_AFTER_S": "3",
    "VISPRO_RATE_LIMITS_ENABLED": "false",
}


def _files(synth) -> dict:
    return {
        "video": ("capture.mkv", synth.video_path.read_bytes(), "video/x-matroska"),
        "audio": ("speech.wav", synth.audio_path.read_bytes(), "audio/wav"),
    }


def _wait_jobs(admin: httpx.Client, ids: list[int], *, timeout_s: float) -> list[dict]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        jobs = [admin.get(f"/api/jobs/{i}").json() for i in ids]
        if all(j["status"] in ("done", "failed") for j in jobs):
            return jobs
        time.sleep(0.1)
    raise SystemExit(f"jobs {ids} did not finish in {timeout_s} s")


def pg_restart(scaled, study, pg, *, participants: int, down_s: float) -> dict:
    probe = httpx.post(f"{scaled.base_url}/api/studies/{study.slug}/sessions", json={}).json()[
        "token"
    ]
    out: dict = {}
    voters = threading.Thread(
        target=lambda: out.update(
            result=asyncio.run(
                run_load(
                    scaled.base_url,
                    study.slug,
                    participants=participants,
                    concurrency=participants,
                    time_limit_s=120,
                    seed=5,
                    think_s=0.2,
                    id_prefix="pg",
                )
            )
        )
    )
    voters.start()
    time.sleep(3.0)
    pg.stop(mode="fast")
    probes = []
    t_down = time.monotonic()
    while time.monotonic() - t_down < down_s:
        t0 = time.perf_counter()
        r = httpx.get(f"{scaled.base_url}/api/sessions/{probe}", timeout=10)
        probes.append((r.status_code, time.perf_counter() - t0))
        time.sleep(0.1)
    pg.start()
    t_up = time.monotonic()
    while httpx.get(f"{scaled.base_url}/api/sessions/{probe}", timeout=10).status_code != 200:
        time.sleep(0.05)
    recovered_s = time.monotonic() - t_up
    voters.join()
    result = out["result"]
    summary = result.summary()
    check = check_exactly_once(result.acked, stored_ballots(scaled.database_url, study.study_id))
    n503 = sum(c.get(503, 0) for c in summary["statuses"].values())
    return {
        "postgres_down_s": down_s,
        "probe_answers_while_down": sorted({s for s, _ in probes}),
        "probe_503_slowest_ms": round(max(t for _, t in probes) * 1000, 1),
        "participant_requests_answered_503": n503,
        "api_200_again_after_postgres_up_s": round(recovered_s, 2),
        "participants_completed": summary["participants_completed"],
        "ballots_acknowledged": len(result.acked),
        "ballots_lost": len(check["lost"]),
        "ballots_doubled": len(check["doubled"]),
        "retries": summary["retries"],
    }


def redis_restart(scaled, admin, redis, captures) -> dict:
    ids = [admin.post("/api/captures", files=_files(c)).json()["jobs"][0]["id"] for c in captures]
    while not any(admin.get(f"/api/jobs/{i}").json()["status"] == "running" for i in ids):
        time.sleep(0.05)
    redis.restart(down_s=1.0)
    t0 = time.monotonic()
    jobs = _wait_jobs(admin, ids, timeout_s=120)
    return {
        "jobs": len(ids),
        "all_done_after_restart_s": round(time.monotonic() - t0, 2),
        "statuses": sorted({j["status"] for j in jobs}),
        "attempts": [j["attempts"] for j in jobs],
    }


def worker_kill(scaled, admin, capture) -> dict:
    r = admin.post("/api/captures", files=_files(capture)).json()
    job_id = r["jobs"][0]["id"]
    while (job := admin.get(f"/api/jobs/{job_id}").json())["progress"] == 0:
        time.sleep(0.02)
    progress_at_kill = f"{job['progress']}/{job['progress_total']}"
    for worker in scaled.worker_procs:
        scaled.kill(worker)
    t0 = time.monotonic()
    if admin.get(f"/api/jobs/{job_id}").json()["status"] != "running":
        raise SystemExit(
            f"the job was not running at the kill: {admin.get(f'/api/jobs/{job_id}').json()}"
        )
    scaled.start_worker()
    (job,) = _wait_jobs(admin, [job_id], timeout_s=120)
    return {
        "frames_tracked_at_kill": progress_at_kill,
        "done_after_kill_s": round(time.monotonic() - t0, 2),
        "status": job["status"],
        "attempts": job["attempts"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=100)
    parser.add_argument("--pg-down-s", type=float, default=3.0)
    parser.add_argument("--data-dir", type=Path, default=Path("/tmp/vispro-fault-scaled"))
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    from worker.synth import render_capture

    data_dir = args.data_dir / time.strftime("run-%Y%m%d-%H%M%S")
    captures = [
        render_capture(
            data_dir / "synth" / f"c{s}", seconds=8.0 if s < 24 else 40.0, seed=s, noise=False
        )
        for s in (21, 22, 23, 24)
    ]
    pg, redis = PrivatePostgres().start(), PrivateRedis().start()
    scaled = Scaled(
        data_dir,
        port=free_port(8800),
        api_processes=2,
        workers=1,
        database="vispro_fault_scaled",
        redis_url=redis.url,
        pg_server_url=pg.server_url,
        extra_env=FAST_JOBS,
    )
    report: dict = {"command": "benchmarks/fault_scaled.py " + " ".join(argv or sys.argv[1:])}
    try:
        scaled.start(timeout_s=120)
        study = build_study(
            database_url=scaled.database_url, media_dir=data_dir / "media", slug="faults"
        )
        report["postgres_restart"] = pg_restart(
            scaled, study, pg, participants=args.participants, down_s=args.pg_down_s
        )
        print(json.dumps(report["postgres_restart"]), flush=True)
        with httpx.Client(
            base_url=scaled.base_url,
            timeout=60,
            headers={"Authorization": f"Bearer {study.admin_token}"},
        ) as admin:
            report["redis_restart"] = redis_restart(scaled, admin, redis, captures[:3])
            print(json.dumps(report["redis_restart"]), flush=True)
            report["worker_sigkill"] = worker_kill(scaled, admin, captures[3])
            print(json.dumps(report["worker_sigkill"]), flush=True)
    finally:
        scaled.stop()
        redis.stop()
        pg.destroy()
    if args.out:
        args.out.write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
