"""A flow step against its floor: each part of a step of m1 and m3, timed on its own, beside one
numeric factorisation and one three-column solve of the same system with the library's solver.

    .venv/bin/python -m bench.floor [--meshes ../shared/meshes] [--repeats 7] [--sizes 1m] [--write]

Cases: m1 with 20 steps and m3 with its defaults, on nefertiti (50k vertices) and on nefertiti
decimated by libigl to 18k vertices; with ``--sizes``, m1 with 32 steps on nefertiti made that
size as ``bench.scaling`` makes it (1m: 1,000,002 vertices). Each in this process, warmed up as
a worker is (``shapespectra.warm_up``: the compiled kernels loaded) and after a whole
decomposition (steady). The parts are timed on the state halfway through the flow, each the median of
``--repeats`` calls with NumPy's BLAS on one thread, as the flow runs it:

* the floor: ``factorisation`` (numeric, the symbolic analysis done) plus ``solve (3 columns)``;
* a step's other parts: the weights ``w(u)``, the mass ``M(u)`` (m2's alone evolves), the
  system's values in the fixed pattern, the right-hand side ``M u``, the step's own solve (m3's
  one column, with the bounds check the flow applies), the component means and the copy of the
  state the flow yields;
* ``flow step``: the median time between two states the flow yields (all of the above), and
  ``decomposition per step``: a whole decomposition (its start and the band bookkeeping too)
  over its steps;
* ``solver alone``: what the decomposition's solver does, and nothing else, in one loop: a new
  solver of the mesh's pattern (its symbolic analysis), then as many numeric factorisations and
  solves of as many columns as the decomposition made (counted as it ran: m3's base flow and
  its smoothing of the normals too), on the state's system; and the decomposition over it.

The share column is each figure over the floor. The targets: a flow step within 1.3x of it on
18k and 50k vertices; on 1M, the whole decomposition within 1.25x of its solver alone (the
headline's last column).
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

import shapespectra as ss
from bench import MESH_DIR, ROOT, report, timed
from bench.machine import machine_line
from bench.scaling import build_mesh, load_built
from bench.solvers import load_cases
from shapespectra.guards import PartBounds
from shapespectra.operators import Geometry
from shapespectra.solver import SPDSolver, single_threaded_openblas

CASES = (("m1", {"steps": 20}), ("m3", {}))
SIZED_CASES = (("m1", {"steps": 32}),)
"""The cases on the meshes ``--sizes`` asks for: m1 as ``bench.scaling`` runs it."""


def meshes(mesh_dir: Path) -> list[tuple[str, ss.Mesh]]:
    """nefertiti's 18k-vertex decimation and nefertiti, as ``bench.solvers`` makes them."""
    return [(name, mesh) for name, mesh, *_ in load_cases(mesh_dir)]


def sized_mesh(mesh_dir: Path, size: str) -> tuple[str, ss.Mesh]:
    """nefertiti made ``size`` (``"1m"``) by ``bench.scaling``, cleaned as at upload."""
    mesh = load_built(build_mesh(mesh_dir, size, ROOT / "bench" / "results"))
    return f"nefertiti made {size} ({len(mesh.vertices):,} v)", mesh


@contextlib.contextmanager
def solver_calls() -> Iterator[list[int]]:
    """The solver's work while the block runs: one entry per new solver (``-1``: its symbolic
    analysis comes with its first factorisation), per numeric factorisation (``0``) and per
    solve (its column count)."""
    calls: list[int] = []
    init, factor, solve = SPDSolver.__init__, SPDSolver.factor, SPDSolver.solve

    def counted_init(self, *args, **kwargs):
        calls.append(-1)
        init(self, *args, **kwargs)

    def counted_factor(self, data):
        calls.append(0)
        return factor(self, data)

    def counted_solve(self, B, accept=None):
        calls.append(B.shape[1])
        return solve(self, B, accept)

    SPDSolver.__init__, SPDSolver.factor, SPDSolver.solve = counted_init, counted_factor, counted_solve
    try:
        yield calls
    finally:
        SPDSolver.__init__, SPDSolver.factor, SPDSolver.solve = init, factor, solve


def solver_alone(geom: Geometry, data: np.ndarray, rhs: np.ndarray, calls: list[int]) -> None:
    """``calls`` (:func:`solver_calls`) on ``geom``'s pattern, each factorisation of ``data``
    ``(nnz,)``, each solve of copies of ``rhs``'s first column ``(n,)``."""
    solvers = []
    try:
        for call in calls:
            if call == -1:
                solvers.append(geom.solver())
            elif call == 0:
                solvers[-1].factor(data)
            else:
                solvers[-1].solve(np.asfortranarray(np.repeat(rhs[:, :1], call, axis=1)))
    finally:
        for solver in solvers:
            solver.close()


def parts(mesh: ss.Mesh, method: str, given: dict, repeats: int, loop_repeats: int) -> dict[str, float]:
    """Milliseconds of each part of a step of ``method`` on ``mesh`` (module docstring)."""
    spec = ss.METHODS[method]
    params = ss.resolve_params(method, **given)
    geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
    decomposition, _ = timed(lambda: ss.decompose(mesh, method=method, **given), 2)
    with solver_calls() as calls:
        ss.decompose(mesh, method=method, **given)
    flow = spec.flow(geom, params)
    k = (len(flow.times) - 1) // 2
    stamps, u = [], None
    for state in flow:  # the time between states: the steps as the flow takes them
        stamps.append(time.perf_counter())
        if state.step == k:  # (only this state is kept: every one kept, on 1M vertices, is 24 MB
            u = state.u  # of new memory a step beside the steps timed)
    steps = np.diff(stamps)
    dt = float(flow.times[k + 1] - flow.times[k])
    asm, solver = geom.assembler, geom.solver()
    bounds = PartBounds(geom.parts, geom.V, flow.u0, geom.parts.total(geom.mass))
    w = spec.weights(geom, u, params)
    mass = spec.mass(geom, u, params)
    data = asm.system_data(mass, dt, w)
    rhs = np.multiply(mass[:, None], u, order="F")
    three = np.asfortranarray(np.repeat(rhs[:, :1], 3, axis=1)) if rhs.shape[1] == 1 else rhs
    solver.factor(data)
    out = solver.solve(rhs)

    def ms(fn) -> float:
        with single_threaded_openblas():  # as the flow runs them
            return 1e3 * timed(fn, repeats)[0]

    found = {
        "factorisation": ms(lambda: solver.factor(data)),
        "solve (3 columns)": ms(lambda: solver.solve(three)),
        "weights w(u)": ms(lambda: spec.weights(geom, u, params)),
        "mass M(u)": ms(lambda: spec.mass(geom, u, params)),
        "system values": ms(lambda: asm.system_data(mass, dt, w)),
        "right-hand side": ms(lambda: np.multiply(mass[:, None], u, order="F")),
        f"the step's solve ({rhs.shape[1]} col.) and bounds": ms(
            lambda: solver.solve(rhs, lambda x: bounds.violation(x, held=None))
        ),
        "component means": ms(lambda: geom.keep_component_means(mass, u, out.copy())),
        "copy of the state": ms(lambda: u.copy()),
        "flow step": 1e3 * statistics.median(steps),
        "decomposition per step": 1e3 * decomposition / params["steps"],
    }
    solver.close()
    with single_threaded_openblas():
        alone = timed(lambda: solver_alone(geom, data, rhs, calls), loop_repeats)[0]
    found["factorisations"], found["analyses"] = calls.count(0), calls.count(-1)
    found["decomposition s"] = decomposition
    found["solver alone s"] = alone
    return found


COUNTS = ("factorisations", "analyses", "decomposition s", "solver alone s")
"""The entries of :func:`parts` that are not a part of a step (not in milliseconds)."""


def table(name: str, method: str, found: dict[str, float]) -> str:
    floor = found["factorisation"] + found["solve (3 columns)"]
    lines = [
        f"**{method} on {name}**: floor {floor:.2f} ms; flow step {found['flow step'] / floor:.2f}x the floor\n",
        "| part | ms | share of the floor |",
        "|---|---:|---:|",
    ]
    lines += [
        f"| {part} | {value:.2f} | {value / floor:.2f} |"
        for part, value in found.items()
        if part not in COUNTS
    ]
    lines.append(
        f"\nWhole decomposition {found['decomposition s']:.3f} s; its solver alone "
        f"({found['factorisations']} factorisations, analyses {found['analyses']}) "
        f"{found['solver alone s']:.3f} s: "
        f"{found['decomposition s'] / found['solver alone s']:.2f}x."
    )
    return "\n".join(lines)


def headline(rows: list[tuple[str, str, dict]]) -> str:
    lines = [
        "| mesh | method | floor ms | flow step ms | ratio | decomposition s | solver alone s | ratio |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, method, found in rows:
        floor = found["factorisation"] + found["solve (3 columns)"]
        whole, alone = found["decomposition s"], found["solver alone s"]
        lines.append(
            f"| {name} | {method} | {floor:.2f} | {found['flow step']:.2f} | {found['flow step'] / floor:.2f} "
            f"| {whole:.3f} | {alone:.3f} | {whole / alone:.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--sizes", nargs="*", default=[], help="larger meshes for m1 with 32 steps: 1m")
    parser.add_argument("--loop-repeats", type=int, default=3, help="runs of the solver-alone loop")
    report.add_write_flag(parser)
    args = parser.parse_args()
    print(f"machine: {machine_line()}; medians of {args.repeats}\n")
    ss.warm_up()
    rows = [
        (name, method, parts(mesh, method, given, args.repeats, args.loop_repeats))
        for name, mesh in meshes(args.meshes)
        for method, given in CASES
    ]
    rows += [
        (name, method, parts(mesh, method, given, args.repeats, args.loop_repeats))
        for name, mesh in (sized_mesh(args.meshes, size) for size in args.sizes)
        for method, given in SIZED_CASES
    ]
    with report.recorded() as printed:
        for name, method, found in rows:
            print(table(name, method, found) + "\n")
    if args.write:
        report.write_section("floor", printed.getvalue(), headline=headline(rows))


if __name__ == "__main__":
    main()
