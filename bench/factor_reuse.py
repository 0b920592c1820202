"""Would reusing a factorisation across flow steps pay? Conjugate gradients on each step's matrix,
preconditioned by the previous step's factor, beside the exact solve it would replace.

    .venv/bin/python -m bench.factor_reuse [--meshes ../shared/meshes] [--rtol 1e-10]
    .venv/bin/python -m bench.factor_reuse --size 1m --methods m1   # m1 (32 steps) on 1M vertices

Each method's flow on nefertiti decimated to 18k vertices runs with its exact factorisations (the
bands are the library's); beside every step, the same system is solved by CG started from and
preconditioned by the previous step's PARDISO factor, to a relative residual ``--rtol`` per
column. The table gives, per method, the iterations a step took, the CG time per step against the
exact step's factorisation and solve (the same run, the same matrices), and the largest
difference of the CG solution from the exact one (normalised units: the shape has area 1).
Reuse pays where the iterations times a solve cost less than a factorisation.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

import shapespectra as ss
from bench import MESH_DIR, ROOT, report
from bench.machine import machine_line
from bench.scaling import build_mesh
from bench.solvers import load_cases
from shapespectra.methods import METHODS
from shapespectra.operators import Geometry
from shapespectra.solver import SPDSolver

FLOWS = {"naive": {"steps": 20}, "m1": {"steps": 20}, "m2": {"steps": 20}, "m3": {"direction": "offset"}}


class ReuseProbe(SPDSolver):
    """An exact solver of one pattern that times, beside each solve, CG preconditioned by the
    factor of the matrix before.

    A flow whose ``channels`` each have a matrix of their own factorises them in turn, so the
    matrix before of the same channel is ``channels`` factorisations back: ``channels + 1`` inner
    solvers take turns, one holding this matrix's factor and the others the ones before.
    """

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, n: int, rtol: float, channels: int = 1):
        super().__init__(indptr, indices, n)
        self._solvers = [SPDSolver(indptr, indices, n, self.backend) for _ in range(channels + 1)]
        self._channels = channels
        self._current = self._previous = self._solvers[0]
        self._has_previous = False
        self._matrix = None
        self._factor_s = 0.0
        self.rtol = rtol
        self.steps: list[dict] = []

    def factor(self, data: np.ndarray) -> None:
        turns = len(self._solvers)
        self._current = self._solvers[self.factorizations % turns]
        self._previous = self._solvers[(self.factorizations - self._channels) % turns]
        self._has_previous = self.factorizations >= self._channels
        started = time.perf_counter()
        self._current.factor(data)
        self._factor_s = time.perf_counter() - started
        self.factorizations += 1
        upper = self._current._upper
        self._matrix = (upper + upper.T - sp.diags(upper.diagonal())).tocsr()

    def solve(self, B: np.ndarray, accept=None) -> np.ndarray:
        started = time.perf_counter()
        exact = self._current.solve(B, accept)  # (the flow's bounds, as the solver it stands for takes them)
        exact_s = self._factor_s + time.perf_counter() - started
        if self._has_previous:
            started = time.perf_counter()
            x, iterations = preconditioned_cg(self._matrix, B, self._previous.solve, self.rtol)
            self.steps.append(
                {
                    "iterations": iterations,
                    "cg_s": time.perf_counter() - started,
                    "exact_s": exact_s,
                    "error": float(np.abs(x - exact).max()),
                }
            )
        return exact

    def close(self) -> None:
        for solver in self._solvers:
            solver.close()


def preconditioned_cg(A, B: np.ndarray, precondition, rtol: float, max_iterations: int = 500):
    """CG on every column of ``B`` ``(n, C)`` at once, from ``precondition(B)``; returns the
    solution ``(n, C)`` and the iterations taken (each one preconditioner solve and one product)."""
    B = np.asarray(B, dtype=np.float64)
    x = precondition(B)
    r = B - A @ x
    goal = rtol * np.linalg.norm(B, axis=0)
    z = precondition(r)
    p = z.copy()
    rz = np.einsum("ij,ij->j", r, z)
    for iteration in range(1, max_iterations + 1):
        if np.all(np.linalg.norm(r, axis=0) <= goal):
            return x, iteration - 1
        Ap = A @ p
        alpha = rz / np.einsum("ij,ij->j", p, Ap)
        x += alpha * p
        r -= alpha * Ap
        z = precondition(r)
        rz_next = np.einsum("ij,ij->j", r, z)
        p = z + (rz_next / rz) * p
        rz = rz_next
    return x, max_iterations


def measure(mesh_dir: Path, rtol: float, size: str = "18k", methods: list[str] | None = None) -> list[dict]:
    """Each method of ``methods`` (default all of :data:`FLOWS`) on nefertiti at ``size``
    vertices: 18k, or another size of :func:`bench.scaling.build_mesh` with each method's
    defaults (m1: 32 steps)."""
    if size == "18k":
        mesh, flows = load_cases(mesh_dir)[0][1], FLOWS
    else:
        data = np.load(build_mesh(mesh_dir, size, ROOT / "bench" / "results"))
        mesh, flows = ss.clean_mesh(data["V"], data["F"], max_vertices=10**8), dict.fromkeys(FLOWS, {})
    ss.warm_up()
    rows = []
    for method, params in flows.items():
        if methods and method not in methods:
            continue
        geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
        chosen = METHODS.lookup(method)
        channels = 3 if chosen.per_channel else 1
        probe = ReuseProbe(geom.assembler.indptr, geom.assembler.indices, geom.n, rtol, channels)
        chosen.decompose(geom, chosen.resolve(params), solver=probe)
        steps = probe.steps
        iterations = [s["iterations"] for s in steps]
        exact = sum(s["exact_s"] for s in steps)
        cg = sum(s["cg_s"] for s in steps)
        rows.append(
            {
                "method": method,
                "vertices": geom.n,
                "solves": len(steps),
                "iterations_median": statistics.median(iterations),
                "iterations_max": max(iterations),
                "exact_ms": 1e3 * exact / len(steps),
                "cg_ms": 1e3 * cg / len(steps),
                "cg_over_exact": cg / exact,
                "max_error": max(s["error"] for s in steps),
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--rtol", type=float, default=1e-10)
    parser.add_argument(
        "--size", default="18k", help="nefertiti's vertex count: 18k (decimated), or 200k, 1m, ..."
    )
    parser.add_argument("--methods", nargs="+", choices=list(FLOWS), help="default: every one")
    report.add_write_flag(parser)
    args = parser.parse_args()
    print(machine_line())
    with report.recorded() as tables:
        print(f"\nCG preconditioned by the previous step's factor, to a relative residual of {args.rtol:g}\n")
        print(
            "| method | vertices | solves | CG iterations, median (max) | exact step ms | CG step ms | CG / exact | largest difference |"
        )
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        for r in measure(args.meshes, args.rtol, args.size, args.methods):
            print(
                f"| {r['method']} | {r['vertices']:,} | {r['solves']} | {r['iterations_median']:g} ({r['iterations_max']}) "
                f"| {r['exact_ms']:.1f} | {r['cg_ms']:.1f} | {r['cg_over_exact']:.1f}x | {r['max_error']:.1e} |"
            )
    if args.write:
        report.write_section("factor_reuse", tables.getvalue())


if __name__ == "__main__":
    main()
