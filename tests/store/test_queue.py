"""The queue (store.Jobs) with real rq jobs run in this process (rq's SimpleWorker)."""

from __future__ import annotations

import time

import pytest
from rq.job import Job
from rq.serializers import JSONSerializer

import shapespectra as ss
from store import NotFinished, NotFound, QuotaExceeded
from tests.samples import NEEDLE_FAILING_M2, needle_obj


def test_submit_run_and_state(store, jobs, run_jobs, cow):
    store.put_mesh(cow)
    state, finished = jobs.submit(cow.hash, "m1", {"steps": 5})
    assert not finished and state["status"] == "queued"
    dec_id = state["request"]["id"]
    assert state["request"]["params"] == ss.resolve_params("m1", steps=5)
    with pytest.raises(NotFinished, match="is queued, not finished"):
        jobs.finished_meta(dec_id)
    assert jobs.submit(cow.hash, "m1", {"steps": 5})[0]["request"]["id"] == dec_id  # the same job
    assert jobs.queue.count == 1
    run_jobs()
    assert jobs.state(dec_id)["status"] == "finished"
    assert jobs.submit(cow.hash, "m1", {"steps": 5})[1] is True
    assert store.table(jobs.finished_meta(dec_id)).n_bands == 4


def test_refusals_before_queueing(store, jobs, cow):
    with pytest.raises(NotFound, match="no mesh"):
        jobs.submit("nope", "m1", {})
    store.put_mesh(cow)
    with pytest.raises(ss.ParameterError, match="steps: must be at most 2000 on this service"):
        jobs.submit(cow.hash, "m1", {"steps": 2001})
    with pytest.raises(ss.ParameterError, match="k: must be at most 2000 on this service"):
        jobs.submit(cow.hash, "lb", {"k": 3000})  # (the cow's 2,903 vertices would refuse it too)
    with pytest.raises(NotFound, match="no decomposition"):
        jobs.state("unknown")
    with pytest.raises(
        ss.ParameterError,
        match="steps: naive on 2,903 vertices and 5,804 faces with steps = 2000 would take about",
    ):
        jobs.settings = jobs.settings.model_copy(update={"max_job_seconds": 10})
        jobs.submit(cow.hash, "naive", {"steps": 2000})
    assert jobs.queue.count == 0


def test_quota_counts_queued_jobs(store, jobs, run_jobs, cow, settings):
    jobs.settings = settings.model_copy(update={"max_active_jobs_per_client": 1})
    for client in ("a", "b"):
        store.put_mesh(cow, client=client)
    jobs.submit(cow.hash, "m1", {"steps": 4}, client="a")
    with pytest.raises(QuotaExceeded, match="1 decompositions of yours"):
        jobs.submit(cow.hash, "m1", {"steps": 5}, client="a")
    jobs.submit(cow.hash, "m1", {"steps": 5}, client="b")  # another client has its own
    run_jobs()
    jobs.submit(cow.hash, "m1", {"steps": 6}, client="a")  # a's first job finished


def test_an_input_failure_is_final_and_kept(store, jobs, run_jobs, connection):
    mesh = ss.load_mesh(needle_obj(), format="obj")
    store.put_mesh(mesh)
    params = NEEDLE_FAILING_M2["params"]
    dec_id = jobs.submit(mesh.hash, "m2", params)[0]["request"]["id"]
    run_jobs()
    state = jobs.state(dec_id)
    assert state["status"] == "failed" and state["error_kind"] == "input"
    assert "the flow stopped after" in state["error"]
    again, _ = jobs.submit(mesh.hash, "m2", params)
    assert again["status"] == "failed" and jobs.queue.count == 0  # not queued again
    job = Job.fetch(store.keys.job_id(dec_id), connection=connection, serializer=JSONSerializer)
    assert job.retries_left in (0, None)


def test_a_queued_job_is_canceled_and_runs_again_when_asked(store, jobs, run_jobs, cow):
    store.put_mesh(cow)
    dec_id = jobs.submit(cow.hash, "m1", {"steps": 4})[0]["request"]["id"]
    state = jobs.cancel(dec_id)
    assert state["status"] == "canceled" and "POST it again" in state["error"]
    run_jobs()
    assert jobs.state(dec_id)["status"] == "canceled"  # nothing ran it
    assert jobs.submit(cow.hash, "m1", {"steps": 4})[0]["status"] == "queued"
    run_jobs()
    assert jobs.state(dec_id)["status"] == "finished"
    assert jobs.cancel(dec_id)["status"] == "finished"  # a finished one stays finished


def test_quota_is_atomic_under_concurrent_submissions(store, jobs, cow, settings):
    """50 different requests at once against a quota of 20: exactly 20 are queued."""
    import concurrent.futures

    jobs.settings = settings.model_copy(update={"max_active_jobs_per_client": 20})
    store.put_mesh(cow, client="c")

    def submit(steps):
        try:
            jobs.submit(cow.hash, "m1", {"steps": steps}, client="c")
            return True
        except QuotaExceeded:
            return False

    with concurrent.futures.ThreadPoolExecutor(25) as pool:
        accepted = list(pool.map(submit, range(10, 60)))
    assert sum(accepted) == 20 and jobs.queue.count == 20


def test_a_reservation_is_all_or_nothing(store, jobs, settings):
    jobs.settings = settings.model_copy(update={"max_active_jobs_per_client": 3})
    jobs.reserve("c", ["a", "b"])
    with pytest.raises(QuotaExceeded):
        jobs.reserve("c", ["c", "d"])  # 2 + 2 > 3: neither is taken
    assert {m.decode() for m in store.redis.zrange(store.keys.active_jobs("c"), 0, -1)} == {"a", "b"}


def test_a_job_redis_moved_for_a_worker_that_never_got_it_is_handed_back(store, jobs, run_jobs, cow):
    """Redis gone in the middle of rq's dequeue: the job sits in rq's intermediate list, queued,
    with no execution, for a worker that never received it. It is found (and not a moment too
    early: a worker that has just taken one starts it within the settling time) and queued
    again at the front, without a retry; then it runs."""
    from rq.intermediate_queue import IntermediateQueue

    store.put_mesh(cow)
    state, _ = jobs.submit(cow.hash, "m1", {"steps": 5})
    dec_id = state["request"]["id"]
    intermediate = IntermediateQueue(jobs.queue.key, connection=jobs.redis).key
    job_id = jobs.redis.lmove(jobs.queue.key, intermediate, "LEFT", "RIGHT").decode()  # rq's dequeue
    assert jobs.queue.count == 0
    assert jobs.stranded(settle_seconds=0.1) == [job_id]
    assert jobs.hand_back_stranded(settle_seconds=0.1) == [(job_id, "requeued")]
    assert jobs.queue.count == 1 and jobs.redis.llen(intermediate) == 0
    assert jobs.hand_back_stranded(settle_seconds=0.1) == []  # a second worker's look: nothing twice
    run_jobs()
    assert jobs.state(dec_id)["status"] == "finished"


def test_a_stranded_job_whose_dead_execution_is_still_listed_is_handed_back(store, jobs, cow):
    """A worker SIGKILLed mid-job leaves its execution's id in the job's registry after the
    execution's own record is gone; rq's get_executions then raises, and so did every worker
    that looked for stranded jobs at its start (the job waited for ever). The dead execution
    counts as none: the job is found and handed back."""
    from rq.intermediate_queue import IntermediateQueue
    from rq.job import Job
    from rq.serializers import JSONSerializer

    store.put_mesh(cow)
    jobs.submit(cow.hash, "m1", {"steps": 5})
    intermediate = IntermediateQueue(jobs.queue.key, connection=jobs.redis).key
    job_id = jobs.redis.lmove(jobs.queue.key, intermediate, "LEFT", "RIGHT").decode()
    job = Job.fetch(job_id, connection=jobs.redis, serializer=JSONSerializer)
    jobs.redis.zadd(job.execution_registry.key, {"a-dead-execution": time.time() + 600})
    with pytest.raises(ValueError):
        job.execution_registry.get_executions()  # rq's own reading of it
    assert jobs.hand_back_stranded(settle_seconds=0.1) == [(job_id, "requeued")]
    assert jobs.queue.count == 1


def test_a_stranded_job_whose_execution_is_a_dead_workers_is_handed_back(store, jobs, cow):
    """Both serve's workers SIGKILLed, the busy one first: its job is released and queued again,
    and the idle one takes it into rq's intermediate list and dies before it starts it. The
    released execution's record lives on for its time to live, but its worker is unregistered:
    the job counts as stranded and is handed back at once (it waited a minute for rq's own
    cleanup, which then queued it a second time beside the hand-back: it ran twice)."""
    from rq.executions import Execution
    from rq.intermediate_queue import IntermediateQueue
    from rq.job import Job
    from rq.serializers import JSONSerializer

    store.put_mesh(cow)
    jobs.submit(cow.hash, "m1", {"steps": 5})
    intermediate = IntermediateQueue(jobs.queue.key, connection=jobs.redis).key
    job_id = jobs.redis.lmove(jobs.queue.key, intermediate, "LEFT", "RIGHT").decode()
    job = Job.fetch(job_id, connection=jobs.redis, serializer=JSONSerializer)
    with jobs.redis.pipeline() as pipe:
        Execution.create(job, ttl=600, pipeline=pipe, worker_name="a-worker-that-died")
        pipe.execute()
    assert [e.worker_name for e in job.execution_registry.get_executions()] == ["a-worker-that-died"]
    assert jobs.stranded(settle_seconds=0.1) == [job_id]
    assert jobs.hand_back_stranded(settle_seconds=0.1) == [(job_id, "requeued")]
    assert jobs.queue.count == 1


@pytest.mark.parametrize("restarted", [False, True])
def test_a_stranded_job_whose_execution_is_a_dead_workers_namesakes_is_handed_back(
    store, jobs, cow, restarted
):
    """As above, but serve started both workers again under their names before they looked:
    the name is registered again, by a process born after the execution began (the job waited a
    minute, until the dead execution's record lapsed). The worker that began it, still
    registered (``restarted=False``), keeps the job its own."""
    from rq import Worker
    from rq.executions import Execution
    from rq.intermediate_queue import IntermediateQueue
    from rq.job import Job
    from rq.serializers import JSONSerializer

    store.put_mesh(cow)
    jobs.submit(cow.hash, "m1", {"steps": 5})
    name = f"{jobs.settings.queue_name}-namesake"
    worker = Worker([jobs.queue.name], connection=jobs.redis, name=name, serializer=JSONSerializer)
    worker.register_birth()
    try:
        intermediate = IntermediateQueue(jobs.queue.key, connection=jobs.redis).key
        job_id = jobs.redis.lmove(jobs.queue.key, intermediate, "LEFT", "RIGHT").decode()
        job = Job.fetch(job_id, connection=jobs.redis, serializer=JSONSerializer)
        with jobs.redis.pipeline() as pipe:
            Execution.create(job, ttl=600, pipeline=pipe, worker_name=name)
            pipe.execute()
        if restarted:  # SIGKILLed, released (rq's register_death) and started again under its name
            worker.register_death()
            time.sleep(0.01)
            worker = Worker([jobs.queue.name], connection=jobs.redis, name=name, serializer=JSONSerializer)
            worker.register_birth()
        assert jobs.stranded(settle_seconds=0.1) == ([job_id] if restarted else [])
    finally:
        worker.register_death()
