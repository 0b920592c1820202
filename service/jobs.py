"""Submitting decompositions to rq and reading their state.

A decomposition's rq job id is ``"{queue}-{decomposition id}"``: content-addressed, so the same
request never computes twice, and rq's unique jobs make concurrent duplicates share one job.
"""

from __future__ import annotations

import re
import time

import redis
from rq import Queue, Retry
from rq.exceptions import DuplicateJobError, NoSuchJobError
from rq.job import Job, JobStatus
from rq.serializers import JSONSerializer

import shapespectra as ss
from shapespectra.memory import peak_bytes, stored_bytes
from worker.store import Store, decomposition_id

from .config import Settings
from .errors import ApiError, mesh_missing, not_found

_STATE = {
    JobStatus.QUEUED: "queued",
    JobStatus.DEFERRED: "queued",
    JobStatus.SCHEDULED: "queued",
    JobStatus.STARTED: "running",
    JobStatus.FAILED: "failed",
    JobStatus.STOPPED: "failed",
    JobStatus.CANCELED: "failed",
}


class Jobs:
    def __init__(self, connection: redis.Redis, store: Store, settings: Settings):
        self.redis = connection
        self.store = store
        self.settings = settings
        self.queue = Queue(settings.queue_name, connection=connection, serializer=JSONSerializer)

    def job_id(self, dec_id: str) -> str:
        # rq allows letters, digits, "_" and "-" in job ids
        return re.sub(r"[^A-Za-z0-9_-]", "_", f"{self.settings.queue_name}-{dec_id}")

    def fetch(self, dec_id: str) -> Job | None:
        try:
            return Job.fetch(self.job_id(dec_id), connection=self.redis, serializer=JSONSerializer)
        except NoSuchJobError:
            return None

    def check_limits(self, mesh: dict, method: str, params: dict, band_dtype: str = "float32") -> None:
        """The deployment's limits on a request (422 past them): they protect the workers."""
        s = self.settings
        if method == "lb" and params["k"] >= mesh["vertices"] - 1:
            raise ss.ParameterError(
                "k", f"must be below the mesh's vertex count minus one ({mesh['vertices'] - 1})"
            )
        for name, limit in (
            ("steps", s.max_steps),
            ("base_steps", s.max_steps),
            ("bands", s.max_bands),
            ("k", s.max_k),
        ):
            if name in params and params[name] > limit:
                raise ss.ParameterError(name, f"must be at most {limit} on this service, got {params[name]}")
        size = stored_bytes(method, mesh["vertices"], params, band_dtype)
        if size > s.max_result_bytes:
            raise ss.ParameterError(
                "bands",
                f"{params['bands']} bands of {mesh['vertices']:,} vertices would take {size / 1e9:.1f} GB, more than "
                f"this service's {s.max_result_bytes / 1e9:.1f} GB per decomposition; ask for fewer bands",
            )
        working = peak_bytes(method, mesh["vertices"], params)
        if working > s.max_job_memory_bytes:
            knob = "k" if method == "lb" else "bands"
            raise ss.ParameterError(
                knob,
                f"{method} on {mesh['vertices']:,} vertices with {knob} = {params[knob]} would need about "
                f"{working / 1e9:.1f} GB of worker memory, more than this service's "
                f"{s.max_job_memory_bytes / 1e9:.1f} GB; decimate the mesh or ask for a smaller {knob}",
            )

    def check_quota(self, client: str) -> None:
        """429 when ``client`` already has the maximum of queued or running decompositions."""
        key = f"{self.settings.key_prefix}client:{client}:active"
        active = 0
        for member in self.redis.smembers(key):
            job = self.fetch(member.decode())
            if job is not None and job.get_status(refresh=False) in (
                JobStatus.QUEUED,
                JobStatus.STARTED,
                JobStatus.DEFERRED,
                JobStatus.SCHEDULED,
            ):
                active += 1
            else:
                self.redis.srem(key, member)
        if active >= self.settings.max_active_jobs_per_client:
            raise ApiError(
                429,
                f"{active} decompositions of yours are queued or running, the most this service allows; "
                "wait for some to finish",
                headers={"Retry-After": "10"},
            )

    def submit(
        self, mesh_id: str, method: str, params: dict, client: str = "anonymous", band_dtype: str = "float32"
    ) -> tuple[dict, bool]:
        """Create (or find) a decomposition; returns its state and whether it was already finished."""
        mesh = self.store.mesh_meta(mesh_id)
        if mesh is None:
            raise mesh_missing(self.store, mesh_id)
        resolved = ss.resolve_params(method, **params)
        self.check_limits(mesh, method, resolved, band_dtype)
        dec_id = decomposition_id(mesh_id, method, resolved, band_dtype)
        self.store.put_request(
            dec_id,
            {
                "id": dec_id,
                "mesh_id": mesh_id,
                "method": method,
                "params": resolved,
                "band_dtype": band_dtype,
                "created": time.time(),
            },
        )
        state = self.state(dec_id)
        if state["status"] == "finished":
            return state, True
        if state["status"] in ("queued", "running") or state["error_kind"] == "input":
            return state, False  # running already, or failed in a way a rerun would repeat
        with self.redis.lock(f"{self.settings.key_prefix}lock:{dec_id}", timeout=30, blocking_timeout=30):
            state = self.state(dec_id)
            if state["status"] == "expired" or (
                state["status"] == "failed" and state["error_kind"] != "input"
            ):
                self.check_quota(client)
                old = self.fetch(dec_id)
                if old is not None:
                    old.delete()
                try:
                    self.queue.enqueue(
                        "worker.jobs.decompose_job",
                        dec_id,
                        job_id=self.job_id(dec_id),
                        unique=True,
                        job_timeout=self.settings.job_timeout_seconds,
                        result_ttl=self.settings.result_ttl_seconds,
                        failure_ttl=self.settings.result_ttl_seconds,
                        ttl=self.settings.result_ttl_seconds,  # a queued job expires with its inputs
                        retry=Retry(max=self.settings.job_retries) if self.settings.job_retries else None,
                        meta={"progress": 0.0},
                    )
                except DuplicateJobError:
                    pass
                active = f"{self.settings.key_prefix}client:{client}:active"
                self.redis.sadd(active, dec_id)
                self.redis.expire(active, self.settings.result_ttl_seconds)
                state = self.state(dec_id)
        return state, False

    def state(self, dec_id: str) -> dict:
        """``{status, progress, error, error_kind, request, meta}`` of a decomposition; 404 if unknown."""
        request = self.store.request(dec_id)
        if request is None:
            raise not_found("decomposition", dec_id)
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
        """The result meta, or 409 with the current status."""
        state = self.state(dec_id)
        if state["status"] != "finished":
            hint = " POST it again to recompute." if state["status"] == "expired" else ""
            raise ApiError(409, f"decomposition {dec_id} is {state['status']}, not finished.{hint}")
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
