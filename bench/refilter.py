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
            rng = np.random.default_rng(0)
            client.post(url, json={"gains": [1.0] * 32})  # warm the cache
            latencies = []
            for _ in range(args.requests):
                gains = np.ones(32)
                gains[rng.choice(32, 4, replace=False)] = rng.uniform(0, 3, 4)
                t = time.perf_counter()
                response = client.post(url, json={"gains": gains.tolist()})
                latencies.append(1e3 * (time.perf_counter() - t))
                assert response.status_code == 200 and response.content[:4] == b"glTF"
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
    print("| measure | p50 ms | p95 ms |")
    print("|---|---:|---:|")
    print(
        f"| POST /filter over HTTP ({args.requests} requests) | {percentile(latencies, 50):.1f} | {percentile(latencies, 95):.1f} |"
    )
    print(f"| GLB encoding, direct writer | {statistics.median(direct):.1f} | {percentile(direct, 95):.1f} |")
    print(
        f"| GLB encoding, trimesh exporter | {statistics.median(via_trimesh):.1f} | {percentile(via_trimesh, 95):.1f} |"
    )


if __name__ == "__main__":
    main()
