"""rq job functions: plain, importable, taking ids.

The job's progress (0..1) goes to ``job.meta["progress"]``; a failure leaves a message a user can
read in ``job.meta["error"]`` and its kind in ``job.meta["error_kind"]`` (the table of
:mod:`store.jobs`): ``input`` (the mesh or the parameters), ``timeout`` (past its deadline,
``store.limits.job_deadline``), ``missing`` (what the job needs is gone from Redis), all three never
retried since they would fail the same way, or ``internal`` (retried).

A job that ends while Redis is away waits for it, up to :data:`RESULT_WAIT_SECONDS`, to store its
result: a computation is not thrown away for an outage of seconds.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import TypeVar

import numpy as np
import redis
from rq import get_current_job
from rq.timeouts import JobTimeoutException

import shapespectra as ss
from store import Store, get_settings, redis_client

RESULT_WAIT_SECONDS = 60.0
"""How long a job waits for Redis to come back to read its inputs, and a finished computation to
store its result."""
REDIS_ERRORS = (redis.ConnectionError, redis.TimeoutError)
T = TypeVar("T")


def once_redis_answers(action: Callable[[], T], seconds: float = RESULT_WAIT_SECONDS) -> T:
    """``action()``, tried again while Redis is unreachable (0.2 s, doubling to 2 s between
    tries) for up to ``seconds``; then its error."""
    deadline = time.monotonic() + seconds
    delay = 0.2
    while True:
        try:
            return action()
        except REDIS_ERRORS:
            if time.monotonic() + delay > deadline:
                raise
            time.sleep(delay)
            delay = min(2 * delay, 2.0)


class JobInputError(Exception):
    """What the job needs is no longer in Redis."""


@functools.cache
def cache_connection() -> redis.Redis | None:
    """This worker's connection to the cache Redis (``CACHE_REDIS_URL``), or ``None``: the queue's."""
    url = get_settings().cache_redis_url
    return redis_client(url, socket_connect_timeout=5) if url else None


def decompose_job(decomposition_id: str, layout: dict) -> dict:
    """Run the decomposition ``decomposition_id`` (its request is in the store) and store its bands.

    Parameters
    ----------
    decomposition_id : the decomposition's id
    layout : where its data is, :attr:`store.Store.layout` of the service that queued it
    """
    job = get_current_job()
    store = Store(job.connection, **layout, cache=cache_connection())
    request = None
    try:
        # its inputs wait out an outage of either Redis (the queue's may be back before the cache's)
        request = once_redis_answers(lambda: store.request(decomposition_id))
        if request is None:
            raise JobInputError(f"decomposition {decomposition_id} has no stored request")
        mesh = once_redis_answers(lambda: store.mesh(request["mesh_id"]))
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
                except REDIS_ERRORS:
                    pass  # Redis is away for a moment: the job goes on, the next step tells

        if request.get("parts") == "each":
            parts = scene_parts(store, request)
            dec = ss.decompose_parts(mesh, parts, request["method"], progress, **request["params"])
        else:
            dec = ss.decompose(mesh, method=request["method"], progress=progress, **request["params"])
        meta = once_redis_answers(
            lambda: store.put_result(decomposition_id, dec, request.get("band_dtype", "float32"))
        )
    except Exception as exc:
        kind, message = failure(exc, job.timeout, knob_of(request))
        job.meta.update(error=message, error_kind=kind)
        job.save_meta()
        if kind != "internal":
            job.retries_left = 0  # the same input fails the same way: no retry
        raise
    job.meta["progress"] = 1.0
    once_redis_answers(job.save_meta)
    return {"bands": dec.n_bands, "bytes": meta["bytes"]}


def scene_parts(store: Store, request: dict) -> np.ndarray:
    """``(n,)`` the part of each vertex of a request's mesh: each mesh of the scene it was
    uploaded in (stored at upload, :meth:`store.Store.put_mesh`)."""
    parts = store.parts(request["parts_id"])
    if parts is None:
        raise JobInputError(
            f"the parts of mesh {request['mesh_id']}'s scene are no longer stored; upload it again"
        )
    return parts


def causes(exc: BaseException):
    """``exc`` and the exceptions it was raised from or during, innermost last. rq's time limit
    is a signal: when it lands inside compiled code (numba's dispatcher loading a kernel), that
    code reports it as a ``SystemError`` raised from the timeout."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def knob_of(request: dict | None) -> str:
    """The parameter to lower when the job of ``request`` ran too long (its method's ``time_knob``)."""
    try:
        return ss.METHODS.lookup(request["method"]).time_knob
    except (TypeError, KeyError, ss.ParameterError):
        return "steps"


def failure(exc: Exception, timeout: int | None, knob: str = "steps") -> tuple[str, str]:
    """The kind of a job's failure and the message a user reads (``knob``: the parameter to lower
    when it ran too long, the method's ``time_knob``)."""
    if isinstance(exc, ss.ShapeSpectraError):
        return "input", str(exc)
    if isinstance(exc, JobInputError):
        return "missing", str(exc)
    if any(isinstance(e, JobTimeoutException) for e in causes(exc)):
        return "timeout", (
            f"it ran longer than its deadline of {timeout} s (four times what it was estimated to take, at "
            f"most JOB_TIMEOUT_SECONDS); ask for a smaller {knob}, or decimate the mesh"
        )
    return "internal", f"internal error in the worker ({type(exc).__name__}: {exc})"
