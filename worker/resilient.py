"""A worker that rides out Redis outages and whose work horse dies with it.

rq's worker quits its work loop on the first Redis error it meets while a job runs (its heartbeat
to Redis fails), and its work horse, forked into a process group of its own, outlives it. Here:

* a heartbeat that cannot reach Redis is logged and skipped: the job goes on, and the result is
  stored if Redis is back when it ends (else the job counts as abandoned, and is retried);
* the job a worker held when its work loop ended on a Redis error is queued again as soon as
  Redis answers (:meth:`store.Jobs.hand_back`), without using one of its retries, and so is a
  job Redis moved for a worker that never received it (:meth:`store.Jobs.hand_back_stranded`,
  when the loop starts again and at each maintenance);
* the work horse dies with its worker (``PR_SET_PDEATHSIG``), so no computation outlives the
  process that answers for it;
* :func:`run` loads and runs the library once before it takes jobs
  (:func:`shapespectra.warm_up`): rq forks a work horse per job, and each horse inherits the
  warm parent instead of importing the solver's libraries and analysing its first matrix anew;
* :func:`run` starts the work loop again, with a new worker, whenever it ends for any reason but
  a stop asked for (SIGTERM, SIGINT) or the end of a burst: as soon as Redis answers again when
  the loop ended with Redis away, else after 1 s, doubling to 30 s while the loop keeps ending
  (a loop that ran a minute starts the count again).
"""

from __future__ import annotations

import logging
import os
import signal
import time
from collections.abc import Callable

import redis
from rq import Worker
from rq.serializers import JSONSerializer

import shapespectra as ss
from store import Jobs, Settings, Store, redis_client
from store.processes import alive, die_with_parent

log = logging.getLogger("shapespectra.worker")

REDIS_ERRORS = (redis.ConnectionError, redis.TimeoutError)

REDIS_POLL_SECONDS = 0.25
"""How often a worker whose loop ended with Redis away asks whether it is back."""


class ResilientWorker(Worker):
    """rq's forking worker, tolerant of Redis outages during a job (see the module docstring)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._worker_pid = os.getpid()

    holding: str | None = None
    """The id of the job this worker runs; still set when its work loop ended in the middle of it."""

    def execute_job(self, job, queue):
        self.holding = job.id
        super().execute_job(job, queue)
        self.holding = None

    def setup_work_horse_signals(self):
        super().setup_work_horse_signals()
        die_with_parent(self._worker_pid)

    def unsubscribe(self):
        """rq's, without waiting for the remote-command listener's 60 s poll to end (redis-py 8.2
        joins that thread with no bound)."""
        if self.pubsub_thread:
            try:
                self.pubsub.unsubscribe()
            except REDIS_ERRORS:
                pass
            self.pubsub_thread.stop(timeout=1)
            self.pubsub.close()

    heartbeat_grace_seconds: int = 60
    """How long past a missed heartbeat the job counts as still running (``JOB_HEARTBEAT_GRACE_SECONDS``;
    rq's own grace is a fixed 60 s)."""

    def get_heartbeat_ttl(self, job, working_time: float = 0.0) -> int:
        interval = self.job_monitoring_interval
        if job.timeout and job.timeout > 0:
            interval = min(job.timeout - working_time, interval)
        return int(interval) + self.heartbeat_grace_seconds

    started: Callable[[], None] | None = None
    """Called once rq has registered this worker: it clears the mark that said the process was
    warming up (:meth:`store.Jobs.mark_starting`); from then on ``/readyz`` counts it."""

    def register_birth(self, *args, **kwargs):
        super().register_birth(*args, **kwargs)
        if self.started is not None:
            try:
                self.started()
            except REDIS_ERRORS:
                pass  # the mark expires by itself

    jobs: Jobs | None = None
    """The queue's jobs: each maintenance hands back the jobs Redis moved for a worker that never
    received them (a worker's dequeue can outlive Redis's restart in redis-py's retry)."""

    def clean_registries(self):
        if self.jobs is not None:
            try:
                hand_back_stranded(self.jobs)
            except REDIS_ERRORS as exc:
                self.log.warning("Worker %s: Redis unreachable in maintenance (%s)", self.name, exc)
        super().clean_registries()

    def maintain_heartbeats(self, job, execution):
        try:
            super().maintain_heartbeats(job, execution)
        except REDIS_ERRORS as exc:
            self.log.warning(
                "Worker %s: Redis unreachable while job %s runs (%s); it goes on", self.name, job.id, exc
            )


def connect(url: str) -> redis.Redis:
    """A connection for a worker: no read timeout (rq blocks on the queue), a short connect timeout."""
    return redis_client(url, socket_connect_timeout=5, health_check_interval=30)


def run(settings: Settings, name: str | None = None, burst: bool = False) -> None:
    """The work loop of one worker process, started again after anything but a requested stop."""
    stopping = []

    def stop(signum, frame):
        stopping.append(signum)

    from . import jobs  # imported here, the horses inherit it

    connection = connect(settings.redis_url)
    jobs_of_queue = Jobs(connection, Store.from_settings(connection, settings), settings)
    member = jobs_of_queue.mark_starting()
    log.info("worker: library warmed up in %.2f s", ss.warm_up())
    delay, generation = 1.0, 0
    held: tuple[str, str] | None = None  # (job id, worker name) of a job the last loop left mid-way
    while not stopping:
        worker = None
        started = time.monotonic()
        try:
            if held is not None:
                done = jobs_of_queue.hand_back(*held)
                log.warning("worker: job %s, left mid-way by an outage of Redis: %s", held[0], done)
                held = None
            if generation > 0:  # the loop ended: a job Redis gave a worker it never reached?
                hand_back_stranded(jobs_of_queue)
            worker = ResilientWorker(
                [settings.queue_name],
                connection=connect(settings.redis_url),
                serializer=JSONSerializer,
                name=name if name is None or generation == 0 else f"{name}-{generation}",
                job_monitoring_interval=settings.job_heartbeat_seconds,
                maintenance_interval=settings.maintenance_seconds,
                # an idle worker wakes from its blocking dequeue every MAINTENANCE_SECONDS (rq
                # blocks for worker_ttl - 15 s), so maintenance (requeueing the jobs of dead
                # workers) runs on time
                worker_ttl=15 + max(1, settings.maintenance_seconds),
            )
            worker.started = lambda: jobs_of_queue.mark_started(member)
            worker.jobs = jobs_of_queue
            worker.heartbeat_grace_seconds = settings.job_heartbeat_grace_seconds
            worker.work(burst=burst)
        except REDIS_ERRORS as exc:  # in its start-up or tear-down, outside rq's own handling
            log.warning("worker: Redis unreachable (%s)", exc)
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, stop)
        if worker is not None and (worker._shutdown_requested_date is not None or burst):
            return  # a stop was asked for (SIGTERM, SIGINT), or the burst is done
        if worker is not None and worker.horse_pid and alive(worker.horse_pid):
            os.waitpid(worker.horse_pid, 0)  # its job ends, stored or abandoned, before the loop starts again
        if worker is not None and worker.holding is not None:
            held = (worker.holding, worker.name)
        generation += 1
        servers = [connection, *filter(None, [jobs.cache_connection()])]
        if not all(map(answers, servers)):
            # the outage alone sets the wait: a backoff would oversleep Redis's return by up to 30 s
            log.warning("worker: the work loop ended; starting it again once Redis answers")
            while not stopping and not all(map(answers, servers)):
                time.sleep(REDIS_POLL_SECONDS)
            continue
        if time.monotonic() - started > 60:
            delay = 1.0
        log.warning("worker: the work loop ended; starting it again in %.0f s", delay)
        deadline = time.monotonic() + delay
        while not stopping and time.monotonic() < deadline:
            time.sleep(0.1)
        delay = min(2 * delay, 30.0)


def hand_back_stranded(jobs: Jobs) -> None:
    """:meth:`store.Jobs.hand_back_stranded`, each job logged. A failure of its own is logged
    with its traceback and the worker goes on: a look for stranded jobs that raised at every
    start once kept every worker from taking any job."""
    try:
        handed = jobs.hand_back_stranded()
    except REDIS_ERRORS:
        raise
    except Exception:
        log.exception("worker: the look for jobs stranded by an outage of Redis failed")
        return
    for job_id, done in handed:
        log.warning("worker: job %s, taken from the queue as Redis went away: %s", job_id, done)


def answers(connection: redis.Redis) -> bool:
    """Whether Redis answers a ping now (a server still loading its data does not)."""
    try:
        return bool(connection.ping())
    except REDIS_ERRORS:
        return False
