"""Memory and time of large uploads: binary files are read into arrays without a copy of the file.

    .venv/bin/python -m bench.upload [--meshes ../shared/meshes] [--size 3m] [--formats ply stl glb obj]

The mesh is nefertiti at ``--size`` vertices (as in scaling.py), written as binary PLY, binary STL,
GLB and OBJ. Two measurements:

* the library, in this process: peak traced memory (tracemalloc, which sees NumPy's buffers) of
  ``load_mesh(path)``, which streams binary files into arrays, against ``load_mesh(bytes)``, which
  holds the whole file too; both against the cleaned arrays' own size;
* the service: each file POSTed to a fresh ``shapespectra serve`` (embedded Redis, no worker) as
  multipart from disk; the API process's peak RSS above its RSS before the upload.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from pathlib import Path

import httpx
import numpy as np

import shapespectra as ss
from bench import MESH_DIR, ROOT, report
from bench.machine import machine_line, memory_mb
from bench.scaling import build_mesh
from bench.service_process import running_service
from shapespectra.cli import EXAMPLE_MESH
from shapespectra.formats import write_mesh


def traced_peak_mb(fn, *args) -> float:
    tracemalloc.start()
    try:
        fn(*args)
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def upload(path: Path, limit_bytes: int) -> tuple[float, float, float]:
    """Seconds, API RSS before and peak during one multipart upload of ``path``, in a fresh service."""
    with running_service(workers=0, MAX_VERTICES="20000000", MAX_UPLOAD_BYTES=str(limit_bytes)) as (
        base,
        proc,
    ):
        with httpx.Client(base_url=base, timeout=600) as client:
            client.post("/v1/meshes", files={"file": ("warm.obj", EXAMPLE_MESH.read_bytes())})
            before, _ = memory_mb(proc.pid)
            t = time.perf_counter()
            with path.open("rb") as fh:
                response = client.post("/v1/meshes", files={"file": (path.name, fh)})
            seconds = time.perf_counter() - t
            assert response.status_code == 201, response.text
            _, peak = memory_mb(proc.pid)
    return seconds, before, peak


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--size", default="3m")
    parser.add_argument("--formats", nargs="+", default=["ply", "stl", "glb", "obj"])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    report.add_write_flag(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    data = np.load(build_mesh(args.meshes, args.size, args.out))
    V, F = data["V"], data["F"]
    arrays_mb = (V.astype(np.float64).nbytes + F.astype(np.int64).nbytes) / 2**20
    rows = []
    for fmt in args.formats:
        path = args.out / f"nefertiti-{args.size}.{fmt}"
        if not path.exists():
            write_mesh(path, V, F)
        file_mb = path.stat().st_size / 2**20
        streamed = traced_peak_mb(ss.load_mesh, path)
        whole = traced_peak_mb(lambda: ss.load_mesh(path.read_bytes(), fmt))  # noqa: B023 (called at once)
        seconds, before, peak = upload(path, 2 * path.stat().st_size)
        rows.append((fmt, file_mb, streamed, whole, seconds, peak - before))
        print(f"  {fmt}: {file_mb:.0f} MB, upload {seconds:.1f} s", flush=True)
    print(
        f"\nmachine: {machine_line()}; nefertiti "
        f"{len(V):,} vertices, {len(F):,} faces; cleaned arrays (float64 vertices, int64 faces) {arrays_mb:.0f} MB\n"
    )
    with report.recorded() as tables:
        print(
            "| format | file MB | load_mesh(path) peak MB | load_mesh(bytes) peak MB | upload s | API peak RSS above idle MB |"
        )
        print("|---|---:|---:|---:|---:|---:|")
        for fmt, file_mb, streamed, whole, seconds, api in rows:
            print(f"| {fmt} | {file_mb:.0f} | {streamed:.0f} | {whole:.0f} | {seconds:.1f} | {api:.0f} |")
    if args.write:
        report.write_section("upload", tables.getvalue())


if __name__ == "__main__":
    main()
