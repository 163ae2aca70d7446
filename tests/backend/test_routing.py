"""Every synchronous route takes one worker-thread hop (backend/routing.py)."""

from __future__ import annotations

import fastapi.routing
import pytest

import backend.routing


@pytest.fixture
def hops(monkeypatch) -> dict[str, int]:
    """Counts the threadpool hops FastAPI takes itself and the ones OneHopRoute takes."""
    counts = {"fastapi": 0, "one_hop": 0}

    def counting(name, original):
        async def run(func, *args, **kwargs):
            counts[name] += 1
            return await original(func, *args, **kwargs)

        return run

    monkeypatch.setattr(
        fastapi.routing,
        "run_in_threadpool",
        counting("fastapi", fastapi.routing.run_in_threadpool),
    )
    monkeypatch.setattr(
        backend.routing,
        "run_in_threadpool",
        counting("one_hop", backend.routing.run_in_threadpool),
    )
    return counts


def test_a_participant_route_is_one_hop_with_its_answer_validated(client, open_study, hops):
    token = client.post(f"/api/studies/{open_study['slug']}/sessions").json()["token"]
    hops.update(fastapi=0, one_hop=0)
    answer = client.get(f"/api/sessions/{token}")
    assert answer.status_code == 200 and answer.json()["token"] == token
    # the endpoint on the threadpool once; its answer validated on the event loop (FastAPI
    # alone would have taken a second hop for the response model)
    assert hops == {"fastapi": 0, "one_hop": 1}


def test_the_apps_own_and_experimenter_routes_are_one_hop_too(exp_client, open_study, hops):
    assert exp_client.get("/api/health").status_code == 200
    assert hops == {"fastapi": 0, "one_hop": 1}
    listed = exp_client.get("/api/studies")
    assert listed.status_code == 200 and [s["slug"] for s in listed.json()] == [open_study["slug"]]
    # (its dependencies, the database session and the user, hop on their own as before)
    assert hops == {"fastapi": 0, "one_hop": 2}


def _api_routes(routes):
    """Every APIRoute of the app, through the routers it includes."""
    for route in routes:
        included = getattr(route, "original_router", None)
        if included is not None:
            yield from _api_routes(included.routes)
        elif isinstance(route, fastapi.routing.APIRoute):
            yield route


def test_every_route_of_the_app_is_a_one_hop_route(app):
    routes = list(_api_routes(app.routes))
    assert len(routes) > 40  # the whole API, not only the app's own three routes
    assert [r.path for r in routes if not isinstance(r, backend.routing.OneHopRoute)] == []
