"""ntv's inner iterations: the library's compiled Chambolle-Pock loop against the same iteration
written plainly with scipy's sparse products and NumPy arrays, in the same run.

    .venv/bin/python -m bench.ntv [--meshes ../shared/meshes] [--iterations 100] [--repeats 3]

Both run the same iterations from the same state on the same operators (the face-adjacency
difference operator weighted by edge lengths, the face areas, built once:
:class:`shapespectra.methods.ntv.NormalTV`); the table gives milliseconds per iteration, the
ratio, and how far apart their results are. Then one synthesis (the screened Poisson
reconstruction, factorised once) per mesh. The issue's target: at least 10 times the plain one.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import shapespectra as ss
from bench import MESH_DIR, ROOT
from bench.machine import machine_line
from shapespectra.methods import ntv
from shapespectra.operators import Geometry

DEFAULT_MESHES = ("cow.obj", "homer.obj", "nefertiti.obj")


def find(mesh_dir: Path, name: str) -> Path:
    for place in (mesh_dir, ROOT / "tests" / "data", ROOT / "shapespectra" / "data"):
        if (place / name).is_file():
            return place / name
    raise FileNotFoundError(name)


def per_iteration(
    problem: ntv.NormalTV, g: np.ndarray, iterations: int, repeats: int
) -> tuple[float, np.ndarray]:
    """Median seconds per iteration of ``iterations`` (no early stop) from the same start, and the result."""
    times, result = [], None
    for _ in range(repeats):
        state = problem.start(g)
        started = time.perf_counter()
        result = problem.solve(g, 0.05, state, iterations, 0.0)
        times.append((time.perf_counter() - started) / iterations)
    return float(np.median(times)), result


def measure(path: Path, iterations: int, repeats: int) -> dict:
    mesh = ss.load_mesh(path)
    geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
    order = ntv.face_order(geom.F, geom.n)  # both on the faces in the library's order
    F, areas = geom.F[order], geom.areas[order]
    g = ntv.unit_face_normals(geom.V, F)
    compiled = ntv.NormalTV(geom.V, F, areas, compiled=True)
    plain = ntv.NormalTV(geom.V, F, areas, compiled=False)
    per_iteration(compiled, g, 2, 1)  # compiled (or loaded from numba's cache) before the clock
    fast, u_fast = per_iteration(compiled, g, iterations, repeats)
    slow, u_slow = per_iteration(plain, g, iterations, max(1, repeats // 2))
    started = time.perf_counter()
    reconstruction = ntv.NormalReconstruction(geom.V, geom.F, 1e-3)
    built = time.perf_counter() - started
    filtered = u_fast + 0.05 * np.random.default_rng(0).standard_normal(u_fast.shape)
    solves = []
    for _ in range(max(3, repeats)):
        started = time.perf_counter()
        reconstruction(filtered)
        solves.append(time.perf_counter() - started)
    return {
        "mesh": path.name,
        "faces": len(mesh.faces),
        "edges": len(compiled.graph.first),
        "iterations": iterations,
        "compiled_ms": 1e3 * fast,
        "scipy_ms": 1e3 * slow,
        "speedup": slow / fast,
        "max_difference": float(np.abs(u_fast - u_slow).max()),
        "poisson_factor_s": built,
        "poisson_solve_ms": 1e3 * float(np.median(solves)),
    }


def table(rows: list[dict]) -> str:
    lines = [
        "| mesh | faces | compiled ms/it | scipy ms/it | speedup | max diff | Poisson factor s | solve ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['mesh']} | {r['faces']:,} | {r['compiled_ms']:.2f} | {r['scipy_ms']:.2f} | "
            f"{r['speedup']:.1f}x | {r['max_difference']:.1e} | {r['poisson_factor_s']:.2f} | "
            f"{r['poisson_solve_ms']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--names", nargs="+", default=list(DEFAULT_MESHES))
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "ntv.json")
    args = parser.parse_args()
    rows = []
    for name in args.names:
        try:
            path = find(args.meshes, name)
        except FileNotFoundError:
            print(f"skipped {name}: not found", file=sys.stderr)
            continue
        rows.append(measure(path, args.iterations, args.repeats))
    print(machine_line())
    print(table(rows))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": machine_line(), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
