"""/healthz, /readyz and /metrics in this process, and the one table of error statuses."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

import service.errors
import store
from service.errors import STATUS, ServiceError, status_of
from service.main import create_app
from service.settings import ServiceSettings
from tests.conftest import COW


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
    with TestClient(create_app(ServiceSettings(redis_url=None))) as client:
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


def test_an_unhandled_error_is_a_json_500_and_counted(settings, monkeypatch):
    from service.main import create_app

    app = create_app(settings)

    def broken(mesh_id, client):
        raise RuntimeError("a bug")

    monkeypatch.setattr(app.state.resources.store, "require_mesh_view", broken)
    with TestClient(app, raise_server_exceptions=False) as client:
        response = client.get("/v1/meshes/x")
        assert response.status_code == 500 and response.headers["content-type"] == "application/json"
        assert response.json() == {
            "detail": "internal error (RuntimeError); it was logged. Try again, or report it"
        }
        metrics = client.get("/metrics").text
    assert (
        'shapespectra_request_seconds_count{method="GET",route="/v1/meshes/{mesh_id}",status="500"} 1.0'
        in metrics
    )


def test_an_internal_error_leaves_the_connection_open(settings, monkeypatch):
    """Over a real server: a 500 used to close the kept-alive connection (Starlette's handler of
    Exception raises the error again to uvicorn), and the client's next request on it failed with
    ECONNRESET. Two requests on one socket: the 500, then an answer."""
    import socket

    from service.main import create_app
    from tests.service.conftest import LiveServer

    app = create_app(settings)

    def broken(mesh_id, client):
        raise RuntimeError("a bug")

    monkeypatch.setattr(app.state.resources.store, "require_mesh_view", broken)
    with LiveServer(app) as url:
        port = int(url.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port), timeout=10) as conn:
            answers = []
            for path in ("/v1/meshes/x", "/v1/formats"):
                conn.sendall(f"GET {path} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
                answers.append(read_response(conn))
    assert answers[0][0] == 500 and b"internal error (RuntimeError)" in answers[0][1]
    assert answers[1][0] == 200 and b"glb" in answers[1][1]


def read_response(conn) -> tuple[int, bytes]:
    """One HTTP/1.1 response with a Content-Length off ``conn``: its status and body."""
    data = b""
    while b"\r\n\r\n" not in data:
        data += conn.recv(65536)
    head, body = data.split(b"\r\n\r\n", 1)
    lines = head.decode().split("\r\n")
    length = next(int(line.split(":", 1)[1]) for line in lines if line.lower().startswith("content-length:"))
    while len(body) < length:
        body += conn.recv(65536)
    return int(lines[0].split()[1]), body


def test_request_bodies_past_the_limit_are_413(settings, cow_id):
    from tests.service.conftest import client_for

    with client_for(settings, max_request_bytes=1000) as small:
        body = {"mesh_id": cow_id, "method": "m1", "params": {}, "band_dtype": "float32", "pad": "x" * 2000}
        declared = small.post("/v1/decompositions", json=body)
        assert declared.status_code == 413 and "MAX_REQUEST_BYTES" in declared.json()["detail"]

        def chunks():  # no Content-Length: counted as it streams in
            yield b'{"gains": ['
            for _ in range(500):
                yield b"1.0,"
            yield b"1.0]}"

        streamed = small.post(
            "/v1/decompositions/x/filter", content=chunks(), headers={"content-type": "application/json"}
        )
        assert streamed.status_code == 413
        assert small.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).status_code in (
            200,
            201,
        )


def test_empty_api_keys_are_refused_at_start_up():
    with pytest.raises(ValueError, match="API_KEYS holds an empty key"):
        ServiceSettings(api_keys=[""])


@pytest.mark.slow
def test_readyz_says_a_worker_is_starting_until_it_listens(settings):
    """From the moment a worker process marks itself starting (before it loads the library's
    solvers) until rq has registered it, /readyz says it is starting, never to start one; then 200."""
    import sys
    import time

    import httpx

    from tests.service.conftest import ROOT, LiveServer, child, stop_worker, worker_env

    with LiveServer(create_app(settings)) as url, httpx.Client(base_url=url, timeout=10) as api:
        assert "start one with" in api.get("/readyz").json()["detail"]
        worker = child([sys.executable, "-m", "worker"], cwd=ROOT, env=worker_env(settings))
        try:
            seen, deadline = [], time.monotonic() + 60
            while time.monotonic() < deadline:
                ready = api.get("/readyz")
                seen.append((ready.json()["status"], ready.json().get("detail", "")))
                if ready.status_code == 200:
                    break
                if seen[-1][0] == "starting":
                    assert ready.headers["retry-after"] == "1" and "warming up" in ready.json()["detail"]
                time.sleep(0.01)
            assert seen[-1][0] == "ready", seen[-20:]
            first = [status for status, _ in seen].index(
                "starting"
            )  # (a warm-up takes half a second or more)
            # from then on never told to start a worker (a probe past its own 0.8 s deadline on a
            # busy machine says so, and is no such message)
            told = [detail for _, detail in seen[first:] if "start one with" in detail]
            assert not told, seen[first:]
            assert ready.json()["workers"] == 1
        finally:
            stop_worker(worker)
