"""Clients that are slow, on purpose or not: headers or bodies trickling in, and a large text mesh
being parsed, must not hold the service. Real uvicorn (``shapespectra serve``), real sockets."""

from __future__ import annotations

import socket
import threading
import time

import httpx
import numpy as np
import pytest
import trimesh

import shapespectra as ss
from tests.conftest import COW
from tests.service.conftest import ServeProcess

pytestmark = [pytest.mark.slow, pytest.mark.faults]


@pytest.fixture(scope="module")
def serve(tmp_path_factory):
    running = ServeProcess(
        tmp_path_factory.mktemp("slow") / "data",
        workers=1,
        REQUEST_HEADER_TIMEOUT_SECONDS="2",
        REQUEST_BODY_TIMEOUT_SECONDS="2",
    ).start()
    yield running
    running.stop()


def healthz_seconds(client: httpx.Client) -> float:
    start = time.perf_counter()
    assert client.get("/healthz").status_code == 200
    return time.perf_counter() - start


def test_trickling_headers_are_cut_off_and_others_are_served(serve):
    sockets = []
    for _ in range(300):
        s = socket.create_connection(("127.0.0.1", serve.port))
        s.sendall(b"POST /v1/meshes HTTP/1.1\r\nHo")
        sockets.append(s)
    started = time.monotonic()
    latencies = []
    closed = 0
    probe = httpx.Client(base_url=serve.url, timeout=10)
    while time.monotonic() - started < 5:
        latencies.append(healthz_seconds(probe))
        for s in sockets:
            try:
                s.send(b"s")  # a byte now and then, as a slow-loris client
            except OSError:
                pass
        time.sleep(0.5)
    for s in sockets:
        s.settimeout(2)
        try:
            closed += s.recv(1) == b""
        except (ConnectionResetError, TimeoutError):
            closed += 1
        s.close()
    assert closed == 300, closed
    assert max(latencies) < 0.5, latencies
    print(
        f"\n300 slow headers closed by the server; /healthz meanwhile at most {1e3 * max(latencies):.0f} ms"
    )


def test_a_stalled_body_is_answered_408(serve):
    with socket.create_connection(("127.0.0.1", serve.port)) as s:
        s.sendall(
            b"POST /v1/decompositions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b'Content-Length: 1000\r\n\r\n{"mesh_id": '
        )
        s.settimeout(10)
        started = time.monotonic()
        answer = b""
        while b"}" not in answer:
            chunk = s.recv(4096)
            if not chunk:
                break
            answer += chunk
    assert answer.startswith(b"HTTP/1.1 408") and b"stalled for 2 s" in answer, answer
    assert 1.5 < time.monotonic() - started < 6


def test_a_large_text_upload_holds_nothing_else(serve, tmp_path):
    """A 200k-vertex OBJ is parsed by the intake process: /healthz stays fast and a download of
    another mesh as OBJ (trimesh's writer, which shares a lock with its readers) does not wait."""
    nef = ss.load_mesh(COW)
    V, F = nef.vertices, nef.faces
    for _ in range(3):
        V, F = trimesh.remesh.subdivide(V, F)
    big = ss.export_mesh(V, F, "obj")
    probe = httpx.Client(base_url=serve.url, timeout=10)
    with httpx.Client(base_url=serve.url, timeout=120) as api:
        cow_id = api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]
        # the first OBJ download loads trimesh's writer (1.0 s of a 2.2 s upload once, on a slow
        # hour): made before the upload, so that the probes time only what the upload holds up
        assert probe.get(f"/v1/meshes/{cow_id}/file", params={"format": "obj"}).status_code == 200
        done = []
        upload = threading.Thread(
            target=lambda: done.append(api.post("/v1/meshes", files={"file": ("big.obj", big)}).status_code)
        )
        upload.start()
        started = time.perf_counter()
        latencies, downloads = [], []
        while upload.is_alive():
            latencies.append(healthz_seconds(probe))
            start = time.perf_counter()
            assert probe.get(f"/v1/meshes/{cow_id}/file", params={"format": "obj"}).status_code == 200
            downloads.append(time.perf_counter() - start)
            time.sleep(0.05)
        upload.join()
        upload_seconds = time.perf_counter() - started
    assert done == [201] and len(latencies) >= 3
    # a parse in the API's event loop (or a download behind trimesh's lock) would hold one probe
    # for most of the upload; on 2 cores shared by the test, the API and the intake process, a
    # probe can still wait for a time slice now and then (one of 30-odd took 0.32 s once), so the
    # typical probe is bounded tightly and the slowest of each against the upload's duration
    assert np.percentile(latencies, 90) < 0.1, latencies
    assert max(latencies) < 0.4 * upload_seconds and max(downloads) < 0.4 * upload_seconds, (
        upload_seconds,
        latencies,
        downloads,
    )
    print(
        f"\n{len(V):,}-vertex OBJ ({len(big) / 1e6:.0f} MB) parsed while /healthz took at most {1e3 * max(latencies):.0f} ms "
        f"and an OBJ download at most {1e3 * max(downloads):.0f} ms ({len(latencies)} probes)"
    )
