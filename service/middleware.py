"""ASGI middleware of the API: guards on request bodies, and latency metrics for every answer."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

from fastapi import HTTPException
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .errors import RequestTooLarge


class BodyGuard:
    """Request bodies over ``limit`` bytes get a 413 (uploads, ``exempt``, have their own limit),
    and a body that stalls for ``stall_seconds`` between two chunks gets a 408.

    A declared ``Content-Length`` over the limit is answered before anything is read; a body that
    streams past it, or stalls, raises an ``HTTPException`` where the app reads it (FastAPI turns
    any other error while it reads a body into a 400). FastAPI's own ``max_body_size`` would
    limit sizes too, but answers some of its 413s as ``text/plain``; every answer here is JSON.
    """

    def __init__(self, app: ASGIApp, limit: int, stall_seconds: float, exempt: Callable[[Scope], bool]):
        self.app = app
        self.limit = limit
        self.stall_seconds = stall_seconds
        self.exempt = exempt

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = None if self.exempt(scope) else self.limit
        declared = dict(scope["headers"]).get(b"content-length")
        if limit is not None and declared is not None and declared.isdigit() and int(declared) > limit:
            response = JSONResponse({"detail": str(RequestTooLarge(limit))}, status_code=413)
            await response(scope, receive, send)
            return
        received = 0

        async def guarded() -> Message:
            nonlocal received
            try:
                message = await asyncio.wait_for(receive(), self.stall_seconds)
            except TimeoutError:
                raise HTTPException(
                    408,
                    f"the request body stalled for {self.stall_seconds:g} s (REQUEST_BODY_TIMEOUT_SECONDS); send it again",
                ) from None
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if limit is not None and received > limit:
                    raise HTTPException(413, str(RequestTooLarge(limit)))
            return message

        await self.app(scope, guarded, send)


class LatencyRecorder:
    """Every answer's latency, by method, route and status, those of unhandled errors (a 500)
    included, in the metrics of ``metrics_of(scope)``; and in the answer's ``Server-Timing``
    header (``app;dur=<ms>``, up to its first byte). Plain ASGI: the body passes through as it is
    (Starlette's ``BaseHTTPMiddleware`` streamed every response through a queue of its own, 0.5 ms
    of a re-filter's 4.7)."""

    def __init__(self, app: ASGIApp, metrics_of: Callable[[Scope], object]):
        self.app = app
        self.metrics_of = metrics_of

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500

        async def timed(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                timing = f"app;dur={1e3 * (time.perf_counter() - start):.2f}".encode()
                message = {**message, "headers": [*message.get("headers", []), (b"server-timing", timing)]}
            await send(message)

        try:
            await self.app(scope, receive, timed)
        finally:
            metrics = self.metrics_of(scope)
            if metrics is not None:
                route = getattr(scope.get("route"), "path", "unmatched")
                metrics.latency.labels(scope["method"], route, str(status)).observe(
                    time.perf_counter() - start
                )
