"""rq job functions: plain, importable, taking ids.

The job's progress (0..1) goes to ``job.meta["progress"]``; a failure leaves a message a user can
read in ``job.meta["error"]`` and its kind in ``job.meta["error_kind"]`` (the table of
:mod:`store.jobs`): ``input`` (the mesh or the parameters), ``timeout`` (past
``JOB_TIMEOUT_SECONDS``), ``missing`` (what the job needs is gone from Redis), all three never
retried since they would fail the same way, or ``internal`` (retried).
"""

from __future__ import annotations

import functools

import redis
from rq import get_current_job
from rq.timeouts import JobTimeoutException

import shapespectra as ss
from store import Store, get_settings


class JobInputError(Exception):
    """What the job needs is no longer in Redis."""


@functools.cache
def cache_connection() -> redis.Redis | None:
    """This worker's connection to the cache Redis (``CACHE_REDIS_URL``), or ``None``: the queue's."""
    url = get_settings().cache_redis_url
    return redis.Redis.from_url(url, socket_connect_timeout=5) if url else None


def decompose_job(decomposition_id: str, layout: dict) -> dict:
    """Run the decomposition ``decomposition_id`` (its request is in the store) and store its bands.

    Parameters
    ----------
    decomposition_id : the decomposition's id
    layout : where its data is, :attr:`store.Store.layout` of the service that queued it
    """
    job = get_current_job()
    store = Store(job.connection, **layout, cache=cache_connection())
    try:
        request = store.request(decomposition_id)
        if request is None:
            raise JobInputError(f"decomposition {decomposition_id} has no stored request")
        mesh = store.mesh(request["mesh_id"])
        if mesh is None:
            raise JobInputError(f"mesh {request['mesh_id']} is no longer stored; upload it again")
        last = [-1.0]

        def progress(step: int, total: int) -> None:
            value = round(step / total, 3)
            if value - last[0] >= 0.01:
                last[0] = value
                job.meta["progress"] = value
                try:
                    job.save_meta()
                except (redis.ConnectionError, redis.TimeoutError):
                    pass  # Redis is away for a moment: the job goes on, the next step tells

        dec = ss.decompose(mesh, method=request["method"], progress=progress, **request["params"])
        meta = store.put_result(decomposition_id, dec, request.get("band_dtype", "float32"))
    except Exception as exc:
        kind, message = failure(exc, job.timeout)
        job.meta.update(error=message, error_kind=kind)
        job.save_meta()
        if kind != "internal":
            job.retries_left = 0  # the same input fails the same way: no retry
        raise
    job.meta["progress"] = 1.0
    job.save_meta()
    return {"bands": dec.n_bands, "bytes": meta["bytes"]}


def failure(exc: Exception, timeout: int | None) -> tuple[str, str]:
    """The kind of a job's failure and the message a user reads."""
    if isinstance(exc, ss.ShapeSpectraError):
        return "input", str(exc)
    if isinstance(exc, JobInputError):
        return "missing", str(exc)
    if isinstance(exc, JobTimeoutException):
        return "timeout", (
            f"it ran longer than this service's limit of {timeout} s (JOB_TIMEOUT_SECONDS); "
            "ask for fewer steps or bands, or decimate the mesh"
        )
    return "internal", f"internal error in the worker ({type(exc).__name__}: {exc})"
