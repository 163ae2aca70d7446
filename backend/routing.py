"""The route class of every router: one worker-thread hop per synchronous route, not two.

FastAPI runs a synchronous (``def``) endpoint on the threadpool, then validates its return
value against the ``response_model`` on the threadpool *again* (``serialize_response``
with ``is_coroutine=False``). The second hop waits in the threadpool's queue (40 threads,
first come first served) behind every request that arrived while the endpoint ran: when
500 participants started a session at once, each one's answer waited for the whole crowd's
endpoints to run first, and no answer left the server before 2.4 s, all of them within the
next 0.5 s (docs/deploy.md, "Measured").

:class:`OneHopRoute` hands FastAPI an ``async`` endpoint that runs the synchronous one on
the threadpool itself; FastAPI then validates the answer on the event loop at once. The
endpoint's signature, name and documentation are unchanged (``functools.wraps``), so the
OpenAPI schema and the dependencies are the same.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any

from fastapi.routing import APIRoute
from starlette.concurrency import run_in_threadpool


def _on_threadpool(endpoint: Callable[..., Any]) -> Callable[..., Any]:
    @functools.wraps(endpoint)
    async def run(**kwargs: Any) -> Any:
        return await run_in_threadpool(endpoint, **kwargs)

    return run


class OneHopRoute(APIRoute):
    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        if not inspect.iscoroutinefunction(endpoint):
            endpoint = _on_threadpool(endpoint)
        super().__init__(path, endpoint, **kwargs)
