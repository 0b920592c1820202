"""Jobs without overhead: POST a decomposition, poll it every 20 ms, against the library's own time.

    .venv/bin/python -m bench.jobs [--meshes ../shared/meshes] [--mesh cow.obj] [--repeats 7]

The library time is ``ss.decompose`` in this process, warm (after one run). The service time is
from the POST to the GET that reads ``finished``, over HTTP on loopback with ``shapespectra
serve`` and one worker; each request differs from the others by a 1e-9 change of ``eps``, so
every one is a real job (no cache hit) of the same cost. Medians of ``--repeats``; the target of
issue 13 is an overhead (service minus library) under 150 ms on the cow.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import httpx

import shapespectra as ss
from bench import MESH_DIR, report
from bench.machine import machine_line
from bench.service_process import running_service

POLL_SECONDS = 0.02
CASES = {"m3": {}, "m1": {}}


def library_seconds(mesh: ss.Mesh, method: str, repeats: int) -> float:
    ss.decompose(mesh, method=method)
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        ss.decompose(mesh, method=method)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def service_seconds(
    client: httpx.Client, mesh_id: str, method: str, repeats: int, offset: int
) -> list[float]:
    eps = ss.resolve_params(method)["eps"]
    times = []
    for i in range(repeats):
        body = {"mesh_id": mesh_id, "method": method, "params": {"eps": eps * (1 + 1e-9 * (offset + i + 1))}}
        started = time.perf_counter()
        dec = client.post("/v1/decompositions", json=body).json()
        while dec["status"] in ("queued", "running"):
            time.sleep(POLL_SECONDS)
            dec = client.get(f"/v1/decompositions/{dec['id']}").json()
        assert dec["status"] == "finished", dec
        times.append(time.perf_counter() - started)
    return times


def measure(mesh_path: Path, repeats: int) -> list[dict]:
    mesh = ss.load_mesh(mesh_path)
    rows = []
    with running_service(workers=1) as (base, _), httpx.Client(base_url=base, timeout=300) as client:
        mesh_id = client.post("/v1/meshes", files={"file": (mesh_path.name, mesh_path.read_bytes())}).json()[
            "id"
        ]
        for offset, method in enumerate(CASES):
            served = service_seconds(client, mesh_id, method, repeats, 1000 * offset)
            library = library_seconds(mesh, method, repeats)
            rows.append(
                {
                    "mesh": mesh_path.name,
                    "vertices": len(mesh.vertices),
                    "method": method,
                    "library_s": library,
                    "service_s": statistics.median(served),
                    "first_service_s": served[0],
                    "repeats": repeats,
                }
            )
    return rows


def print_table(rows: list[dict]) -> None:
    print("| mesh | method | library s | POST to finished s | overhead ms | first job s |")
    print("|---|---|---:|---:|---:|---:|")
    for r in rows:
        overhead = 1e3 * (r["service_s"] - r["library_s"])
        print(
            f"| {r['mesh']} ({r['vertices']:,} v) | {r['method']} | {r['library_s']:.3f} | {r['service_s']:.3f} "
            f"| {overhead:.0f} | {r['first_service_s']:.3f} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--mesh", default="cow.obj")
    parser.add_argument("--repeats", type=int, default=7)
    report.add_write_flag(parser)
    args = parser.parse_args()
    rows = measure(args.meshes / args.mesh, args.repeats)
    print(
        f"machine: {machine_line()}; medians of {args.repeats}, polling every {1e3 * POLL_SECONDS:.0f} ms\n"
    )
    with report.recorded() as tables:
        print_table(rows)
    if args.write:
        report.write_section("jobs", tables.getvalue())


if __name__ == "__main__":
    main()
