"""schemathesis against the OpenAPI schema, through the ASGI app: no server error (5xx).

Bounded: a few generated cases per operation, logged in as an experimenter with a bearer
token and with a real study in the database, so that routes get past their 401/404 checks.
(schemathesis' pytest plugin does not load under this pytest, so the cases are drawn with
hypothesis directly from each operation's strategy.)
"""

from __future__ import annotations

import schemathesis
from conftest import login, make_user
from fastapi.testclient import TestClient

from tests.schemathesis_setup import run_cases

MAX_EXAMPLES = 3


def test_no_server_errors(app, db, stimuli, body_for):
    user = make_user(db)
    with TestClient(app) as c:
        login(c, user)
        c.post("/api/studies", json=body_for(stimuli, slug="fuzz-study"))
        token = c.post("/api/auth/tokens", json={"name": "fuzz"}).json()["token"]
    schema = schemathesis.openapi.from_asgi("/api/openapi.json", app)
    headers = {"Authorization": f"Bearer {token}"}
    failures: list[str] = []

    def check(case):
        response = case.call(headers=headers)
        if response.status_code >= 500:
            failures.append(
                f"{case.method} {case.formatted_path} -> "
                f"{response.status_code}: {response.text[:200]}"
            )

    n_ops = run_cases(schema, check, max_examples=MAX_EXAMPLES)
    assert n_ops >= 20
    assert failures == []
