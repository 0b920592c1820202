"""Submitting decompositions to rq and reading their state.

A decomposition's rq job id is built from its id (:meth:`Keys.job_id`): content-addressed, so
the same request never computes twice, and rq's unique jobs make concurrent duplicates share one
job. The job runs :data:`DECOMPOSE_JOB` with the decomposition's id and the store's layout.
"""

from __future__ import annotations

import time

import redis
from rq import Queue, Retry
from rq.exceptions import DuplicateJobError, NoSuchJobError
from rq.job import Job, JobStatus
from rq.serializers import JSONSerializer

import shapespectra as ss

from .config import Settings
from .errors import NotFinished, QuotaExceeded
from .limits import check_request
from .store import Store, decomposition_id

DECOMPOSE_JOB = "worker.jobs.decompose_job"
"""The job function, by import path (the queue never imports the worker)."""

_STATE = {
    JobStatus.QUEUED: "queued",
    JobStatus.DEFERRED: "queued",
    JobStatus.SCHEDULED: "queued",
    JobStatus.STARTED: "running",
    JobStatus.FAILED: "failed",
    JobStatus.STOPPED: "failed",
    JobStatus.CANCELED: "failed",
}
_ACTIVE = (JobStatus.QUEUED, JobStatus.STARTED, JobStatus.DEFERRED, JobStatus.SCHEDULED)


class Jobs:
    """The decomposition queue of one deployment."""

    def __init__(self, connection: redis.Redis, store: Store, settings: Settings):
        self.redis = connection
        self.store = store
        self.settings = settings
        self.queue = Queue(settings.queue_name, connection=connection, serializer=JSONSerializer)

    def fetch(self, dec_id: str) -> Job | None:
        try:
            return Job.fetch(self.store.keys.job_id(dec_id), connection=self.redis, serializer=JSONSerializer)
        except NoSuchJobError:
            return None

    def check_quota(self, client: str) -> None:
        """:class:`QuotaExceeded` when ``client`` already has the maximum of queued or running jobs."""
        key = self.store.keys.active_jobs(client)
        active = 0
        for member in self.redis.smembers(key):
            job = self.fetch(member.decode())
            if job is not None and job.get_status(refresh=False) in _ACTIVE:
                active += 1
            else:
                self.redis.srem(key, member)
        if active >= self.settings.max_active_jobs_per_client:
            raise QuotaExceeded(active)

    def prepare(self, mesh_id: str, method: str, params: dict, band_dtype: str = "float32") -> dict:
        """The request record of a decomposition, checked against the limits; nothing is stored yet.

        Raises :class:`~store.errors.NotFound` or :class:`~store.errors.MeshEvicted` for the mesh,
        :class:`~shapespectra.ParameterError` for the parameters.
        """
        mesh = self.store.require_mesh_meta(mesh_id)
        resolved = ss.resolve_params(method, **params)
        check_request(self.settings, mesh, method, resolved, band_dtype)
        return {
            "id": decomposition_id(mesh_id, method, resolved, band_dtype),
            "mesh_id": mesh_id,
            "method": method,
            "params": resolved,
            "band_dtype": band_dtype,
        }

    def submit(
        self, mesh_id: str, method: str, params: dict, client: str = "anonymous", band_dtype: str = "float32"
    ) -> tuple[dict, bool]:
        """Create (or find) a decomposition; returns its state and whether it was already finished."""
        request = self.prepare(mesh_id, method, params, band_dtype)
        dec_id = request["id"]
        self.store.put_request(dec_id, {**request, "created": time.time()})
        state = self.state(dec_id)
        if state["status"] == "finished":
            return state, True
        if state["status"] in ("queued", "running") or state["error_kind"] == "input":
            return state, False  # running already, or failed in a way a rerun would repeat
        with self.redis.lock(self.store.keys.lock(dec_id), timeout=30, blocking_timeout=30):
            state = self.state(dec_id)
            if state["status"] == "expired" or (
                state["status"] == "failed" and state["error_kind"] != "input"
            ):
                self.check_quota(client)
                old = self.fetch(dec_id)
                if old is not None:
                    old.delete()
                s = self.settings
                try:
                    self.queue.enqueue(
                        DECOMPOSE_JOB,
                        dec_id,
                        self.store.layout,
                        job_id=self.store.keys.job_id(dec_id),
                        unique=True,
                        job_timeout=s.job_timeout_seconds,
                        result_ttl=s.result_ttl_seconds,
                        failure_ttl=s.result_ttl_seconds,
                        ttl=s.result_ttl_seconds,  # a queued job expires with its inputs
                        retry=Retry(max=s.job_retries) if s.job_retries else None,
                        meta={"progress": 0.0},
                    )
                except DuplicateJobError:
                    pass
                active = self.store.keys.active_jobs(client)
                self.redis.sadd(active, dec_id)
                self.redis.expire(active, s.result_ttl_seconds)
                state = self.state(dec_id)
        return state, False

    def state(self, dec_id: str) -> dict:
        """``{status, progress, error, error_kind, request, meta}``; raises :class:`NotFound` if unknown."""
        request = self.store.require_request(dec_id)
        state = {
            "status": "expired",
            "progress": 0.0,
            "error": None,
            "error_kind": None,
            "request": request,
            "meta": None,
        }
        meta = self.store.result_meta(dec_id)
        if meta is not None:
            return {**state, "status": "finished", "progress": 1.0, "meta": meta}
        job = self.fetch(dec_id)
        if job is None:
            return state
        state["status"] = _STATE.get(job.get_status(refresh=True), "expired")
        job_meta = job.get_meta(refresh=True)
        if state["status"] == "failed":
            result = job.latest_result()
            state["error"] = job_meta.get("error") or _last_line(result.exc_string if result else "")
            state["error_kind"] = job_meta.get("error_kind", "internal")
        if state["status"] == "running":
            state["progress"] = float(job_meta.get("progress", 0.0))
        return state

    def finished_meta(self, dec_id: str) -> dict:
        """The result's meta record; raises :class:`NotFinished` with the current status."""
        state = self.state(dec_id)
        if state["status"] != "finished":
            raise NotFinished(dec_id, state["status"])
        return state["meta"]

    def counts(self) -> dict[str, int]:
        """Jobs by state in this queue, for /metrics."""
        q = self.queue
        return {
            "queued": q.count,
            "running": q.started_job_registry.count,
            "finished": q.finished_job_registry.count,
            "failed": q.failed_job_registry.count,
        }


def _last_line(text: str) -> str | None:
    lines = [line for line in (text or "").strip().splitlines() if line.strip()]
    return lines[-1] if lines else None
