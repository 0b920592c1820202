"""/healthz, /readyz, /metrics.

The probes answer within a second whatever the API is doing: ``/healthz`` in the event loop
itself, ``/readyz`` with its Redis calls in a thread of its own and a deadline of
:data:`READY_SECONDS` (a Redis that does not answer by then is not ready), neither waiting for the
threads that serve re-filters; the HTTP protocol lets both in past ``LIMIT_CONCURRENCY``
(:mod:`service.protocol`).
"""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor

import redis
from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST

from ..auth import metrics_keys, require_key
from ..deps import ResourcesDep

router = APIRouter(tags=["health"])


READY_SECONDS = 0.8
"""The longest ``/readyz`` waits for Redis."""

_probe_threads = ThreadPoolExecutor(2, thread_name_prefix="readyz")
"""Threads of the readiness checks alone (the request threads may all be busy re-filtering)."""


@router.get("/healthz")
async def healthz():
    """The process is alive."""
    return {"status": "ok"}


@router.get("/readyz", responses={503: {"description": "not ready; the body says why"}})
async def readyz(resources: ResourcesDep):
    """Both Redis answer and at least one worker listens on the queue; ``warnings`` name what may
    break later (a queue Redis that may evict its bookkeeping). While the only workers are still
    warming up, a 503 with status ``starting`` says so (and ``Retry-After: 1``)."""
    store = resources.store

    def check() -> tuple[list, int, list[str]]:
        store.redis.ping()
        store.cache.ping()
        # the marks first: a worker clears its own only after rq has registered it, so a worker
        # that registers between the two reads is in one of them (read the other way round, it
        # could be in neither, and a starting worker was reported as none)
        starting = resources.jobs.workers_starting()
        workers = resources.jobs.workers()
        return workers, starting, eviction_warnings(store)

    try:
        future = asyncio.get_running_loop().run_in_executor(_probe_threads, check)
        workers, starting, warnings = await asyncio.wait_for(future, READY_SECONDS)
    except TimeoutError:
        return JSONResponse(
            {"status": "unavailable", "detail": f"Redis did not answer within {READY_SECONDS:g} s"},
            status_code=503,
        )
    except redis.RedisError as exc:
        return JSONResponse(
            {"status": "unavailable", "detail": f"Redis is unreachable: {exc}"}, status_code=503
        )
    if not workers and starting:
        return JSONResponse(
            {
                "status": "starting",
                "detail": f"{starting} worker(s) of queue {resources.settings.queue_name!r} are warming up "
                "(loading the library's solvers and kernels); ready within seconds",
            },
            status_code=503,
            headers={"Retry-After": "1"},
        )
    if not workers:
        return JSONResponse(
            {
                "status": "unavailable",
                "detail": f"no worker listens on queue {resources.settings.queue_name!r}; start one with `python -m worker`",
            },
            status_code=503,
        )
    body = {"status": "ready", "workers": len(workers)}
    if warnings:
        body["warnings"] = warnings
    return body


def eviction_warnings(store) -> list[str]:
    """What the queue's Redis configuration risks (nothing when it cannot be read)."""
    try:
        config = store.redis.config_get("maxmemory*")
    except redis.RedisError:  # CONFIG is often disabled on managed servers
        return []
    policy, limit = config.get("maxmemory-policy", "noeviction"), int(config.get("maxmemory", 0) or 0)
    if limit and policy != "noeviction":
        where = "it also holds the cache" if store.cache is store.redis else "set it to noeviction"
        return [
            f"the queue's Redis may evict its bookkeeping (maxmemory-policy {policy}; {where}): give the cache a "
            "Redis of its own (CACHE_REDIS_URL) and this one noeviction"
        ]
    return []


@router.get(
    "/metrics",
    response_class=Response,
    responses={
        200: {"content": {CONTENT_TYPE_LATEST: {}}},
        401: {"description": "METRICS_KEY (or an API key) needed"},
    },
)
def metrics(request: Request, resources: ResourcesDep):
    """Prometheus metrics; with ``METRICS_KEY`` set, or ``API_KEYS``, only for a request sending
    one as ``Authorization: Bearer <key>``."""
    keys = metrics_keys(resources.settings)
    if keys:
        need = "/metrics needs METRICS_KEY" if resources.settings.metrics_key else "/metrics needs an API key"
        require_key(request.scope, keys, need)
    try:
        counts = resources.jobs.counts()
    except Exception:
        counts = {}
    return Response(
        resources.metrics.render(counts, resources.intake.counts()), media_type=CONTENT_TYPE_LATEST
    )
