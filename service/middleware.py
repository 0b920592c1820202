"""ASGI middleware of the API: a size limit on request bodies, and latency metrics for every answer."""

from __future__ import annotations

import time
from collections.abc import Callable

from fastapi import HTTPException
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .errors import RequestTooLarge


class BodyLimit:
    """Refuse request bodies over ``limit`` bytes with a 413 (uploads have their own limit).

    A declared ``Content-Length`` over the limit is answered before anything is read; a body
    that streams past it raises a 413 ``HTTPException`` inside the app (FastAPI turns any other
    error while it reads a body into a 400). FastAPI's own ``max_body_size`` would do the same
    but answers some of its 413s as ``text/plain``; every answer of this API is JSON.
    """

    def __init__(self, app: ASGIApp, limit: int, exempt: Callable[[Scope], bool]):
        self.app = app
        self.limit = limit
        self.exempt = exempt

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.exempt(scope):
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            response = JSONResponse({"detail": str(RequestTooLarge(self.limit))}, status_code=413)
            await response(scope, receive, send)
            return
        received = 0

        async def limited() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.limit:
                    raise HTTPException(413, str(RequestTooLarge(self.limit)))
            return message

        await self.app(scope, limited, send)


def latency_recorder(metrics_of: Callable[[Scope], object]):
    """``record_latency(request, call_next)`` for ``app.middleware("http")``: every answer's latency,
    by method, route and status, those of unhandled errors (a 500) included."""

    async def record_latency(request, call_next):
        start = time.perf_counter()
        status = 500
        try:
            response = await call_next(request)
            status = response.status_code
            return response
        finally:
            metrics = metrics_of(request.scope)
            if metrics is not None:
                route = getattr(request.scope.get("route"), "path", "unmatched")
                metrics.latency.labels(request.method, route, str(status)).observe(
                    time.perf_counter() - start
                )

    return record_latency
