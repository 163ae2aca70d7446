"""Drawing schemathesis cases operation by operation, shared by the schema fuzz tests.

schemathesis' pytest plugin does not load under this pytest, so tests/backend/test_schemathesis.py
(through the ASGI app) and tests/load/test_live.py (against the live scaled set-up) draw the
cases with hypothesis directly from each operation's strategy, with the same bounded, seeded
settings. Imported as ``tests.schemathesis_setup``: the conftest.py of both directories puts
the repository root on ``sys.path``.
"""

from __future__ import annotations

from collections.abc import Callable

from hypothesis import HealthCheck, given, settings


def run_cases(
    schema,
    check: Callable[[object], None],
    *,
    max_examples: int,
    skip: Callable[[object], bool] = lambda operation: False,
) -> int:
    """Call ``check(case)`` on up to ``max_examples`` cases of every operation of ``schema``.

    The draw is derandomised and keeps no example database, so a run is repeatable; no
    deadline and no health check, since a case is a whole HTTP request. Operations for which
    ``skip(operation)`` is true are left out. Returns how many operations were run.
    """
    n_ops = 0
    for result in schema.get_all_operations():
        operation = result.ok()
        if skip(operation):
            continue
        n_ops += 1

        @given(case=operation.as_strategy())
        @settings(
            max_examples=max_examples,
            deadline=None,
            derandomize=True,
            database=None,
            suppress_health_check=list(HealthCheck),
        )
        def run(case):
            check(case)

        run()
    return n_ops
