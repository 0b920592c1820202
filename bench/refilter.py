"""Re-filter latency over HTTP on loopback (issue 3's target: p50 under 20 ms on nefertiti).

    .venv/bin/python -m bench.refilter [--meshes ../shared/meshes] [--requests 200] [--repeats 3]

Starts ``shapespectra serve`` (embedded Redis, one worker) in a subprocess on a free port, uploads
nefertiti (50k vertices), decomposes it with m1 into 32 bands, then times POST .../filter with 4
random gains changed per request (the first request warms the in-process cache and is not counted),
from 1, 4 and 16 concurrent clients (threads of this process); each figure is the median of
``--repeats`` rounds of ``--requests`` requests. Also times the GLB encoding alone: the direct
writer against trimesh's exporter.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import httpx
import numpy as np
import trimesh

import shapespectra as ss
from bench import MESH_DIR
from bench.machine import machine_line
from bench.service_process import running_service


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


def measure(mesh_path: Path, requests: int = 200, repeats: int = 3, clients=(1, 4, 16)) -> list[dict]:
    """Re-filter latency and throughput over HTTP: one row per client count, medians of ``repeats`` rounds."""
    rows = []
    with running_service(workers=1) as (base, _):
        with httpx.Client(base_url=base, timeout=300) as client:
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
            for count in clients:
                rounds = [load(base, url, count, requests) for _ in range(repeats)]
                rows.append(
                    {
                        "clients": count,
                        "requests": sum(len(lat) for lat, _ in rounds),
                        "p50_ms": statistics.median(percentile(lat, 50) for lat, _ in rounds),
                        "p95_ms": statistics.median(percentile(lat, 95) for lat, _ in rounds),
                        "requests_per_s": statistics.median(rate for _, rate in rounds),
                        "repeats": repeats,
                    }
                )
    return rows


def encoding_ms(mesh_path: Path, repeats: int = 20) -> dict:
    """Median and p95 ms of the GLB encoding alone: the service's direct writer and trimesh's exporter."""
    mesh = ss.load_mesh(mesh_path)
    times: dict[str, list[float]] = {"direct": [], "trimesh": []}
    for _ in range(repeats):
        t = time.perf_counter()
        ss.export_mesh(mesh.vertices, mesh.faces, "glb")
        times["direct"].append(1e3 * (time.perf_counter() - t))
        t = time.perf_counter()
        trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(
            file_type="glb", include_normals=True
        )
        times["trimesh"].append(1e3 * (time.perf_counter() - t))
    return {k: {"p50_ms": statistics.median(v), "p95_ms": percentile(v, 95)} for k, v in times.items()}


def print_table(rows: list[dict], encoding: dict | None = None) -> None:
    print("| measure | p50 ms | p95 ms | requests/s |")
    print("|---|---:|---:|---:|")
    for r in rows:
        print(
            f"| POST /filter over HTTP, {r['clients']} client(s), {r['requests']} requests | {r['p50_ms']:.1f} | "
            f"{r['p95_ms']:.1f} | {r['requests_per_s']:.0f} |"
        )
    for name, label in (("direct", "direct writer (face setup included)"), ("trimesh", "trimesh exporter")):
        if encoding:
            e = encoding[name]
            print(f"| GLB encoding, {label} | {e['p50_ms']:.1f} | {e['p95_ms']:.1f} | |")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--requests", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    mesh_path = args.meshes / "nefertiti.obj"
    rows = measure(mesh_path, args.requests, args.repeats)
    print(
        f"machine: {machine_line()}; nefertiti, 32 bands, 4 gains changed; medians of {args.repeats} rounds\n"
    )
    print_table(rows, encoding_ms(mesh_path))


if __name__ == "__main__":
    main()
