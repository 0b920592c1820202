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
import functools
import statistics
import time
from pathlib import Path

import httpx
import numpy as np
import trimesh

import shapespectra as ss
from bench import MESH_DIR, report
from bench.machine import machine_line
from bench.service_process import running_service


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def load(
    base: str, url: str, clients: int, requests: int, bands: int = 32
) -> tuple[list[float], list[float], float]:
    """``requests`` re-filters spread over ``clients`` threads; latencies over HTTP (ms), the
    server's own times (its ``Server-Timing`` header, ms) and requests/s."""
    import threading

    latencies: list[float] = []
    server: list[float] = []
    lock = threading.Lock()

    def client(seed: int, count: int) -> None:
        rng = np.random.default_rng(seed)
        with httpx.Client(base_url=base, timeout=120) as http:
            for _ in range(count):
                gains = np.ones(bands)
                gains[rng.choice(bands, 4, replace=False)] = rng.uniform(0, 3, 4)
                t = time.perf_counter()
                response = http.post(url, json={"gains": gains.tolist()})
                elapsed = 1e3 * (time.perf_counter() - t)
                assert response.status_code == 200 and response.content[:4] == b"glTF"
                with lock:
                    latencies.append(elapsed)
                    server.append(float(response.headers["Server-Timing"].split("dur=")[1]))

    threads = [threading.Thread(target=client, args=(i, requests // clients)) for i in range(clients)]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return latencies, server, len(latencies) / (time.perf_counter() - start)


METHOD_PARAMS = {"m1": {"steps": 33, "bands": 32}, "ntv": {"components": 31, "iterations": 100}}
"""The decomposition each --method re-filters: 32 bands (ntv's 31 components and its remainder)."""


def measure(
    mesh_path: Path,
    requests: int = 200,
    repeats: int = 3,
    clients=(1, 4, 16),
    api_processes: int = 1,
    method: str = "m1",
) -> list[dict]:
    """Re-filter latency and throughput over HTTP: one row per client count, medians of ``repeats``
    rounds, with ``api_processes`` API processes, of ``method``'s decomposition (:data:`METHOD_PARAMS`)."""
    rows = []
    with running_service(workers=1, api_processes=api_processes) as (base, _):
        with httpx.Client(base_url=base, timeout=300) as client:
            mesh_id = client.post(
                "/v1/meshes", files={"file": (mesh_path.name, mesh_path.read_bytes())}
            ).json()["id"]
            dec = client.post(
                "/v1/decompositions",
                json={"mesh_id": mesh_id, "method": method, "params": METHOD_PARAMS[method]},
            ).json()
            while dec["status"] in ("queued", "running"):
                time.sleep(0.2)
                dec = client.get(f"/v1/decompositions/{dec['id']}").json()
            assert dec["status"] == "finished", dec
            url = f"/v1/decompositions/{dec['id']}/filter"
            for _ in range(4 * api_processes):  # warm every process's cache (connections spread)
                with httpx.Client(base_url=base, timeout=300) as fresh:
                    fresh.post(url, json={"gains": [1.0] * 32})
            for count in clients:
                rounds = [load(base, url, count, requests) for _ in range(repeats)]
                rows.append(
                    {
                        "method": method,
                        "clients": count,
                        "api_processes": api_processes,
                        "requests": sum(len(lat) for lat, _, _ in rounds),
                        "p50_ms": statistics.median(percentile(lat, 50) for lat, _, _ in rounds),
                        "p95_ms": statistics.median(percentile(lat, 95) for lat, _, _ in rounds),
                        "server_p50_ms": statistics.median(percentile(own, 50) for _, own, _ in rounds),
                        "requests_per_s": statistics.median(rate for _, _, rate in rounds),
                        "repeats": repeats,
                    }
                )
    return rows


def encoding_ms(mesh_path: Path, repeats: int = 20) -> dict:
    """Median and p95 ms and bytes of the GLB encoding alone, per ``compress`` option of the
    service's writer (its face setup done once, as a re-filter's), and trimesh's exporter."""
    mesh = ss.load_mesh(mesh_path)
    encoders = {c: ss.mesh_encoder(mesh.faces, "glb", c) for c in ss.EXPORT_FORMATS["glb"].compressions}
    exporters = {f"compress={c}": functools.partial(encode, mesh.vertices) for c, encode in encoders.items()}
    exporters["trimesh exporter"] = lambda: trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(
        file_type="glb", include_normals=True
    )
    report = {}
    for name, export in exporters.items():
        size = len(export())
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            export()
            times.append(1e3 * (time.perf_counter() - t))
        report[name] = {"p50_ms": statistics.median(times), "p95_ms": percentile(times, 95), "bytes": size}
    return report


def print_table(rows: list[dict], encoding: dict | None = None) -> None:
    print("| measure | p50 ms | p95 ms | server p50 ms | requests/s |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| POST /filter over HTTP, {r.get('method', 'm1')}, {r['clients']} client(s), {r['api_processes']} API process(es), "
            f"{r['requests']} requests | {r['p50_ms']:.1f} | "
            f"{r['p95_ms']:.1f} | {r['server_p50_ms']:.1f} | {r['requests_per_s']:.0f} |"
        )
    for name, e in (encoding or {}).items():
        print(f"| GLB encoding, {name}, {e['bytes']:,} bytes | {e['p50_ms']:.1f} | {e['p95_ms']:.1f} | | |")


def headline(rows: list[dict], encoding: dict | None = None) -> str:
    """One client against one and two API processes, and the GLB encoding against trimesh's."""
    fewest = min(r["clients"] for r in rows)
    peers = {k: v for k, v in (encoding or {}).items() if k in ("compress=none", "trimesh exporter")}
    table = report.printed(print_table, [r for r in rows if r["clients"] == fewest], peers)
    return report.columns(table, {"measure", "p50 ms", "server p50 ms", "requests/s"})


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--requests", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--api-processes", nargs="+", type=int, default=[1, 2], help="default: 1 and 2")
    parser.add_argument("--method", choices=sorted(METHOD_PARAMS), default="m1")
    parser.add_argument("--clients", nargs="+", type=int, default=[1, 4, 16])
    report.add_write_flag(parser)
    args = parser.parse_args()
    mesh_path = args.meshes / "nefertiti.obj"
    rows = [
        row
        for processes in args.api_processes
        for row in measure(
            mesh_path, args.requests, args.repeats, tuple(args.clients), processes, args.method
        )
    ]
    print(
        f"machine: {machine_line()}; nefertiti, {args.method}, 32 bands, 4 gains changed; medians of "
        f"{args.repeats} rounds\n"
    )
    encoding = encoding_ms(mesh_path)
    with report.recorded() as tables:
        print_table(rows, encoding)
    if args.write:
        report.write_section("refilter", tables.getvalue(), headline(rows, encoding))


if __name__ == "__main__":
    main()
