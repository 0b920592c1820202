"""The queue (store.Jobs) with real rq jobs run in this process (rq's SimpleWorker)."""

from __future__ import annotations

import pytest
from rq.job import Job
from rq.serializers import JSONSerializer

import shapespectra as ss
from store import NotFinished, NotFound, QuotaExceeded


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
    with pytest.raises(ss.ParameterError, match="k: must be below the mesh's vertex count minus one"):
        jobs.submit(cow.hash, "lb", {"k": 3000})
    with pytest.raises(NotFound, match="no decomposition"):
        jobs.state("unknown")
    assert jobs.queue.count == 0


def test_quota_counts_queued_jobs(store, jobs, run_jobs, cow, settings):
    jobs.settings = settings.model_copy(update={"max_active_jobs_per_client": 1})
    store.put_mesh(cow)
    jobs.submit(cow.hash, "m1", {"steps": 4}, client="a")
    with pytest.raises(QuotaExceeded, match="1 decompositions of yours"):
        jobs.submit(cow.hash, "m1", {"steps": 5}, client="a")
    jobs.submit(cow.hash, "m1", {"steps": 5}, client="b")  # another client has its own
    run_jobs()
    jobs.submit(cow.hash, "m1", {"steps": 6}, client="a")  # a's first job finished


def test_an_input_failure_is_final_and_kept(store, jobs, run_jobs, connection):
    mesh = ss.load_mesh(
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n", format="obj"
    )
    store.put_mesh(mesh)
    params = {"schedule": "uniform", "dt": 5, "steps": 3}
    dec_id = jobs.submit(mesh.hash, "m2", params)[0]["request"]["id"]
    run_jobs()
    state = jobs.state(dec_id)
    assert state["status"] == "failed" and state["error_kind"] == "input"
    assert "the flow stopped after" in state["error"]
    again, _ = jobs.submit(mesh.hash, "m2", params)
    assert again["status"] == "failed" and jobs.queue.count == 0  # not queued again
    job = Job.fetch(store.keys.job_id(dec_id), connection=connection, serializer=JSONSerializer)
    assert job.retries_left in (0, None)
