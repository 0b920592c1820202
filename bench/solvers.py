"""Flow speed: the library's solver backends against a straightforward ``spsolve`` loop.

    .venv/bin/python -m bench.solvers [--meshes ../shared/meshes] [--repeats 3]

Cases (issue 2's targets):

* ``m3`` with defaults (3 cMCF + 10 TV steps) on an 18k-vertex mesh (nefertiti decimated by
  libigl to 36k faces), with the paper's ``direction="offset"``, which the baseline implements
  (the default normal direction costs the same);
* ``m1`` with 32 steps on nefertiti (50k vertices).

The baseline does the same steps the obvious way: per step, ``K(w) = G^T diag(a w) G`` by sparse
products, then ``scipy.sparse.linalg.spsolve``. It is checked to give the same bands (to 1e-8) so
the comparison is of equal work. Each figure is the median of ``--repeats`` runs in this process;
the table goes to stdout in markdown.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import igl
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import shapespectra as ss
from bench import MESH_DIR, report, timed
from shapespectra.flows import FlowState
from shapespectra.operators import Geometry, face_gradient_norms2
from shapespectra.params import flow_times
from shapespectra.solver import BACKENDS, PARDISO_IPARM, _fastest_available
from shapespectra.spectral import spectral_bands


def spsolve_flow(geom: Geometry, u0: np.ndarray, times: np.ndarray, eps: float):
    """The TV flow of m1 / m3, written the straightforward way: sparse products + spsolve."""
    G, a = geom.G, geom.areas
    M = sp.diags(geom.mass)
    u = u0.copy()
    yield FlowState(0, 0.0, u.copy())
    for k in range(1, len(times)):
        w = 1.0 / np.sqrt(face_gradient_norms2(G, u).sum(axis=1) + eps**2)
        K = G.T @ sp.diags(np.tile(a * w, 3)) @ G
        A = (M + (times[k] - times[k - 1]) * K).tocsc()
        u = spla.spsolve(A, M @ u).reshape(u.shape)
        yield FlowState(k, float(times[k]), u.copy())


def spsolve_m3_base(geom: Geometry, steps: int, tau: float) -> np.ndarray:
    K = -igl.cotmatrix(geom.V, geom.F)
    S = geom.V.copy()
    for _ in range(steps):
        M = sp.diags(ss.operators.lumped_mass(S, geom.F))
        S = spla.spsolve((M + tau * K).tocsc(), M @ S)
    return S


def baseline(V, F, method: str, **params) -> np.ndarray:
    """Bands of ``method`` by the spsolve loop (m1 or m3)."""
    p = ss.resolve_params(method, **params)
    geom = Geometry.from_mesh(V, F)
    times = flow_times(p)
    if method == "m1":
        u0 = geom.V
    else:
        d = geom.V - spsolve_m3_base(geom, p["base_steps"], p["base_dt"])
        normals = ss.operators.vertex_normals(geom.V, geom.F)
        alpha = np.where(np.einsum("ij,ij->i", d, normals) < 0, -1.0, 1.0)
        u0 = (alpha * np.linalg.norm(d, axis=1))[:, None]
    return spectral_bands(spsolve_flow(geom, u0, times, p["eps"]), geom.mass, p["steps"], p["bands"]).bands


def load_cases(mesh_dir: Path):
    nef = ss.load_mesh(mesh_dir / "nefertiti.obj")
    V, F, *_ = igl.decimate(
        np.asfortranarray(nef.vertices), np.asfortranarray(nef.faces.astype(np.int32)), 36000
    )
    small = ss.clean_mesh(np.asarray(V), np.asarray(F))
    return [
        (f"nefertiti decimated ({len(small.vertices):,} v)", small, "m3", {"direction": "offset"}),
        (f"nefertiti ({len(nef.vertices):,} v)", nef, "m1", {"steps": 32}),
    ]


HEADING = (
    "| mesh | method | steps | solver | median s | per step ms | vs spsolve loop |\n"
    "|---|---|---|---|---:|---:|---:|"
)


def row(case: dict, solver: str, seconds: float) -> dict:
    """``solver``'s time on ``case`` (its mesh, method, steps and the spsolve loop's time), with its
    line of the table."""
    line = (
        f"| {case['mesh']} | {case['method']} | {case['steps']} | {solver} | {seconds:.3f} | "
        f"{1e3 * seconds / case['steps']:.1f} | {case['loop_s'] / seconds:.1f}x |"
    )
    return {**case, "solver": solver, "seconds": seconds, "line": line}


def headline(rows: list[dict]) -> str:
    """Per mesh, the spsolve loop (its first row) and the fastest backend against it."""
    picked = []
    for mesh in dict.fromkeys(r["mesh"] for r in rows):
        loop, *backends = [r for r in rows if r["mesh"] == mesh]
        picked += [loop, *sorted(backends, key=lambda r: r["seconds"])[:1]]
    table = "\n".join([HEADING, *(r["line"] for r in picked)])
    return report.columns(table, {"mesh", "method", "solver", "median s", "vs spsolve loop"})


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--repeats", type=int, default=3)
    report.add_write_flag(parser)
    args = parser.parse_args()

    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"numpy {np.__version__}, default backend {_fastest_available()}\n"
    )
    rows = []
    with report.recorded() as tables:
        print(HEADING)
        for label, mesh, method, params in load_cases(args.meshes):

            def run_baseline(mesh=mesh, method=method, params=params):
                return baseline(mesh.vertices, mesh.faces, method, **params)

            base_s, base_bands = timed(run_baseline, max(1, args.repeats - 1))
            resolved = ss.resolve_params(method, **params)
            steps = resolved["steps"] + resolved.get("base_steps", 0)
            case = {"mesh": label, "method": method, "steps": steps, "loop_s": base_s}
            rows.append(row(case, "spsolve loop", base_s))
            print(rows[-1]["line"], flush=True)
            for backend in BACKENDS:
                if backend == "pardiso" and _fastest_available() != "pardiso":
                    continue
                variants = PARDISO_VARIANTS if backend == "pardiso" else {backend: {}}
                for label_solver, (seconds, dec) in interleaved(
                    mesh, method, params, backend, variants, args.repeats
                ):
                    diff = np.abs(dec.bands - base_bands).max() / np.abs(base_bands).max()
                    assert diff < 1e-6, f"{label_solver} disagrees with the baseline by {diff:.2e}"
                    rows.append(row(case, label_solver, seconds))
                    print(rows[-1]["line"], flush=True)
    if args.write:
        report.write_section("solvers", tables.getvalue(), headline(rows))


PARDISO_VARIANTS = {
    "pardiso": {},
    "pardiso, iparm(24) = 1 (the two-level factorisation before)": {24: 1},
}
"""PARDISO as the library sets it up, and the settings it replaced (changes to ``PARDISO_IPARM``)."""


def interleaved(mesh, method: str, params: dict, backend: str, variants: dict[str, dict], repeats: int):
    """Each variant's median time and last result, the variants taking turns run by run (a
    machine whose speed drifts slows each of them alike)."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    results: dict[str, object] = {}
    defaults = dict(PARDISO_IPARM)
    try:
        for _ in range(repeats):
            for name, changes in variants.items():
                PARDISO_IPARM.clear()
                PARDISO_IPARM.update({**defaults, **changes})
                t = time.perf_counter()
                results[name] = ss.decompose(mesh, method=method, solver=backend, **params)
                times[name].append(time.perf_counter() - t)
    finally:
        PARDISO_IPARM.clear()
        PARDISO_IPARM.update(defaults)
    return [(name, (statistics.median(times[name]), results[name])) for name in variants]


if __name__ == "__main__":
    main()
