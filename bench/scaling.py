"""Scaling: the same shape at growing resolution, time and peak memory against n for m1 and m3.

    .venv/bin/python -m bench.scaling [--meshes ../shared/meshes] [--sizes 10k 50k 200k 1m]

Meshes: the same shape at each size: nefertiti (50k vertices) decimated by libigl to the size, or
to the size / 4^k and then midpoint-subdivided k times (200k: nefertiti subdivided once; 1m:
decimated to 15.6k, subdivided three times). Each case runs in its own process, whose peak RSS
(``VmHWM``) is its own; times are the decomposition's wall time, split into assembly, numeric
factorisation and solves by timing the library's solver calls. The fitted exponent is the slope
of log(time) against log(n).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bench import MESH_DIR, ROOT, report
from bench.machine import machine, machine_line, memory_mb

CASES = {"m1": {"steps": 32}, "m3": {}}


def vertex_count(size: str) -> int:
    """``"10k"`` -> 10,000; ``"1m"`` -> 1,000,000."""
    scale = {"k": 10**3, "m": 10**6}[size[-1].lower()]
    return round(float(size[:-1]) * scale)


def build_mesh(mesh_dir: Path, size: str, out: Path) -> Path:
    import igl
    import trimesh

    import shapespectra as ss

    target = out / f"nefertiti-{size}.npz"
    if target.exists():
        return target
    out.mkdir(parents=True, exist_ok=True)
    mesh = ss.load_mesh(mesh_dir / "nefertiti.obj")
    V, F = mesh.vertices, mesh.faces
    wanted = vertex_count(size)
    # midpoint subdivision multiplies the vertex count by about 4
    times = max(0, int(np.ceil(np.log(wanted / len(V)) / np.log(4) - 0.01)))
    base = wanted / 4**times
    if base < 0.98 * len(V):
        V, F, *_ = igl.decimate(np.asfortranarray(V), np.asfortranarray(F.astype(np.int32)), round(2 * base))
    for _ in range(times):
        V, F = trimesh.remesh.subdivide(V, F)
    clean = ss.clean_mesh(np.asarray(V), np.asarray(F), max_vertices=10**8)
    np.savez(target, V=clean.vertices, F=clean.faces)
    return target


def load_built(path: str | Path):
    """The mesh :func:`build_mesh` saved at ``path``, cleaned as the service does at upload."""
    import shapespectra as ss

    data = np.load(path)
    return ss.clean_mesh(data["V"], data["F"], max_vertices=10**8)


def run_case(
    path: str, method: str, params: dict | None = None, warm: bool = False, repeats: int = 0
) -> dict:
    """In a fresh process: one decomposition of the mesh at ``path``, cleaned first (as the
    service does at upload: ``clean_s``, not in ``seconds``), timed by phase; with ``warm``, after
    :func:`shapespectra.warm_up`, as a worker's first job (``warm_up_s`` says how long that took);
    with ``repeats``, that many more after it, their median in ``steady_s``."""
    import shapespectra as ss
    from shapespectra import operators, solver

    warm_up_s = ss.warm_up() if warm else 0.0
    t = time.perf_counter()
    if path.endswith(".npz"):
        mesh = load_built(path)
    else:
        mesh = ss.load_mesh(path)
    clean_s = time.perf_counter() - t
    phases = {"assembly": 0.0, "factorisation": 0.0, "solve": 0.0}

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                phases[name] += time.perf_counter() - t

        return wrapper

    operators.StiffnessAssembler.system_data = timed("assembly", operators.StiffnessAssembler.system_data)
    solver.SPDSolver.factor = timed("factorisation", solver.SPDSolver.factor)
    solver.SPDSolver.solve = timed("solve", solver.SPDSolver.solve)
    params = CASES[method] if params is None else params
    t = time.perf_counter()
    dec = ss.decompose(mesh, method=method, **params)
    total = time.perf_counter() - t
    first_phases = dict(phases)  # the first decomposition's, not the repeats'
    steps = dec.steps_run + dec.params.get("base_steps", 0) if method != "lb" else 0
    again = []
    for _ in range(repeats):
        t = time.perf_counter()
        ss.decompose(mesh, method=method, **params)
        again.append(time.perf_counter() - t)
    return {
        "n": len(mesh.vertices),
        "method": method,
        "seconds": total,
        "steps": steps,
        **first_phases,
        "peak_rss_gb": memory_mb(os.getpid())[1] / 1024,
        "warm_up_s": warm_up_s,
        "clean_s": clean_s,
        "steady_s": float(np.median(again)) if again else None,
    }


def run_case_in_fresh_process(
    path: str | Path, method: str, params: dict | None = None, warm: bool = False, repeats: int = 0
) -> dict:
    """:func:`run_case` in a new Python process, so the peak memory is that case's own."""
    command = [sys.executable, "-m", "bench.scaling", "--case", str(path), method, json.dumps(params)]
    command += (["--warm"] if warm else []) + ["--repeats", str(repeats)]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def print_table(rows: list[dict]) -> None:
    print("| method | vertices | steps | total s | assembly s | factorisation s | solve s | peak GB |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['method']} | {r['n']:,} | {r['steps']} | {r['seconds']:.2f} | {r['assembly']:.2f} | "
            f"{r['factorisation']:.2f} | {r['solve']:.2f} | {r['peak_rss_gb']:.2f} |"
        )


def print_growth(rows: list[dict]) -> None:
    """Each method's fitted exponent: the slope of log(time) against log(n)."""
    for method in CASES:
        n = np.array([r["n"] for r in rows if r["method"] == method], float)
        s = np.array([r["seconds"] for r in rows if r["method"] == method])
        if len(n) > 1:
            print(f"{method}: time ~ n^{np.polyfit(np.log(n), np.log(s), 1)[0]:.2f}")


def headline(rows: list[dict]) -> str:
    """Each method at the largest size, and the growth fitted over every size."""
    largest = max(r["n"] for r in rows)
    table = report.printed(print_table, [r for r in rows if r["n"] == largest])
    kept = report.columns(table, {"method", "vertices", "total s", "factorisation s", "peak GB"})
    return f"{kept}\n{report.printed(print_growth, rows)}"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--sizes", nargs="+", default=["10k", "50k", "200k", "1m"])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--case", nargs=3, help=argparse.SUPPRESS)  # path, method, params as JSON
    parser.add_argument("--warm", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--repeats", type=int, default=0, help=argparse.SUPPRESS)
    report.add_write_flag(parser)
    args = parser.parse_args()
    if args.case:
        path, method, params = args.case
        print(json.dumps(run_case(path, method, json.loads(params), args.warm, args.repeats)))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for size in args.sizes:
        path = build_mesh(args.meshes, size, args.out)
        for method in CASES:
            rows.append(run_case_in_fresh_process(path, method))
            r = rows[-1]
            print(
                f"  {method} n={r['n']:,}: {r['seconds']:.1f} s, {r['peak_rss_gb']:.2f} GB", file=sys.stderr
            )
    print(f"machine: {machine_line()}\n")
    with report.recorded() as tables:
        print_table(rows)
        print()
        print_growth(rows)
    if args.write:
        report.write_section("scaling", tables.getvalue(), headline(rows))
    (args.out / "scaling.json").write_text(json.dumps({"machine": machine(), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
