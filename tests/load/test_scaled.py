"""The scaled set-up under load: 2 API processes, a worker processing captures, 50 simulated
participants speaking the participant protocol; every acknowledged ballot stored once."""

from __future__ import annotations

import asyncio
import concurrent.futures
import time

from benchmarks.load_participants import run_load
from benchmarks.load_study import check_exactly_once, stored_ballots

from .conftest import capture_files


def _in_thread(coro):
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        return pool.submit(asyncio.run, coro).result()


PARTICIPANTS = 50


def test_fifty_participants_every_acknowledged_ballot_stored_exactly_once(
    scaled_factory, synthetic_captures
):
    dep = scaled_factory(api_processes=2, workers=1, n_segments=1)
    with dep.client("admin") as admin:
        # the worker processes a capture while the participants vote
        r = admin.post(
            "/api/captures",
            files=capture_files(synthetic_captures[0]),
            data={"name": "busy worker"},
        )
        assert r.status_code == 201, r.text
        job_id = r.json()["jobs"][0]["id"]
        # In a thread of its own: an earlier browser test may leave an event loop running on
        # this one, and asyncio.run() refuses to nest.
        result = _in_thread(
            run_load(
                dep.base_url,
                dep.study.slug,
                participants=PARTICIPANTS,
                concurrency=PARTICIPANTS,
                time_limit_s=50,
                seed=1,
            )
        )
        summary = result.summary()
        n_trials = dep.study.trials_per_session
        assert n_trials == 19  # 2 practice + 1 block x (16 pairs + 1 attention check)
        assert summary["participants_completed"] == PARTICIPANTS, summary
        assert summary["ballots_acknowledged"] == PARTICIPANTS * n_trials
        assert summary["errors"] == {}, summary["errors"]
        check = check_exactly_once(
            result.acked, stored_ballots(dep.database_url, dep.study.study_id)
        )
        assert (check["lost"], check["doubled"], check["wrong_choice"]) == ([], [], [])
        assert check["stored"] == PARTICIPANTS * n_trials
        # the capture job finished too, once
        deadline = time.monotonic() + 40
        while (job := admin.get(f"/api/jobs/{job_id}").json())["status"] not in ("done", "failed"):
            assert time.monotonic() < deadline, job
            time.sleep(0.2)
        assert (job["status"], job["attempts"]) == ("done", 1), job
