#!/usr/bin/env python3
"""The scaled set-up under load: 2 API processes, 1 then 2 workers busy with captures, and
500 simulated participants; then the database is checked: every acknowledged ballot stored
exactly once.

Runs against a private PostgreSQL and Redis it starts (never the machine's shared ones), on
loopback only::

    .venv/bin/python benchmarks/load_scaled.py --participants 500 --think-s 2 \
        --out /tmp/load_scaled.json

Phases: workers=1, then a second worker joins (same study, new participants). During each
phase a thread keeps every worker busy: it uploads small synthetic captures through the
captures API as the admin and asks for a re-run (``POST /api/captures/{id}/process``) of each
one whose job finished. The study is the ``vispro demo`` one (a synthetic capture processed
end to end, run on the scaled database) unless ``--synthetic-study`` builds a small one
directly (benchmarks/load_study.py, seconds instead of minutes).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.cpu import group_cpu_s, postgres_cpu_s  # noqa: E402
from benchmarks.load_participants import run_load  # noqa: E402
from benchmarks.load_study import build_study, check_exactly_once, stored_ballots  # noqa: E402
from scripts.scaled import Scaled  # noqa: E402
from tests.load.services import PrivatePostgres, PrivateRedis, free_port  # noqa: E402

TARGET_BALLOT_P99_MS = 200.0


class CaptureChurn(threading.Thread):
    """Keeps the workers processing: re-submits each capture whose last job is done."""

    def __init__(self, base_url: str, token: str, capture_ids: list[int]) -> None:
        super().__init__(daemon=True)
        self.client = httpx.Client(
            base_url=base_url, timeout=30, headers={"Authorization": f"Bearer {token}"}
        )
        self.capture_ids = capture_ids
        self.stop_event = threading.Event()
        self.done_jobs: set[int] = set()
        self.failed_jobs: set[int] = set()
        self.baseline: set[int] = set()

    def _poll(self, cid: int) -> list[dict]:
        jobs = self.client.get(f"/api/captures/{cid}/jobs").json()
        for job in jobs:
            if job["status"] == "done":
                self.done_jobs.add(job["id"])
            elif job["status"] == "failed":
                self.failed_jobs.add(job["id"])
        return jobs

    def run(self) -> None:
        for cid in self.capture_ids:  # what earlier phases did is not this phase's
            self._poll(cid)
        self.baseline = set(self.done_jobs)
        while not self.stop_event.is_set():
            for cid in self.capture_ids:
                if all(j["status"] in ("done", "failed") for j in self._poll(cid)):
                    self.client.post(f"/api/captures/{cid}/process")
            self.stop_event.wait(0.5)

    @property
    def done_this_phase(self) -> int:
        return len(self.done_jobs - self.baseline)

    def stop(self) -> None:
        self.stop_event.set()
        self.join(timeout=10)
        self.client.close()


def _upload_captures(
    base_url: str, token: str, *, n: int, seconds: float, scratch: Path
) -> list[int]:
    from worker.synth import render_capture

    ids = []
    with httpx.Client(
        base_url=base_url, timeout=120, headers={"Authorization": f"Bearer {token}"}
    ) as client:
        for seed in range(n):
            synth = render_capture(
                scratch / f"c{seed}", seconds=seconds, seed=100 + seed, noise=False
            )
            files = {
                "video": ("capture.mkv", synth.video_path.read_bytes(), "video/x-matroska"),
                "audio": ("speech.wav", synth.audio_path.read_bytes(), "audio/wav"),
            }
            r = client.post("/api/captures", files=files, data={"name": f"churn {seed}"})
            r.raise_for_status()
            ids.append(r.json()["id"])
    return ids


def _demo_study(scaled: Scaled) -> dict:
    env = scaled.env()
    out = subprocess.run(
        [
            str(ROOT / ".venv" / "bin" / "vispro"),
            "demo",
            "--data-dir",
            str(scaled.data_dir),
            "--json",
        ],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if out.returncode != 0:
        raise SystemExit(f"vispro demo failed ({out.returncode}): {out.stderr.strip()}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _cpu_split(scaled) -> dict[str, float]:
    """CPU seconds so far of the API processes, the workers, PostgreSQL and this process
    (the load generator and the churn thread)."""
    return {
        "api": sum(group_cpu_s(p.pid) for p in scaled.api_procs),
        "workers": sum(group_cpu_s(p.pid) for p in scaled.worker_procs),
        "postgres": postgres_cpu_s(),
        "load_generator": time.process_time(),
    }


def _phase(
    scaled,
    study_slug,
    study_id,
    admin_token,
    capture_ids,
    *,
    participants,
    think_s,
    name,
    time_limit_s,
    arrival_s,
) -> dict:
    churn = CaptureChurn(scaled.base_url, admin_token, capture_ids)
    churn.start()
    t0 = time.perf_counter()
    cpu0 = _cpu_split(scaled)
    result = asyncio.run(
        run_load(
            scaled.base_url,
            study_slug,
            participants=participants,
            concurrency=participants,
            time_limit_s=time_limit_s,
            seed=len(name),
            think_s=think_s,
            id_prefix=name,
            arrival_s=arrival_s,
        )
    )
    cpu1 = _cpu_split(scaled)
    churn.stop()
    summary = result.summary()
    wall = time.perf_counter() - t0
    # where the two cores went during the phase (seconds of CPU per second of wall time)
    summary["cores_used"] = {k: round((cpu1[k] - cpu0[k]) / wall, 2) for k in cpu0}
    check = check_exactly_once(result.acked, stored_ballots(scaled.database_url, study_id))
    summary["db_check"] = {
        "acknowledged": len(result.acked),
        "lost": len(check["lost"]),
        "doubled": len(check["doubled"]),
        "wrong_choice": len(check["wrong_choice"]),
    }
    summary["capture_jobs_done_during_phase"] = churn.done_this_phase
    summary["capture_jobs_failed"] = len(churn.failed_jobs)
    summary["phase_wall_s"] = round(time.perf_counter() - t0, 1)
    ballot = summary["endpoints"].get("POST ballot", {})
    summary["ballot_p99_target_met"] = ballot.get("p99_ms", 1e9) < TARGET_BALLOT_P99_MS
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=500)
    parser.add_argument(
        "--think-s", type=float, default=2.0, help="mean pause before each answer (0: saturation)"
    )
    parser.add_argument(
        "--arrival-s",
        type=float,
        default=0.0,
        help="participants arrive uniformly over this many seconds (0: all at once)",
    )
    parser.add_argument("--api-processes", type=int, default=2)
    parser.add_argument("--captures", type=int, default=3, help="synthetic captures to churn")
    parser.add_argument("--capture-seconds", type=float, default=10.0)
    parser.add_argument(
        "--synthetic-study",
        action="store_true",
        help="build a small study directly instead of running vispro demo",
    )
    parser.add_argument("--time-limit", type=float, default=400.0)
    parser.add_argument("--data-dir", type=Path, default=Path("/tmp/vispro-load-scaled"))
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = parser.parse_args(argv)
    # SIGTERM (a CI timeout, kill PID) still runs the clean-up below
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))

    pg = PrivatePostgres().start()
    redis = PrivateRedis().start()
    data_dir = args.data_dir / time.strftime("run-%Y%m%d-%H%M%S")  # never reuse old media
    scaled = Scaled(
        data_dir,
        port=free_port(8700),
        api_processes=args.api_processes,
        workers=1,
        database="vispro_load_scaled",
        redis_url=redis.url,
        pg_server_url=pg.server_url,
        extra_env={"VISPRO_RATE_LIMITS_ENABLED": "false"},
    )
    report: dict = {
        "command": "benchmarks/load_scaled.py " + " ".join(argv or sys.argv[1:]),
        "machine": {"cpus": os.cpu_count(), "load_avg_at_start": os.getloadavg()},
    }
    try:
        scaled.start(timeout_s=120)
        built = build_study(
            database_url=scaled.database_url, media_dir=scaled.data_dir / "media", slug="load"
        )
        if args.synthetic_study:
            slug, study_id = built.slug, built.study_id
        else:
            t0 = time.perf_counter()
            demo = _demo_study(scaled)
            slug, study_id = demo["slug"], demo["study_id"]
            report["vispro_demo_s"] = round(time.perf_counter() - t0, 1)
        trials = httpx.post(
            f"{scaled.base_url}/api/studies/{slug}/sessions", json={"external_id": "probe"}
        ).json()["trial_count"]
        report["study"] = {"slug": slug, "trials_per_session": trials}
        capture_ids = _upload_captures(
            scaled.base_url,
            built.admin_token,
            n=args.captures,
            seconds=args.capture_seconds,
            scratch=data_dir / "synth",
        )
        phases = {}
        for workers in (1, 2):
            if workers == 2:
                scaled.start_worker()
                time.sleep(3.0)
            phases[f"workers={workers}"] = _phase(
                scaled,
                slug,
                study_id,
                built.admin_token,
                capture_ids,
                participants=args.participants,
                think_s=args.think_s,
                name=f"w{workers}",
                time_limit_s=args.time_limit,
                arrival_s=args.arrival_s,
            )
            report["phases"] = phases
            print(
                json.dumps({f"workers={workers}": phases[f"workers={workers}"]}, indent=2),
                flush=True,
            )
        report["machine"]["load_avg_at_end"] = os.getloadavg()
    finally:
        scaled.stop()
        redis.stop()
        pg.destroy()
    if args.out:
        args.out.write_text(json.dumps(report, indent=2))
    ok = all(
        p["db_check"]["lost"] == p["db_check"]["doubled"] == 0
        for p in report.get("phases", {}).values()
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
