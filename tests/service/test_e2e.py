"""The service end to end with real processes: uvicorn on loopback, two ``python -m worker``."""

from __future__ import annotations

import concurrent.futures

import httpx
import numpy as np
import pytest
import redis
from rq import Queue, Worker

import shapespectra as ss
from tests.conftest import COW, wait_until
from tests.service.conftest import wait_finished

pytestmark = pytest.mark.slow


def test_upload_decompose_poll_filter(api, cow):
    mesh_id = api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]
    params = {"steps": 8, "bands": 7}
    response = api.post("/v1/decompositions", json={"mesh_id": mesh_id, "method": "m3", "params": params})
    assert response.status_code in (200, 202), response.text
    body, seen = wait_finished(api, response.json()["id"])
    assert body["status"] == "finished" and all(0 <= p <= 1 for p in seen)
    gains = [0.0, 0.5, 1.0, 1.0, 2.0, 1.0, 3.0]
    glb = api.post(f"/v1/decompositions/{body['id']}/filter", json={"gains": gains})
    expected = ss.decompose(cow, method="m3", **params).filtered(gains).vertices
    assert np.abs(ss.load_mesh(glb.content, format="glb").vertices - expected).max() < 1e-5 * np.ptp(
        cow.vertices
    )


def test_twenty_concurrent_identical_requests_make_one_job(base_url, api, live_settings):
    connection = redis.Redis.from_url(live_settings.redis_url)

    def done_jobs() -> int:
        return sum(
            w.successful_job_count
            for w in Worker.all(connection=connection)
            if live_settings.queue_name in w.queue_names()
        )

    mesh_id = api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]
    before = done_jobs()
    request = {"mesh_id": mesh_id, "method": "m1", "params": {"steps": 40, "dt": 2e-5}}

    def post(_):
        with httpx.Client(base_url=base_url, timeout=60) as client:
            return client.post("/v1/decompositions", json=request)

    with concurrent.futures.ThreadPoolExecutor(20) as pool:
        responses = list(pool.map(post, range(20)))
    assert {r.status_code for r in responses} <= {200, 202}
    ids = {r.json()["id"] for r in responses}
    assert len(ids) == 1
    assert wait_finished(api, ids.pop())[0]["status"] == "finished"
    # the worker counts the job right after its result is stored, in the pipeline that takes it
    # from the queue's started jobs: then no other job of it is waiting or running
    wait_until(lambda: done_jobs() > before, 30, "the worker counting its finished job")
    queue = Queue(live_settings.queue_name, connection=connection)
    assert done_jobs() - before == 1 and queue.count == 0 and queue.started_job_registry.count == 0


def test_ready_with_workers_and_metrics(api):
    ready = api.get("/readyz")
    assert ready.status_code == 200 and ready.json()["workers"] >= 2
    metrics = api.get("/metrics").text
    assert "shapespectra_request_seconds_bucket" in metrics
    assert 'shapespectra_jobs{state="finished"}' in metrics
