"""The readers' table against the path it replaced, on every input class that path handled.

    .venv/bin/python -m bench.readers [--meshes ../shared/meshes] [--size 500k]

Nefertiti at ``--size`` vertices (as in scaling.py) is written as each class of file: OBJ, OFF,
ASCII and binary PLY of triangles, of quads (pairs of neighbouring triangles merged) and of mixed
polygons, PLY triangle strips, binary STL and GLB. Each is read three ways, each in this process
with its peak traced memory (tracemalloc, which sees NumPy's buffers) and its time:

* ``read_raw``: the readers' table (``shapespectra.intake``), polygons then triangulated alike;
* the replaced path: trimesh's loader for the format called directly and its faces taken as
  triangles (``reshape(-1, 3)``), as ``load_mesh`` did before the table (what it read wrong);
* ``trimesh.load``: the reference for the triangle count and the area (of the same polygons in
  an OBJ for the files it cannot read: binary PLY of mixed lists, triangle strips).

A row says whether each path's triangles and area agree with the reference.
"""

from __future__ import annotations

import argparse
import io
import time
import tracemalloc
from pathlib import Path

import numpy as np

from bench import MESH_DIR, ROOT, report
from bench.machine import machine_line
from bench.scaling import build_mesh


def quads_of(V: np.ndarray, F: np.ndarray) -> tuple[list, list]:
    """Faces as quads where two neighbours merge (each triangle in one quad at most), else triangles."""
    import trimesh

    mesh = trimesh.Trimesh(V, F, process=False)
    used = np.zeros(len(F), bool)
    quads = []
    for (f, g), edge in zip(mesh.face_adjacency, mesh.face_adjacency_edges, strict=True):
        if used[f] or used[g]:
            continue
        a = [v for v in F[f] if v not in edge][0]
        b = [v for v in F[g] if v not in edge][0]
        i = list(F[f]).index(a)
        quads.append([a, F[f][(i + 1) % 3], b, F[f][(i + 2) % 3]])
        used[[f, g]] = True
    return quads, [list(t) for t in F[~used]]


def files(V: np.ndarray, F: np.ndarray, out: Path) -> dict[str, tuple[Path, str]]:
    import trimesh

    from shapespectra.testing import polygon_file, strips_ply

    quads, rest = quads_of(V, F)
    only_quads = quads  # the rest (triangles without a free neighbour) left out: a file of quads alone
    mixed = quads + rest
    made = {}
    for name, fmt, polygons, binary in (
        ("obj triangles", "obj", F.tolist(), False),
        ("obj quads", "obj", only_quads, False),
        ("obj mixed", "obj", mixed, False),
        ("off mixed", "off", mixed, False),
        ("ply ascii quads", "ply", only_quads, False),
        ("ply binary triangles", "ply", F.tolist(), True),
        ("ply binary quads", "ply", only_quads, True),
        ("ply binary mixed", "ply", mixed, True),
    ):
        path = out / f"readers-{name.replace(' ', '-')}.{fmt}"
        path.write_bytes(polygon_file(fmt, V, polygons, binary))
        made[name] = (path, fmt)
    path = out / "readers-ply-strips.ply"
    path.write_bytes(strips_ply(V, [list(t) for t in F], binary=True))
    made["ply binary strips"] = (path, "ply")
    for fmt in ("stl", "glb"):
        path = out / f"readers-{fmt}.{fmt}"
        path.write_bytes(trimesh.Trimesh(V, F, process=False).export(file_type=fmt))
        made[f"{fmt} triangles"] = (path, fmt)
    return made


def measured(fn) -> tuple[object, float, float]:
    """What ``fn()`` returns (or the exception it raised), its peak traced MB and seconds."""
    tracemalloc.start()
    started = time.perf_counter()
    try:
        result = fn()
    except Exception as exc:  # a path that cannot read the file: that is the finding
        result = exc
    seconds = time.perf_counter() - started
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return result, peak, seconds


def replaced_path(path: Path, fmt: str):
    """What ``load_mesh`` read before the readers' table: trimesh's loader for the format called
    directly (a text file read whole first, an OBJ's tabs and CRs made spaces and LFs), its faces
    taken as triangles."""
    import trimesh

    with path.open("rb") as stream:
        head = stream.read(1 << 20)
        stream.seek(0)
        binary = (
            fmt == "glb"
            or (fmt == "ply" and b"format binary" in head)
            or (fmt == "stl" and not head.startswith(b"solid"))
        )
        if not binary:
            data = stream.read()
            if fmt == "obj":
                data = data.replace(b"\t", b" ").replace(b"\r\n", b"\n").replace(b"\r", b"\n")
            stream = io.BytesIO(data)
        kwargs = trimesh.exchange.load.mesh_loaders[fmt](stream, skip_materials=True)
    if "geometry" in kwargs:
        kwargs = list(kwargs["geometry"].values())[0]
    V = np.asarray(kwargs.get("vertices"), np.float64).reshape(-1, 3)
    F = np.asarray(kwargs.get("faces"))
    return V, F.reshape(-1, 3)


def ours(path: Path, fmt: str):
    import shapespectra as ss

    raw = ss.intake.read_raw(path, fmt, ss.ReadLimits(max_vertices=10**8))
    return raw.vertices, ss.intake.triangulate(raw.faces, raw.vertices)[0]


def reference(path: Path, fmt: str):
    import trimesh

    mesh = trimesh.load(io.BytesIO(path.read_bytes()), file_type=fmt, process=False, force="mesh")
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def area(result) -> float | None:
    if isinstance(result, Exception):
        return None
    V, F = result
    if F.size == 0 or F.max() >= len(V):
        return None
    return float(
        0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    )


def verdict(result, truth: tuple[int, float]) -> str:
    if isinstance(result, Exception):
        return f"fails ({type(result).__name__})"
    faces, a = len(result[1]), area(result)
    right = faces == truth[0] and a is not None and abs(a - truth[1]) <= 1e-6 * truth[1]
    return "right" if right else f"wrong: {faces:,} triangles, area {a if a is None else round(a, 4)}"


def print_table(rows: list[tuple]) -> None:
    print(
        "| file | MB | trimesh.load triangles | readers' table | peak MB | s | replaced path | peak MB | s |"
    )
    print("|---|---:|---:|---|---:|---:|---|---:|---:|")
    for name, mb, ref, new, new_mb, new_s, old, old_mb, old_s in rows:
        print(
            f"| {name} | {mb:.0f} | {ref} | {new} | {new_mb:.0f} | {new_s:.2f} | {old} | {old_mb:.0f} | {old_s:.2f} |"
        )


def headline(rows: list[tuple]) -> str:
    """Per format, the file the replaced path did worst on: wrong or failed first, then slowest."""
    formats: dict[str, list[tuple]] = {}
    for r in rows:
        formats.setdefault(r[0].split()[0], []).append(r)
    worst = [max(own, key=lambda r: (r[6] != "right", r[8])) for own in formats.values()]
    table = report.printed(print_table, worst)
    return report.columns(table, {"file", "readers' table", "peak MB", "s", "replaced path"})


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--size", default="500k")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    report.add_write_flag(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    data = np.load(build_mesh(args.meshes, args.size, args.out))
    V, F = data["V"], data["F"]
    rows = []
    made = files(V, F, args.out)
    # the file of the same polygons trimesh.load can read, for those it cannot
    same_as = {"ply binary mixed": "obj mixed", "ply binary strips": "obj triangles"}
    for name, (path, fmt) in made.items():
        source = made[same_as.get(name, name)]
        truth_result, _, _ = measured(lambda source=source: reference(*source))
        truth = None if isinstance(truth_result, Exception) else (len(truth_result[1]), area(truth_result))
        new, new_mb, new_s = measured(lambda path=path, fmt=fmt: ours(path, fmt))
        old, old_mb, old_s = measured(lambda path=path, fmt=fmt: replaced_path(path, fmt))
        note = f"{truth[0]:,}" + (f" (of the {same_as[name]})" if name in same_as else "")
        rows.append(
            (
                name,
                path.stat().st_size / 2**20,
                note,
                verdict(new, truth),
                new_mb,
                new_s,
                verdict(old, truth),
                old_mb,
                old_s,
            )
        )
        print(f"  {name}: done", flush=True)
    print(f"\nmachine: {machine_line()}; nefertiti at {len(V):,} vertices, {len(F):,} triangles\n")
    with report.recorded() as tables:
        print_table(rows)
    if args.write:
        report.write_section("readers", tables.getvalue(), headline(rows))


if __name__ == "__main__":
    main()
