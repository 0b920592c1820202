"""Re-filter latency over HTTP on loopback (issue 3's target: p50 under 20 ms on nefertiti).

    .venv/bin/python bench/refilter.py [--meshes ../shared/meshes] [--requests 200]

Starts ``shapespectra serve`` (embedded Redis, one worker) in a subprocess on a free port, uploads
nefertiti (50k vertices), decomposes it with m1 into 32 bands, then times POST .../filter with 4
random gains changed per request (the first request warms the in-process cache and is not counted).
Also times the GLB encoding alone: the direct writer against trimesh's exporter.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
import trimesh

import shapespectra as ss
from service.glb import encode_glb


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def load(base: str, url: str, clients: int, requests: int) -> tuple[list[float], float]:
    """``requests`` re-filters spread over ``clients`` threads; latencies (ms) and requests/s."""
    import threading

    latencies: list[float] = []
    lock = threading.Lock()

    def client(seed: int, count: int) -> None:
        rng = np.random.default_rng(seed)
        with httpx.Client(base_url=base, timeout=120) as http:
            for _ in range(count):
                gains = np.ones(32)
                gains[rng.choice(32, 4, replace=False)] = rng.uniform(0, 3, 4)
                t = time.perf_counter()
                response = http.post(url, json={"gains": gains.tolist()})
                elapsed = 1e3 * (time.perf_counter() - t)
                assert response.status_code == 200 and response.content[:4] == b"glTF"
                with lock:
                    latencies.append(elapsed)

    threads = [threading.Thread(target=client, args=(i, requests // clients)) for i in range(clients)]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return latencies, len(latencies) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--meshes", type=Path, default=Path(__file__).resolve().parents[1] / ".." / "shared" / "meshes"
    )
    parser.add_argument("--requests", type=int, default=200)
    args = parser.parse_args()
    mesh_path = args.meshes / "nefertiti.obj"

    port = free_port()
    data_dir = tempfile.mkdtemp(prefix="shapespectra-bench-")
    env = {k: v for k, v in os.environ.items() if k != "REDIS_URL"}
    env.update(DATA_DIR=data_dir, KEY_PREFIX="bench:", QUEUE_NAME="bench")
    server = subprocess.Popen(
        [sys.executable, "-m", "shapespectra", "serve", "--port", str(port), "--workers", "1"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=300) as client:
            for _ in range(200):
                try:
                    if client.get("/readyz").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                time.sleep(0.1)
            mesh_id = client.post(
                "/v1/meshes", files={"file": (mesh_path.name, mesh_path.read_bytes())}
            ).json()["id"]
            dec = client.post(
                "/v1/decompositions",
                json={"mesh_id": mesh_id, "method": "m1", "params": {"steps": 33, "bands": 32}},
            ).json()
            while dec["status"] in ("queued", "running"):
                time.sleep(0.2)
                dec = client.get(f"/v1/decompositions/{dec['id']}").json()
            assert dec["status"] == "finished", dec
            url = f"/v1/decompositions/{dec['id']}/filter"
            client.post(url, json={"gains": [1.0] * 32})  # warm the cache
            concurrency = {}
            for clients in (1, 4, 16):
                concurrency[clients] = load(f"http://127.0.0.1:{port}", url, clients, args.requests)
    finally:
        server.terminate()
        server.wait(timeout=30)

    mesh = ss.load_mesh(mesh_path)
    direct = []
    via_trimesh = []
    for _ in range(20):
        t = time.perf_counter()
        encode_glb(mesh.vertices, mesh.faces)
        direct.append(1e3 * (time.perf_counter() - t))
        t = time.perf_counter()
        trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(
            file_type="glb", include_normals=True
        )
        via_trimesh.append(1e3 * (time.perf_counter() - t))

    print(
        f"machine: {os.cpu_count()} cores; nefertiti {len(mesh.vertices):,} vertices, 32 bands, 4 gains changed\n"
    )
    print("| measure | p50 ms | p95 ms | requests/s |")
    print("|---|---:|---:|---:|")
    for clients, (lat, rate) in concurrency.items():
        print(
            f"| POST /filter over HTTP, {clients} client(s), {len(lat)} requests | {percentile(lat, 50):.1f} | "
            f"{percentile(lat, 95):.1f} | {rate:.0f} |"
        )
    print(
        f"| GLB encoding, direct writer (face setup included) | {statistics.median(direct):.1f} | "
        f"{percentile(direct, 95):.1f} | |"
    )
    print(
        f"| GLB encoding, trimesh exporter | {statistics.median(via_trimesh):.1f} | {percentile(via_trimesh, 95):.1f} | |"
    )


if __name__ == "__main__":
    main()
