"""ntv measured: its speed against a plain scipy implementation of the same iteration, how far its
inner problems are from converged, and what each of the reference implementation's choices
changes (docs/method.md, "ntv: what differs from the reference").

    .venv/bin/python -m bench.ntv [--meshes ../shared/meshes] [--parts speed convergence reference]

* speed: the compiled inner loop against :func:`shapespectra.methods.ntv._dual_fista_np`, the
  same iteration written with scipy's sparse products and NumPy arrays, from the same state on the
  same operators, in one run: milliseconds per iteration, and a whole decomposition at the
  defaults (the plain one on the meshes below 20k faces only: on nefertiti it takes minutes). Then
  the screened Poisson reconstruction: its factorisation and one re-filter's solve.
* convergence: the decomposition at the defaults, with 4 times the iterations and a tenth of the
  tolerance, against one with 12 times the iterations and ``tol`` 1e-7: per component the
  area-weighted RMS difference over the component's own size (the largest), the spectrum's
  largest relative change and its shares' largest change, how many inner problems ran to the cap,
  and the largest certified error bound.
* first call: a fresh process's first decomposition of bob at the defaults against its steady time
  in a process that goes on (``bench.cold_start``'s measure; medians of 3 processes).
* reference: the same iteration with one of the reference's choices each (the update ``v += f - u``
  under a shrinking alpha, TV weights ``sqrt(l_e)``, a data term without face areas), each on the
  case that shows its effect.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

import shapespectra as ss
from bench import MESH_DIR, ROOT, report
from bench.machine import machine_line
from shapespectra.methods import ntv
from shapespectra.operators import Geometry
from shapespectra.testing import noisy_icosphere, normal_error

SPEED_MESHES = ("cow.obj", "bob.off", "nefertiti.obj")
CONVERGENCE_MESHES = ("bob.off", "nefertiti.obj")
REFERENCE_ITERATIONS = 24_000
"""The converged reference's cap: 12 times the default's, with ``tol`` 1e-7."""
PLAIN_WHOLE_BELOW = 20_000
"""Faces below which the plain implementation also runs a whole decomposition."""


def find(mesh_dir: Path, name: str) -> Path:
    for place in (mesh_dir, ROOT / "tests" / "data", ROOT / "shapespectra" / "data"):
        if (place / name).is_file():
            return place / name
    raise FileNotFoundError(name)


def operators(V: np.ndarray, F: np.ndarray, compiled: bool) -> tuple[ntv.NormalTV, np.ndarray, Geometry]:
    """The inner problem of ``(V, F)`` in the library's face order, and its unit normals."""
    geom = Geometry.from_mesh(V, F)
    order = ntv.face_order(geom.F, geom.n)
    F, areas = geom.F[order], geom.areas[order]
    return ntv.NormalTV(geom.V, F, areas, compiled=compiled), ntv.unit_face_normals(geom.V, F), geom


def per_iteration(problem: ntv.NormalTV, g: np.ndarray, iterations: int) -> tuple[float, np.ndarray]:
    """Seconds per iteration of ``iterations`` (no early stop) from a zero dual, and the solution."""
    state = problem.start()
    started = time.perf_counter()
    u = problem.solve(g, 0.05, state, iterations, 0.0)
    return (time.perf_counter() - started) / iterations, u.copy()


def speed(path: Path) -> dict:
    mesh = ss.load_mesh(path)
    fast, g, geom = operators(mesh.vertices, mesh.faces, True)
    plain, _, _ = operators(mesh.vertices, mesh.faces, False)
    per_iteration(fast, g, 2)  # loaded from numba's cache before the clock
    compiled_s, u_fast = min(per_iteration(fast, g, 200) for _ in range(3))
    plain_s, u_plain = per_iteration(plain, g, 200)
    params = ss.resolve_params("ntv")
    started = time.perf_counter()
    ntv.normal_tv_bands(geom, params, compiled=True)
    whole_fast = time.perf_counter() - started
    whole_plain = None
    if len(mesh.faces) < PLAIN_WHOLE_BELOW:
        started = time.perf_counter()
        ntv.normal_tv_bands(geom, params, compiled=False)
        whole_plain = time.perf_counter() - started
    started = time.perf_counter()
    reconstruction = ntv.NormalReconstruction(geom.V, geom.F, params["screening"])
    factor = time.perf_counter() - started
    filtered = ntv.unit_face_normals(geom.V, geom.F) + 0.05 * np.random.default_rng(0).standard_normal(
        g.shape
    )
    solves = []
    for _ in range(5):
        started = time.perf_counter()
        reconstruction(filtered)
        solves.append(time.perf_counter() - started)
    return {
        "mesh": path.name,
        "faces": len(mesh.faces),
        "compiled_ms": 1e3 * compiled_s,
        "plain_ms": 1e3 * plain_s,
        "max_difference": float(np.abs(u_fast - u_plain).max()),
        "whole_compiled_s": whole_fast,
        "whole_plain_s": whole_plain,
        "poisson_factor_s": factor,
        "poisson_solve_ms": 1e3 * float(np.median(solves)),
    }


def convergence(path: Path) -> dict:
    mesh = ss.load_mesh(path)
    geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
    runs = {
        "defaults": {},
        "4x": {"iterations": 8000, "tol": 1e-5},
        "ref": {"iterations": REFERENCE_ITERATIONS, "tol": 1e-7},
    }
    out: dict = {"mesh": path.name, "faces": len(mesh.faces)}
    bands = {}
    for name, change in runs.items():
        params = ss.resolve_params("ntv", **change)
        capped = [0]
        solve = ntv.NormalTV.solve

        def counting(self, g, alpha, state, iterations, tol, solve=solve, capped=capped):
            before = self.iterations_run
            u = solve(self, g, alpha, state, iterations, tol)
            capped[0] += self.iterations_run - before == iterations
            return u

        ntv.NormalTV.solve = counting
        try:
            started = time.perf_counter()
            result = ntv.normal_tv_bands(geom, params, compiled=True)
        finally:
            ntv.NormalTV.solve = solve
        bands[name] = result
        out[name] = {"seconds": time.perf_counter() - started, "at_cap": capped[0], "solver": result.solver}
    reference = bands["ref"]

    def size(b: np.ndarray) -> np.ndarray:
        return np.sqrt(np.einsum("bfc,bfc,f->b", b, b, geom.areas))

    shares = reference.spectrum / reference.spectrum.sum()
    for name in ("defaults", "4x"):
        b = bands[name]
        out[name] |= {
            "component_difference": float((size(b.bands - reference.bands) / size(reference.bands)).max()),
            "spectrum_difference": float(
                (np.abs(b.spectrum - reference.spectrum) / reference.spectrum).max()
            ),
            "share_difference": float(np.abs(b.spectrum / b.spectrum.sum() - shares).max()),
        }
    b, more = bands["defaults"], bands["4x"]
    out["defaults_vs_4x"] = {
        "component_difference": float((size(b.bands - more.bands) / size(more.bands)).max()),
        "share_difference": float(
            np.abs(b.spectrum / b.spectrum.sum() - more.spectrum / more.spectrum.sum()).max()
        ),
    }
    return out


def chain(problem: ntv.NormalTV, f: np.ndarray, alpha: np.ndarray, rescaled: bool = True) -> np.ndarray:
    """The Bregman iteration's solutions ``u_k`` ``(K, m, 3)``, with the library's update or the
    plain ``v += f - u`` (``rescaled=False``)."""
    state, v, solutions = problem.start(), np.zeros_like(f), []
    for k, a in enumerate(alpha):
        g = f + v
        u = problem.solve(g, a, state, 1000, 1e-4).copy()
        following = alpha[k + 1] if k + 1 < len(alpha) else a
        v = (g - u) * (following / a) if rescaled else v + f - u
        solutions.append(u)
    return np.array(solutions)


def sphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(s.vertices), np.asarray(s.faces)


def reference() -> list[dict]:
    """Each reference choice on the case that shows it."""
    rows = []
    alpha = ntv.alphas(ss.resolve_params("ntv"))
    # the update under a shrinking alpha: a sphere's second solution, and a noisy sphere's finest bands
    problem, f, _ = operators(*sphere(3), True)
    for rescaled in (True, False):
        u = chain(problem, f, alpha[:2], rescaled)
        rows.append({
            "choice": "update " + ("(g - u) alpha_k+1 / alpha_k" if rescaled else "v += f - u"),
            "case": "unit sphere: |u_2| (1 is the sphere's normals)",
            "value": float(np.linalg.norm(u[1], axis=1).mean()),
        })  # fmt: skip
    V, F = noisy_icosphere()
    geom = Geometry.from_mesh(V, F)
    problem, f, _ = operators(V, F, True)
    order = ntv.face_order(geom.F, geom.n)
    for rescaled in (True, False):
        u = chain(problem, f, alpha, rescaled)
        # the 4 finest components set to 0: the filtered normals are u_{K-4}'s, reconstructed
        normals = np.empty_like(f)
        normals[order] = u[-5]
        shape = ntv.NormalReconstruction(geom.V, geom.F, 1e-3)(normals)
        rows.append({
            "choice": "update " + ("(g - u) alpha_k+1 / alpha_k" if rescaled else "v += f - u"),
            "case": f"1 %-noisy sphere ({normal_error(V, F):.1f} deg): the 4 finest components and the remainder set to 0, deg",
            "value": normal_error(shape, F),
        })  # fmt: skip
    # TV weights sqrt(l_e): the first solution of a unit sphere at two resolutions (alpha 0.01:
    # at the default 0.05 the sqrt(l_e) TV takes the whole sphere to 0 at both)
    for weight in ("l_e", "sqrt(l_e)"):
        for subdivisions in (3, 5):
            problem, f, _ = operators(*sphere(subdivisions), True)
            if weight != "l_e":
                problem.graph.lengths = np.sqrt(problem.graph.lengths)
            u = problem.solve(f, 0.01, problem.start(), 3000, 1e-5)
            rows.append({
                "choice": f"TV weight {weight}",
                "case": f"unit sphere, {len(f):,} faces, alpha 0.01: |u_1| (1 - 2 alpha / r = {1 - 0.02 * np.sqrt(4 * np.pi):.3f})",
                "value": float(np.linalg.norm(u, axis=1).mean()),
            })  # fmt: skip
    # a data term without areas: a sphere whose one half has faces a quarter the size
    s = trimesh.creation.icosphere(subdivisions=3)
    half = np.flatnonzero(s.triangles_center[:, 2] > 0)
    s = s.subdivide(face_index=half)
    s.vertices /= np.linalg.norm(s.vertices, axis=1)[:, None]
    for areas in ("a_f", "1"):
        problem, f, _ = operators(np.asarray(s.vertices), np.asarray(s.faces), True)
        if areas == "1":
            problem.areas = np.full_like(problem.areas, problem.areas.mean())
            degree = np.diff(problem.graph.edge_ptr)
            gr = problem.graph
            problem.curvature = (degree[gr.first] + degree[gr.second]) / problem.areas[0]
        u = np.linalg.norm(problem.solve(f, alpha[0], problem.start(), 3000, 1e-5), axis=1)
        order = ntv.face_order(np.asarray(s.faces), len(s.vertices))
        fine = s.triangles_center[order, 2] > 0
        rows.append({
            "choice": f"data term weights {areas}",
            "case": "unit sphere, one half's faces a quarter the size: |u_1| on the fine half, on the coarse half",
            "value": f"{u[fine].mean():.3f}, {u[~fine].mean():.3f}",
        })  # fmt: skip
    return rows


def print_speed(rows: list[dict]) -> None:
    print(
        "| mesh | faces | compiled ms/it | scipy ms/it | ratio | max diff | decomposition compiled s | scipy s | ratio | Poisson factor s | re-filter solve ms |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        plain = r["whole_plain_s"]
        whole = f"{plain:.2f} | {plain / r['whole_compiled_s']:.1f}x" if plain else "- | -"
        print(
            f"| {r['mesh']} | {r['faces']:,} | {r['compiled_ms']:.3f} | {r['plain_ms']:.3f} | "
            f"{r['plain_ms'] / r['compiled_ms']:.1f}x | {r['max_difference']:.1e} | "
            f"{r['whole_compiled_s']:.2f} | {whole} | {r['poisson_factor_s']:.2f} | {r['poisson_solve_ms']:.1f} |"
        )


def headline(rows: list[dict]) -> str:
    """The compiled loop against scipy's products, an iteration and a whole decomposition."""
    keep = {"mesh", "faces", "compiled ms/it", "scipy ms/it", "ratio", "decomposition compiled s", "scipy s"}
    return report.columns(report.printed(print_speed, rows), keep)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--parts", nargs="+", default=["speed", "first-call", "convergence", "reference"])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "ntv.json")
    report.add_write_flag(parser)
    args = parser.parse_args()
    print(machine_line())
    results: dict = {"machine": machine_line()}

    def meshes(names):
        for name in names:
            try:
                yield find(args.meshes, name)
            except FileNotFoundError:
                print(f"skipped {name}: not found", file=sys.stderr)

    with report.recorded() as tables:
        if "speed" in args.parts:
            results["speed"] = [speed(path) for path in meshes(SPEED_MESHES)]
            print_speed(results["speed"])
        if "first-call" in args.parts:
            from bench.cold_start import first_and_steady

            bob = ss.load_mesh(find(args.meshes, "bob.off"))
            saved = args.out.parent / "ntv-bob.npz"
            saved.parent.mkdir(parents=True, exist_ok=True)
            np.savez(saved, V=bob.vertices, F=bob.faces)
            first, steady = first_and_steady(saved, "ntv", {}, 3)
            results["first_call"] = {"mesh": "bob.off", "first_s": first, "steady_s": steady}
            print(
                f"\nbob.off at the defaults: first call of a fresh process {first:.2f} s, steady {steady:.2f} s, {first / steady:.2f}x"
            )
        if "convergence" in args.parts:
            rows = results["convergence"] = [convergence(path) for path in meshes(CONVERGENCE_MESHES)]
            print("\n| mesh | run | s | problems at the cap | component diff | spectrum diff | share diff |")
            print("|---|---|---|---|---|---|---|")
            for r in rows:
                for name in ("defaults", "4x"):
                    x = r[name]
                    print(
                        f"| {r['mesh']} | {name} vs ref | {x['seconds']:.1f} | {x['at_cap']} of 16 | "
                        f"{x['component_difference']:.2%} | {x['spectrum_difference']:.2%} | {x['share_difference']:.4f} |"
                    )
                x = r["defaults_vs_4x"]
                print(
                    f"| {r['mesh']} | defaults vs 4x | | | {x['component_difference']:.2%} | | {x['share_difference']:.4f} |"
                )
                print(f"|  | ref: {r['ref']['solver']} |")
        if "reference" in args.parts:
            rows = results["reference"] = reference()
            print("\n| choice | case | measured |\n|---|---|---|")
            for r in rows:
                value = r["value"] if isinstance(r["value"], str) else f"{r['value']:.3f}"
                print(f"| {r['choice']} | {r['case']} | {value} |")
    if args.write:
        report.write_section(
            "ntv", tables.getvalue(), headline(results["speed"]) if "speed" in results else None
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2, default=str))


if __name__ == "__main__":
    main()
