"""/healthz, /readyz, /metrics."""

from __future__ import annotations

from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST
from rq import Worker

from ..deps import ResourcesDep

router = APIRouter(tags=["health"])


@router.get("/healthz")
def healthz():
    """The process is alive."""
    return {"status": "ok"}


@router.get("/readyz", responses={503: {"description": "not ready; the body says why"}})
def readyz(resources: ResourcesDep):
    """Redis answers and at least one worker listens on the queue."""
    try:
        resources.redis.ping()
        workers = [
            w
            for w in Worker.all(connection=resources.redis)
            if resources.settings.queue_name in w.queue_names()
        ]
    except Exception as exc:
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
    return {"status": "ready", "workers": len(workers)}


@router.get("/metrics", response_class=Response, responses={200: {"content": {CONTENT_TYPE_LATEST: {}}}})
def metrics(resources: ResourcesDep):
    """Prometheus metrics."""
    try:
        counts = resources.jobs.counts()
    except Exception:
        counts = {}
    return Response(resources.metrics.render(counts), media_type=CONTENT_TYPE_LATEST)
