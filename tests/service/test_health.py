"""/healthz, /readyz and /metrics in this process, and the one table of error statuses."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

import service.errors
import store
from service.errors import STATUS, ServiceError, status_of
from service.main import create_app
from store import Settings


def test_health_ready_and_metrics(client, cow_id):
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")  # no worker listens on this test's queue
    assert ready.status_code == 503 and "no worker listens" in ready.json()["detail"]
    client.get(f"/v1/meshes/{cow_id}")
    client.get("/v1/meshes/nope")
    metrics = client.get("/metrics").text
    assert (
        'shapespectra_request_seconds_count{method="GET",route="/v1/meshes/{mesh_id}",status="200"} 1.0'
        in metrics
    )
    assert (
        'shapespectra_request_seconds_count{method="GET",route="/v1/meshes/{mesh_id}",status="404"} 1.0'
        in metrics
    )
    assert 'shapespectra_jobs{state="queued"} 0.0' in metrics


def test_without_redis_the_api_says_so():
    with TestClient(create_app(Settings(redis_url=None))) as client:
        response = client.get("/v1/meshes/x")
        assert response.status_code == 503 and "REDIS_URL" in response.json()["detail"]
        assert client.get("/v1/methods").status_code == 200  # needs no Redis


@pytest.mark.parametrize(
    "error",
    [
        cls
        for module in (store.errors, service.errors)
        for cls in vars(module).values()
        if isinstance(cls, type)
        and issubclass(cls, store.StoreError | ServiceError)
        and cls not in (store.StoreError, ServiceError)
    ],
    ids=lambda cls: cls.__name__,
)
def test_every_domain_error_has_one_status(error):
    status, headers = status_of(error.__new__(error))
    assert 400 <= status < 600 and error in STATUS
