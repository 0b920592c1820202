"""/healthz, /readyz, /metrics."""

from __future__ import annotations

import redis
from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST

from ..deps import ResourcesDep

router = APIRouter(tags=["health"])


@router.get("/healthz")
def healthz():
    """The process is alive."""
    return {"status": "ok"}


@router.get("/readyz", responses={503: {"description": "not ready; the body says why"}})
def readyz(resources: ResourcesDep):
    """Both Redis answer and at least one worker listens on the queue; ``warnings`` name what may
    break later (a queue Redis that may evict its bookkeeping)."""
    store = resources.store
    try:
        store.redis.ping()
        store.cache.ping()
        workers = resources.jobs.workers()
    except redis.RedisError as exc:
        return JSONResponse(
            {"status": "unavailable", "detail": f"Redis is unreachable: {exc}"}, status_code=503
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
    warnings = eviction_warnings(store)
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


@router.get("/metrics", response_class=Response, responses={200: {"content": {CONTENT_TYPE_LATEST: {}}}})
def metrics(resources: ResourcesDep):
    """Prometheus metrics."""
    try:
        counts = resources.jobs.counts()
    except Exception:
        counts = {}
    return Response(resources.metrics.render(counts), media_type=CONTENT_TYPE_LATEST)
