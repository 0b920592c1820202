"""The flows' per-face kernels (``shapespectra/face_kernels.py``), NumPy against compiled: warm,
and in a fresh process's first calls.

    .venv/bin/python -m bench.kernels [--meshes ../shared/meshes] [--repeats 7] [--runs 3] [--write]

On the cow (5,804 faces), nefertiti decimated to 18k vertices and nefertiti (50k vertices), in
about the flows' units, each path chosen by ``SHAPESPECTRA_KERNELS`` (read at every call):

* ``warm ms``: each kernel's median of ``--repeats`` calls in one process, both paths loaded and
  timed in turns; the per-step kernels (the scatter, the squared norms of 3 and of 1 channel) with
  what a flow keeps across steps (the NumPy path's scatter matrix and hat columns);
* ``first ms``: each kernel's first call in a fresh process that has imported the library and
  read the mesh, in the order a flow calls them, so that the first kernel carries whatever its
  path loads (numba's import and the first loop from its cache); the median of ``--runs``
  processes after one that fills the caches;
* whole decompositions (m1 with 20 steps, m3 with its defaults): warm, in turns in one process
  after ``warm_up``, and a fresh process's first, on either path.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

from bench import MESH_DIR, ROOT, report
from bench.machine import machine_line
from bench.scaling import build_mesh

KERNELS = (
    "areas",
    "mass",
    "hat",
    "pattern",
    "local_stiffness",
    "scatter",
    "norms2 (3 ch.)",
    "norms2 (1 ch.)",
)
"""The kernels in the order a flow first calls them."""

CALLS = """
import json, os, statistics, sys, time
import numpy as np
from shapespectra import face_kernels as fk
from shapespectra.operators import Geometry, StiffnessAssembler

data = np.load(sys.argv[1])
repeats = int(sys.argv[2])
F = np.ascontiguousarray(data["F"], dtype=np.int64)
V = data["V"] - data["V"].mean(axis=0)
V /= np.sqrt(0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum())
n = len(V)  # (about the flows' units, no kernel called: the first calls below are the first)
geom = None
u3 = np.ascontiguousarray(V)
u1 = np.ascontiguousarray(V[:, :1] + 0.5 * V[:, 1:2])
w = 1.0 / np.sqrt(1.0 + np.arange(len(F)) % 7)


def first_calls():
    times = {}
    global geom
    for name, call in (("areas", lambda: fk.face_areas(V, F)), ("mass", lambda: fk.lumped_mass(V, F))):
        started = time.perf_counter()
        kept = call()
        times[name] = 1e3 * (time.perf_counter() - started)
    geom = Geometry(V, F, np.zeros(3), 1.0, fk.face_areas(V, F), kept)
    started = time.perf_counter()
    geom.__dict__["hat"] = fk.hat_gradients(V, F)
    times["hat"] = 1e3 * (time.perf_counter() - started)
    calls = [
        ("pattern", lambda: fk.upper_pattern(F, n)),
        ("local_stiffness", lambda: fk.local_stiffness(geom.hat, geom.areas)),
        (None, lambda: geom.__dict__.setdefault("assembler", StiffnessAssembler(geom.hat, F, geom.areas, n))),
        ("scatter", lambda: geom.assembler.stiffness_data(w)),
        ("norms2 (3 ch.)", lambda: geom.face_gradient_norms2(u3)),
        ("norms2 (1 ch.)", lambda: geom.face_gradient_norms2(u1)),
    ]
    for name, call in calls:
        started = time.perf_counter()
        call()
        if name:  # (None: the assembler, its pattern and local matrices again, warm: not counted)
            times[name] = 1e3 * (time.perf_counter() - started)
    return times


def warm():  # both paths in turns in this one process (SHAPESPECTRA_KERNELS is read at each call)
    samples = {}
    for kernels in ("numpy", "compiled"):
        os.environ["SHAPESPECTRA_KERNELS"] = kernels
        first_calls()  # loads the path; and a geometry of its own kept (the NumPy path's columns)
        samples[kernels] = (geom, {})
    for _ in range(repeats):
        for kernels, (g, seen) in samples.items():
            os.environ["SHAPESPECTRA_KERNELS"] = kernels
            calls = {
                "areas": lambda: fk.face_areas(V, F),
                "mass": lambda: fk.lumped_mass(V, F),
                "hat": lambda: fk.hat_gradients(V, F),
                "pattern": lambda: fk.upper_pattern(F, n),
                "local_stiffness": lambda: fk.local_stiffness(g.hat, g.areas),
                "scatter": lambda: g.assembler.stiffness_data(w),
                "norms2 (3 ch.)": lambda: g.face_gradient_norms2(u3),
                "norms2 (1 ch.)": lambda: g.face_gradient_norms2(u1),
            }
            for name, call in calls.items():
                started = time.perf_counter()
                call()
                seen.setdefault(name, []).append(1e3 * (time.perf_counter() - started))
    return {k: {name: statistics.median(v) for name, v in seen.items()} for k, (_, seen) in samples.items()}


print(json.dumps(warm() if repeats else first_calls()))
"""


FLOWS = (("m1", {"steps": 20}), ("m3", {}))
"""The flows timed whole: m1 and m3 as the speed targets ask them."""

FLOW_CALLS = """
import json, os, sys, time
import numpy as np
import shapespectra as ss

data = np.load(sys.argv[1])
mesh = ss.clean_mesh(data["V"], data["F"], max_vertices=10**8)
flows, repeats = json.loads(sys.argv[2]), int(sys.argv[3])
times = {}
if not repeats:  # a fresh process's first decomposition, its kernels as the environment says
    method, params = flows[0]
    started = time.perf_counter()
    ss.decompose(mesh, method=method, **params)
    times[method] = time.perf_counter() - started
else:  # warm: the two kernels' paths in turns, in this one process
    ss.warm_up()
    for method, params in flows:
        seen = {"numpy": [], "compiled": []}
        for _ in range(repeats):
            for kernels in seen:
                os.environ["SHAPESPECTRA_KERNELS"] = kernels
                started = time.perf_counter()
                ss.decompose(mesh, method=method, **params)
                seen[kernels].append(time.perf_counter() - started)
        times[method] = {k: sorted(v)[len(v) // 2] for k, v in seen.items()}
print(json.dumps(times))
"""


def in_fresh_process(tree: Path, script: str, *args: str, **env: str) -> dict:
    """The JSON a fresh Python process of ``tree`` prints last, running ``script`` with ``args``."""
    import os

    out = subprocess.run(
        [sys.executable, "-c", script, *args],
        check=True,
        capture_output=True,
        text=True,
        cwd=tree,
        env={**os.environ, "PYTHONPATH": str(tree), **env},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def flow_seconds(path: Path, flows, repeats: int, tree: Path = ROOT, **env: str) -> dict:
    """Seconds of whole decompositions in a fresh process (``flow_calls``'s two modes)."""
    return in_fresh_process(tree, FLOW_CALLS, str(path), json.dumps(flows), str(repeats), **env)


def measured(path: Path, repeats: int, tree: Path = ROOT, **env: str) -> dict[str, float]:
    """Milliseconds per kernel in a fresh process of ``tree``: warm (``repeats`` > 0) or first calls."""
    return in_fresh_process(tree, CALLS, str(path), str(repeats), **env)


def medians(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def cases(mesh_dir: Path, out: Path) -> list[tuple[str, Path]]:
    import shapespectra as ss

    cow = ss.load_mesh(ROOT / "shapespectra" / "data" / "cow.obj")
    cow_path = out / "kernels-cow.npz"
    np.savez(cow_path, V=cow.vertices, F=cow.faces)
    return [("cow", cow_path), ("nefertiti 18k", build_mesh(mesh_dir, "18k", out))] + [
        ("nefertiti 50k", build_mesh(mesh_dir, "50k", out))
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--no-flows", action="store_true", help="the kernels alone")
    report.add_write_flag(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    paths = ("numpy", "compiled")
    kernel_rows, flow_rows = [], []
    for label, path in cases(args.meshes, args.out):
        faces = len(np.load(path)["F"])
        warm = measured(path, args.repeats)
        first = {}
        for kernels in paths:
            measured(path, 0, SHAPESPECTRA_KERNELS=kernels)  # fills the caches
            first[kernels] = medians(
                [measured(path, 0, SHAPESPECTRA_KERNELS=kernels) for _ in range(args.runs)]
            )
        kernel_rows.append((f"{label} ({faces:,} f)", warm, first))
        if not args.no_flows:
            steady = flow_seconds(path, list(FLOWS), args.repeats)
            for method, params in FLOWS:
                once = {}
                for kernels in paths:
                    flow_seconds(path, [[method, params]], 0, SHAPESPECTRA_KERNELS=kernels)
                    once[kernels] = statistics.median(
                        flow_seconds(path, [[method, params]], 0, SHAPESPECTRA_KERNELS=kernels)[method]
                        for _ in range(args.runs)
                    )
                flow_rows.append((f"{label} ({faces:,} f)", method, steady[method], once))
        print(f"  {label}: done", flush=True)
    print(
        f"\nmachine: {machine_line()}; warm: medians of {args.repeats} in one process, the two paths "
        f"in turns; first: medians of {args.runs} fresh processes after one that fills the caches\n"
    )
    with report.recorded() as printed:
        print_kernels(kernel_rows)
        if flow_rows:
            print()
            print_flows(flow_rows)
    if args.write:
        # headline: a flow's start and step on each path; the flows and every kernel in the full table
        report.write_section(
            "kernels", printed.getvalue(), headline=report.printed(print_kernels, kernel_rows, True)
        )


def print_kernels(rows: list, totals_only: bool = False) -> None:
    """Each kernel's NumPy and compiled times, warm and first; with ``totals_only``, per mesh the
    sums a flow's start pays (every kernel once) and a step's (the scatter and the norms)."""
    print(
        "| mesh | kernel | NumPy warm ms | compiled warm ms | NumPy / compiled | NumPy first ms | compiled first ms |"
    )
    print("|---|---|---:|---:|---:|---:|---:|")
    for label, warm, first in rows:
        np_w, c_w = warm["numpy"], warm["compiled"]
        groups = (
            [
                ("a step (scatter, norms2 3 ch.)", ("scatter", "norms2 (3 ch.)")),
                ("every kernel once", KERNELS),
            ]
            if totals_only
            else [(k, (k,)) for k in KERNELS] + [("every kernel once", KERNELS)]
        )
        for name, members in groups:
            a, b = sum(np_w[k] for k in members), sum(c_w[k] for k in members)
            fa, fb = sum(first["numpy"][k] for k in members), sum(first["compiled"][k] for k in members)
            print(f"| {label} | {name} | {a:.3f} | {b:.3f} | {a / b:.2f} | {fa:.1f} | {fb:.1f} |")


def print_flows(rows: list) -> None:
    """Whole decompositions: warm (in turns in one warmed-up process) and a fresh process's first."""
    print(
        "| mesh | flow | NumPy warm s | compiled warm s | NumPy / compiled | NumPy first s | compiled first s |"
    )
    print("|---|---|---:|---:|---:|---:|---:|")
    for label, method, steady, once in rows:
        params = dict(FLOWS)[method]
        print(
            f"| {label} | {method} {json.dumps(params)} | {steady['numpy']:.3f} | {steady['compiled']:.3f} "
            f"| {steady['numpy'] / steady['compiled']:.2f} | {once['numpy']:.3f} | {once['compiled']:.3f} |"
        )


if __name__ == "__main__":
    main()
