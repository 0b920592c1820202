"""50 clients at once for 10 s (SOAK_SECONDS; longer soaks with more), mixing uploads, decompositions and re-filters, against the API as
its own process: only documented answers, and the API's memory stays bounded."""

from __future__ import annotations

import collections
import io
import os
import random
import sys
import threading
import time

import httpx
import pytest
import trimesh

from tests.conftest import COW, perturbed_cow, rss_mb
from tests.service.conftest import ALLPASS, ROOT, child, free_port, wait_finished, worker_env

pytestmark = pytest.mark.slow
SECONDS = float(os.environ.get("SOAK_SECONDS", 10))
CLIENTS = 50
DOCUMENTED = {200, 201, 202, 409, 429}


def test_fifty_clients_at_once(live_settings, workers):
    port = free_port()
    env = worker_env(live_settings)
    api_proc = child(
        [sys.executable, "-m", "uvicorn", "service.asgi:app", "--port", str(port), "--log-level", "warning"],
        cwd=ROOT,
        env=env,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=url, timeout=60) as api:
            for _ in range(100):
                try:
                    if api.get("/healthz").status_code == 200:
                        break
                except httpx.TransportError:
                    time.sleep(0.1)
            mesh_id = api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]
            dec_id = api.post(
                "/v1/decompositions",
                json={"mesh_id": mesh_id, "method": "m1", "params": {"steps": 9, "bands": 8}},
            ).json()["id"]
            assert wait_finished(api, dec_id)[0]["status"] == "finished"
            api.post(f"/v1/decompositions/{dec_id}/filter", json=ALLPASS)
        start_rss = rss_mb(api_proc.pid)
        uploads = [perturbed_cow(seed) for seed in range(20)]
        counts: collections.Counter = collections.Counter()
        unexpected: list = []
        rss_samples: list[float] = []
        lock = threading.Lock()
        deadline = time.time() + SECONDS

        def client(n: int) -> None:
            rng = random.Random(n)
            with httpx.Client(base_url=url, timeout=120) as http:
                while time.time() < deadline:
                    roll = rng.random()
                    if roll < 0.1:
                        response = http.post("/v1/meshes", files={"file": ("m.ply", rng.choice(uploads))})
                    elif roll < 0.25:
                        response = http.post(
                            "/v1/decompositions",
                            json={
                                "mesh_id": mesh_id,
                                "method": "m1",
                                "params": {"steps": rng.randint(3, 40)},
                            },
                        )
                    elif roll < 0.3:
                        response = http.get(f"/v1/decompositions/{dec_id}")
                    else:
                        gains = [round(rng.uniform(0, 3), 2) for _ in range(8)]
                        response = http.post(f"/v1/decompositions/{dec_id}/filter", json={"gains": gains})
                        if response.status_code == 200:
                            assert trimesh.load(
                                io.BytesIO(response.content), file_type="glb", force="mesh"
                            ).vertices.shape == (2903, 3)
                    with lock:
                        counts[response.status_code] += 1
                        if response.status_code not in DOCUMENTED:
                            unexpected.append(
                                (response.request.url.path, response.status_code, response.text[:200])
                            )

        threads = [threading.Thread(target=client, args=(n,)) for n in range(CLIENTS)]
        for t in threads:
            t.start()
        while any(t.is_alive() for t in threads):
            rss_samples.append(rss_mb(api_proc.pid))
            time.sleep(1)
        for t in threads:
            t.join()
        print(
            f"\nsoak: {sum(counts.values())} requests in {SECONDS:.0f} s by {CLIENTS} clients: {dict(counts)}; "
            f"API RSS {start_rss:.0f} MB -> max {max(rss_samples):.0f} MB"
        )
        assert not unexpected, unexpected[:5]
        # a soak of every client, several requests each (398 in 10 s on a slow machine; this is
        # coverage, not a speed target)
        assert sum(counts.values()) > 4 * CLIENTS
        assert counts[200] > 0
        # bounded: the re-filter cache holds at most REFILTER_CACHE_BYTES
        assert max(rss_samples) < start_rss + 400
        half = len(rss_samples) // 2
        assert max(rss_samples[half:]) < max(rss_samples[:half]) + 100  # no steady growth
    finally:
        api_proc.terminate()
        api_proc.wait(timeout=30)
