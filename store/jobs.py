"""Submitting decompositions to rq, reading their state, cancelling them, recovering dead workers.

A decomposition's rq job id is built from its id (:meth:`Keys.job_id`): content-addressed, so
the same request never computes twice, and rq's unique jobs make concurrent duplicates share one
job. The job runs :data:`DECOMPOSE_JOB` with the decomposition's id and the store's layout.

A failed job says why in ``job.meta["error_kind"]`` (set by the worker), and that decides what a
new POST of the same request does:

==============  ==========================================================  =================
kind            cause                                                       a new POST
==============  ==========================================================  =================
``input``       the mesh or the parameters (the same input fails the same)  answers the failure
``timeout``     it ran past its deadline (``store.limits.job_deadline``)       answers the failure
``missing``     its mesh was gone (deleted, expired, evicted)               runs it again once
                                                                            the mesh is back
``internal``    anything else (a worker died, ...)                          runs it again
``canceled``    ``DELETE /v1/decompositions/{id}``                          runs it again
==============  ==========================================================  =================
"""

from __future__ import annotations

import json
import os
import socket
import time

import redis
from rq import Queue, Retry, Worker
from rq.command import send_stop_job_command
from rq.exceptions import DuplicateJobError, InvalidJobOperation, NoSuchJobError
from rq.executions import Execution
from rq.intermediate_queue import IntermediateQueue
from rq.job import Job, JobStatus
from rq.registry import StartedJobRegistry
from rq.serializers import JSONSerializer
from rq.utils import utcparse

import shapespectra as ss

from .config import Settings
from .errors import NotFinished, QuotaExceeded
from .limits import check_limits, check_request, job_deadline
from .store import ANONYMOUS, Store, decomposition_id

DECOMPOSE_JOB = "worker.jobs.decompose_job"
"""The job function, by import path (the queue never imports the worker)."""

FINAL_KINDS = ("input", "timeout")
"""Failures a new POST answers with as they are (a rerun would fail the same way)."""

_STATE = {
    JobStatus.QUEUED: "queued",
    JobStatus.DEFERRED: "queued",
    JobStatus.SCHEDULED: "queued",
    JobStatus.STARTED: "running",
    JobStatus.FAILED: "failed",
    JobStatus.STOPPED: "canceled",
    JobStatus.CANCELED: "canceled",
}
_ACTIVE = (JobStatus.QUEUED, JobStatus.STARTED, JobStatus.DEFERRED, JobStatus.SCHEDULED)

# Add the members ARGV[4..] not yet in the sorted set KEYS[1] (scored with the time ARGV[3]) if
# it then holds at most ARGV[1], all or none, and keep the set ARGV[2] seconds; answers the set's
# size before, or -1 when refused. Atomic: concurrent submissions cannot both pass the check.
_RESERVE = """
local new = {}
for i = 4, #ARGV do
  if not redis.call('ZSCORE', KEYS[1], ARGV[i]) then table.insert(new, ARGV[i]) end
end
local size = redis.call('ZCARD', KEYS[1])
if #new > 0 and size + #new > tonumber(ARGV[1]) then return -1 end
for _, member in ipairs(new) do redis.call('ZADD', KEYS[1], ARGV[3], member) end
redis.call('EXPIRE', KEYS[1], ARGV[2])
return size
"""

RESERVATION_SECONDS = 60
"""A reserved slot whose job is not (yet) in the queue counts this long (it is being enqueued)."""


class Jobs:
    """The decomposition queue of one deployment."""

    def __init__(self, connection: redis.Redis, store: Store, settings: Settings):
        self.redis = connection
        self.store = store
        self.settings = settings
        self.queue = Queue(settings.queue_name, connection=connection, serializer=JSONSerializer)
        self._reserve = connection.register_script(_RESERVE)

    def fetch(self, dec_id: str) -> Job | None:
        try:
            return Job.fetch(self.store.keys.job_id(dec_id), connection=self.redis, serializer=JSONSerializer)
        except NoSuchJobError:
            return None

    # -- quota ---------------------------------------------------------------------------------

    def reserve(self, client: str, dec_ids: list[str]) -> None:
        """Count ``dec_ids`` as ``client``'s active jobs, all or none; :class:`QuotaExceeded` past the limit.

        Members whose job has ended are dropped first (and those reserved a while ago whose job
        never came); the check and the additions are one atomic step.
        """
        key = self.store.keys.active_jobs(client)
        now = time.time()
        for member, reserved in self.redis.zrange(key, 0, -1, withscores=True):
            job = self.fetch(member.decode())
            ended = job is not None and job.get_status(refresh=False) not in _ACTIVE
            if ended or (job is None and reserved < now - RESERVATION_SECONDS):
                self.redis.zrem(key, member)
        limit = self.settings.max_active_jobs_per_client
        unique = list(dict.fromkeys(dec_ids))
        before = self._reserve(keys=[key], args=[limit, self.settings.result_ttl_seconds, now, *unique])
        if before < 0:
            raise QuotaExceeded(min(self.redis.zcard(key), limit))

    def release(self, client: str, dec_ids: list[str]) -> None:
        """Undo :meth:`reserve` for jobs that were not queued after all."""
        if dec_ids:
            self.redis.zrem(self.store.keys.active_jobs(client), *dec_ids)

    # -- submission ----------------------------------------------------------------------------

    def prepare(
        self,
        mesh_id: str,
        method: str,
        params: dict,
        band_dtype: str = "float32",
        parts: str = "together",
        client: str = ANONYMOUS,
    ) -> dict:
        """The request record of ``client``'s decomposition, checked against the limits; nothing
        is stored yet.

        ``parts="each"`` decomposes each mesh of a scene on its own (:mod:`shapespectra.parts`),
        the scene of the client's own upload; for a mesh of one scene mesh it is the same
        decomposition as ``"together"``, and is asked for as that (one id, computed once).
        Raises :class:`~store.errors.NotFound` or :class:`~store.errors.MeshEvicted` for the
        mesh, :class:`~shapespectra.ParameterError` for the parameters.
        """
        mesh = self.store.require_mesh_view(mesh_id, client)
        check_limits(self.settings, method, params)
        resolved = ss.resolve_params(method, **params)
        parts_id = None
        if parts == "each":
            ss.parts.check_method(method)
            parts_id = mesh.get("parts") if self.store.scene_meshes(mesh) > 1 else None
            if parts_id is None:
                parts = "together"
        check_request(self.settings, mesh, method, resolved, band_dtype)
        scope = client if self.settings.isolate_tenants and self.settings.api_keys else None
        request = {
            "id": decomposition_id(
                mesh_id, method, resolved, band_dtype, f"each:{parts_id}" if parts_id else parts, scope
            ),
            "mesh_id": mesh_id,
            "method": method,
            "params": resolved,
            "band_dtype": band_dtype,
            "deadline_seconds": job_deadline(self.settings, mesh, method, resolved),
        }
        if parts_id is not None:  # the records (and ids) of a whole-shape decomposition stay as they were
            request.update(parts="each", parts_id=parts_id)
        return request

    def submit(
        self,
        mesh_id: str,
        method: str,
        params: dict,
        client: str = ANONYMOUS,
        band_dtype: str = "float32",
        parts: str = "together",
    ) -> tuple[dict, bool]:
        """Create (or find) a decomposition; returns its state and whether it was already finished."""
        request = self.prepare(mesh_id, method, params, band_dtype, parts, client)
        dec_id = request["id"]
        self.store.put_request(dec_id, {**request, "created": time.time()})
        state = self.state(dec_id)
        if state["status"] == "finished":
            return state, True
        if not self._runs_again(state):
            return state, False  # running already, or failed in a way a rerun would repeat
        with self.redis.lock(self.store.keys.lock(dec_id), timeout=30, blocking_timeout=30):
            state = self.state(dec_id)
            if self._runs_again(state):
                self.reserve(client, [dec_id])
                try:
                    self._enqueue(dec_id, request["deadline_seconds"])
                except BaseException:
                    self.release(client, [dec_id])
                    raise
                state = self.state(dec_id)
        return state, False

    @staticmethod
    def _runs_again(state: dict) -> bool:
        """Whether a POST of this decomposition queues it (again)."""
        return state["status"] in ("expired", "canceled") or (
            state["status"] == "failed" and state["error_kind"] not in FINAL_KINDS
        )

    def _enqueue(self, dec_id: str, deadline_seconds: int) -> None:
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
                job_timeout=deadline_seconds,  # its own (store.limits.job_deadline)
                result_ttl=s.result_ttl_seconds,
                failure_ttl=s.result_ttl_seconds,
                ttl=s.result_ttl_seconds,  # a queued job expires with its inputs
                retry=Retry(max=s.job_retries) if s.job_retries else None,
                meta={"progress": 0.0},
            )
        except DuplicateJobError:
            pass

    # -- state ---------------------------------------------------------------------------------

    def state(self, dec_id: str) -> dict:
        """``{status, progress, error, error_kind, request, meta}``; raises :class:`NotFound` if unknown.

        ``status`` is one of queued, running, finished, failed, canceled, expired. A job that ends
        between the two reads below is finished, never expired: the result is written before rq
        marks the job finished, so a finished job is read again for its result.
        """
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
        if meta is None:
            job = self.fetch(dec_id)
            if job is None:
                return state
            status = job.get_status(refresh=True)
            if status != JobStatus.FINISHED:
                return self._job_state(state, job, status)
            meta = self.store.result_meta(dec_id)  # it finished since the first read
            if meta is None:
                return state  # finished, and its result evicted since
        return {**state, "status": "finished", "progress": 1.0, "meta": meta}

    def states(self, dec_ids: list[str]) -> list[dict]:
        """:meth:`state` of each of ``dec_ids`` (one unknown is ``expired``), in three round trips
        for them all: a batch of a thousand items is read as one. Of a job still to finish only its
        status and meta are read (rq's whole job record of each was 0.23 s of a thousand items'
        0.25); a job that failed, or ended between the reads, is read again on its own."""
        unique = list(dict.fromkeys(dec_ids))
        requests = self.store.requests(unique)
        metas = self.store.result_metas(unique)
        pending = [
            d for d, request, meta in zip(unique, requests, metas, strict=True) if request and meta is None
        ]
        with self.redis.pipeline(transaction=False) as pipe:
            for dec_id in pending:
                pipe.hmget(Job.key_for(self.store.keys.job_id(dec_id)), "status", "meta")
            records = dict(zip(pending, pipe.execute(), strict=True))
        by_id = {}
        for dec_id, request, meta in zip(unique, requests, metas, strict=True):
            state = {"status": "expired", "progress": 0.0, "error": None, "error_kind": None}
            state.update(request=request, meta=None)
            if meta is not None:
                state.update(status="finished", progress=1.0, meta=meta)
            elif request is not None and records[dec_id][0] is not None:
                status, job_meta = records[dec_id]
                status = JobStatus(status.decode())
                if status in (JobStatus.FINISHED, JobStatus.FAILED):
                    state = self.state(dec_id)  # (its result, or its failure's record)
                else:
                    state["status"] = _STATE.get(status, "expired")
                    if state["status"] == "canceled":
                        state["error"], state["error_kind"] = "canceled; POST it again to run it", "canceled"
                    elif state["status"] == "running" and job_meta:
                        state["progress"] = float(json.loads(job_meta).get("progress", 0.0))
            by_id[dec_id] = state
        return [by_id[dec_id] for dec_id in dec_ids]

    @staticmethod
    def _job_state(state: dict, job: Job, status: JobStatus, refresh: bool = True) -> dict:
        state["status"] = _STATE.get(status, "expired")
        job_meta = job.get_meta(refresh=refresh)
        if state["status"] == "failed":
            result = job.latest_result()
            state["error"] = job_meta.get("error") or _last_line(result.exc_string if result else "")
            state["error_kind"] = job_meta.get("error_kind", "internal")
        elif state["status"] == "canceled":
            state["error"], state["error_kind"] = "canceled; POST it again to run it", "canceled"
        elif state["status"] == "running":
            state["progress"] = float(job_meta.get("progress", 0.0))
        return state

    def finished_meta(self, dec_id: str) -> dict:
        """The result's meta record; raises :class:`NotFinished` with the current status."""
        state = self.state(dec_id)
        if state["status"] != "finished":
            raise NotFinished(dec_id, state["status"])
        return state["meta"]

    def cancel(self, dec_id: str) -> dict:
        """Stop a queued or running decomposition; its state after. A finished one stays finished."""
        state = self.state(dec_id)
        job = self.fetch(dec_id)
        if state["status"] == "queued" and job is not None:
            try:
                job.cancel()
            except InvalidJobOperation:  # it started meanwhile
                pass
        if self.state(dec_id)["status"] == "running" and job is not None:
            try:
                send_stop_job_command(self.redis, job.id, serializer=JSONSerializer)
            except InvalidJobOperation:  # it ended meanwhile
                pass
            deadline = time.monotonic() + 10
            while self.state(dec_id)["status"] == "running" and time.monotonic() < deadline:
                time.sleep(0.05)
        return self.state(dec_id)

    def counts(self) -> dict[str, int]:
        """Jobs by state in this queue, for /metrics."""
        q = self.queue
        return {
            "queued": q.count,
            "running": q.started_job_registry.count,
            "finished": q.finished_job_registry.count,
            "failed": q.failed_job_registry.count,
        }

    # -- workers -------------------------------------------------------------------------------

    def workers(self) -> list[Worker]:
        """The workers listening on this queue."""
        return [w for w in Worker.all(connection=self.redis) if self.settings.queue_name in w.queue_names()]

    def mark_starting(self, seconds: int = 120) -> str:
        """Mark this process as a worker of this queue warming up, for ``/readyz`` to tell apart
        from no worker at all, until the worker registers with rq (:meth:`mark_started`) or
        ``seconds`` pass should it die first. Returns its name in the mark (``host:pid``); Redis
        away costs only the readiness message."""
        member, key = f"{socket.gethostname()}:{os.getpid()}", self.store.keys.starting_workers()
        try:
            with self.redis.pipeline() as pipe:
                pipe.zremrangebyscore(key, "-inf", time.time())  # the marks of workers that died
                pipe.zadd(key, {member: time.time() + seconds})
                pipe.expire(key, seconds)
                pipe.execute()
        except redis.RedisError:
            pass
        return member

    def mark_started(self, member: str) -> None:
        """The worker ``member`` (of :meth:`mark_starting`) listens now."""
        self.redis.zrem(self.store.keys.starting_workers(), member)

    def workers_starting(self) -> int:
        """How many workers of this queue are warming up (:meth:`mark_starting`)."""
        return int(self.redis.zcount(self.store.keys.starting_workers(), time.time(), "+inf"))

    def release_dead_worker(self, pid: int, hostname: str | None = None) -> list[str]:
        """The jobs of a worker process that is known to be dead, handled as abandoned now.

        rq counts a job abandoned only once its worker's heartbeat has lapsed plus 60 s; a
        supervisor that saw the process die need not wait. Each job of that worker is retried if it
        has retries left, else failed, by rq's own rule (:meth:`StartedJobRegistry.cleanup`), and
        the worker is unregistered. Returns the released job ids.
        """
        hostname = hostname or socket.gethostname()
        registry = StartedJobRegistry(
            self.settings.queue_name, connection=self.redis, serializer=JSONSerializer
        )
        released = []
        for worker in self.workers():
            if worker.pid != pid or worker.hostname != hostname:
                continue
            job_id = worker.get_current_job_id()
            worker.register_death()
            if job_id:
                for entry in self.redis.zrange(registry.key, 0, -1):
                    if entry.decode().startswith(f"{job_id}:"):
                        self.redis.zadd(registry.key, {entry: 0})  # its execution expired: abandoned
                released.append(job_id)
        if released:
            registry.cleanup()
        return released

    def hand_back(self, job_id: str, worker_name: str) -> str:
        """Queue again, at the front and without using a retry, the job a worker (``worker_name``)
        held when its Redis went away; what was done: ``"requeued"``, ``"finished"`` (its result
        was stored), or ``"left"`` (it ended, or is queued or run elsewhere already).

        Redis gone and back mid-job leaves the job ``queued`` by rq's records, yet in no queue:
        rq would count it abandoned only once its heartbeat had lapsed and it had spent a minute
        in the queue's intermediate list (two to three minutes), and then use up one of its
        retries for an outage that was not the job's. A job handed back
        :data:`MAX_HAND_BACKS` times is left to rq's rule (an outage it causes itself, say).
        """
        try:
            job = Job.fetch(job_id, connection=self.redis, serializer=JSONSerializer)
        except NoSuchJobError:
            return "left"
        others = [e for e in live_executions(job) if e.worker_name and e.worker_name != worker_name]
        if (
            job.get_status() not in (JobStatus.QUEUED, JobStatus.STARTED)
            or others
            or self.redis.lpos(self.queue.key, job_id) is not None
            or int(job.meta.get("handed_back", 0)) >= MAX_HAND_BACKS
        ):
            return "left"
        dec_id = job.args[0]
        with self.redis.pipeline() as pipe:
            pipe.lrem(IntermediateQueue(self.queue.key, connection=self.redis).key, 0, job_id)
            job.execution_registry.delete(job=job, pipeline=pipe)
            pipe.execute()
        if self.store.result_meta(dec_id) is not None:
            job.delete()  # its result is what the decomposition's state reads
            return "finished"
        job.meta["handed_back"] = int(job.meta.get("handed_back", 0)) + 1
        job.save_meta()
        self.queue.enqueue_job(job, at_front=True)
        return "requeued"

    def stranded(self, settle_seconds: float = 2.0) -> list[str]:
        """Jobs rq moved to its intermediate list for a worker that never received them (Redis
        went away during the dequeue): queued, in no queue, with no execution, and still so after
        ``settle_seconds`` (a live worker that has just taken one starts it within milliseconds).
        Workers hand them back (:meth:`hand_back_stranded`)."""

        def waiting() -> set[str]:
            found = set()
            for raw in self.redis.lrange(IntermediateQueue(self.queue.key, connection=self.redis).key, 0, -1):
                try:
                    job = Job.fetch(raw.decode(), connection=self.redis, serializer=JSONSerializer)
                except NoSuchJobError:
                    continue
                if job.get_status() == JobStatus.QUEUED and not live_executions(job):
                    found.add(job.id)
            return found

        first = waiting()
        if not first:
            return []
        time.sleep(settle_seconds)
        return sorted(first & waiting())

    def hand_back_stranded(self, settle_seconds: float = 2.0) -> list[tuple[str, str]]:
        """Hand back (:meth:`hand_back`) every :meth:`stranded` job: (job id, what was done) of
        each. Workers look at their loop's start and at each maintenance; a job goes to the one
        that claims it first (for ten seconds), so two never queue it twice."""
        intermediate = IntermediateQueue(self.queue.key, connection=self.redis).key
        return [
            (job_id, self.hand_back(job_id, ""))
            for job_id in self.stranded(settle_seconds)
            if self.redis.set(f"{intermediate}:handing_back:{job_id}", 1, nx=True, ex=10)
        ]


def live_executions(job: Job) -> list[Execution]:
    """The executions of ``job`` whose records are still in Redis and whose worker is still
    registered, and registered since before the execution began. rq's registry of a job's
    executions can list one whose record went with its worker (SIGKILLed, its keys expired), and
    rq's own ``get_executions`` then raises ValueError: a worker that asked it crashed at its
    start, and every worker after it. And the record of a worker's execution outlives the worker
    by its time to live (a minute or more): a job released from a dead worker
    (:meth:`Jobs.release_dead_worker`), taken again by a worker killed before it started it,
    looked run by the dead one, and waited that long in rq's intermediate list; so it did when
    the dead worker had been started again under its name (serve's workers keep theirs), whose
    registration is younger than the execution."""
    found = []
    for execution_id in job.execution_registry.get_execution_ids():
        try:
            execution = Execution.fetch(id=execution_id, job_id=job.id, connection=job.connection)
        except ValueError:  # (rq's "Execution ... not found in Redis")
            continue
        if execution.worker_name:
            birth = job.connection.hget(Worker.redis_worker_namespace_prefix + execution.worker_name, "birth")
            if birth is None:
                continue  # (its worker is gone: unregistered, or its key lapsed with its heartbeats)
            if utcparse(birth.decode()) > execution.created_at:
                continue  # (a later process under the same name: the execution's died with the first)
        found.append(execution)
    return found


MAX_HAND_BACKS = 3
"""Times a job is queued again after an outage of Redis before rq's retries count it (:meth:`Jobs.hand_back`)."""


def _last_line(text: str) -> str | None:
    lines = [line for line in (text or "").strip().splitlines() if line.strip()]
    return lines[-1] if lines else None
