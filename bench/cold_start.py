"""A fresh process's fixed costs: the import, the command line on a small mesh, and which kernels
a first decomposition should take.

    .venv/bin/python -m bench.cold_start [--meshes ../shared/meshes] [--runs 3]
    .venv/bin/python -m bench.cold_start --against REF   # the same, side by side with commit REF

Every figure is the median wall time of ``--runs`` fresh processes (after one run that fills the
caches: numba's, the page cache), each with the checkout's code on its path and no bytecode
written (as on machines with ``PYTHONDONTWRITEBYTECODE``; ``dev.sh`` writes the checkout's):

* ``import shapespectra``, and ``from shapespectra import decompose, load_mesh`` (the package
  imports its modules when a name is first used);
* ``shapespectra decompose cow.obj -m m3`` (the whole command, read to written);
* numba's import and its cache's compiled kernels, what a process that goes over to them pays;
* the first decomposition of a fresh process (m1, 20 steps; the import not counted, numba's
  import and cache load counted where it is used), on meshes from the cow's 5,804 faces to
  nefertiti at 100,000 vertices, with ``SHAPESPECTRA_KERNELS=numpy`` against ``compiled``:
  where the two cross is what :data:`shapespectra.face_kernels.COMPILED_FROM_FACES` is set by;
* every method's first call on nefertiti at 18k and 50k vertices (``--first-sizes``) in a fresh
  process, against its steady time in a process that goes on (after ``warm_up``, the median of
  three more calls).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench import MESH_DIR, ROOT, report
from bench.machine import machine_line
from bench.scaling import build_mesh
from shapespectra.face_kernels import NUMBA_LOAD_SECONDS

METHOD_PARAMS = {"naive": {"steps": 20}, "m1": {"steps": 20}, "m2": {"steps": 20}, "m3": {}, "lb": {"k": 200}}
"""Each method's request in the first-call table: m1 and m3 as the speed targets ask them."""

FIRST_AND_STEADY = """
import json, sys, time, numpy as np
import shapespectra as ss
data = np.load(sys.argv[1])
mesh = ss.clean_mesh(data["V"], data["F"], max_vertices=10**8)
params = json.loads(sys.argv[3])
decompose = ss.decompose  # the import of the function, as `from shapespectra import decompose`
started = time.perf_counter()
decompose(mesh, method=sys.argv[2], **params)
first = time.perf_counter() - started
ss.warm_up()  # a process that goes on: numba and the compiled kernels loaded
times = []
for _ in range(3):
    started = time.perf_counter()
    ss.decompose(mesh, method=sys.argv[2], **params)
    times.append(time.perf_counter() - started)
print(first, sorted(times)[1])
"""

FIRST_CALL = """
import sys, time, numpy as np
import shapespectra as ss
data = np.load(sys.argv[1])
mesh = ss.clean_mesh(data["V"], data["F"], max_vertices=10**8)
decompose = ss.decompose  # the import of the function, as `from shapespectra import decompose`
started = time.perf_counter()
decompose(mesh, method="m1", steps=20)
print(time.perf_counter() - started)
"""


def tree_env(tree: Path, **more: str) -> dict:
    """This environment with ``tree``'s code first on the path (ahead of the editable install) and
    no bytecode written, so that a tree without it stays without it."""
    return {**os.environ, "PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": "1", **more}


def wall(argv: list[str], tree: Path = ROOT) -> float:
    started = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=tree_env(tree), cwd=tree)
    return time.perf_counter() - started


def median_of(runs: int, fn) -> float:
    fn()  # fills the caches
    return statistics.median(fn() for _ in range(runs))


def printed(script: str, args: list[str], tree: Path = ROOT, **env: str) -> list[float]:
    """The numbers ``script`` prints on its last line, run in a fresh process of ``tree``."""
    out = subprocess.run(
        [sys.executable, "-c", script, *args],
        check=True,
        capture_output=True,
        env=tree_env(tree, **env),
        cwd=tree,
        text=True,
    )
    return [float(v) for v in out.stdout.strip().splitlines()[-1].split()]


NUMBA_LOAD = """
import time
import shapespectra.face_kernels as fk
started = time.perf_counter()
fk.warm_up()
print(time.perf_counter() - started)
"""


def numba_load_seconds(runs: int) -> float:
    """What a process pays to go over to the compiled kernels: numba's import and every kernel
    loaded from its cache (:data:`shapespectra.face_kernels.NUMBA_LOAD_SECONDS`)."""
    return median_of(runs, lambda: printed(NUMBA_LOAD, [])[0])


def first_call(path: Path, kernels: str, runs: int) -> float:
    return median_of(runs, lambda: printed(FIRST_CALL, [str(path)], SHAPESPECTRA_KERNELS=kernels)[0])


IMPORTS = ("import shapespectra", "from shapespectra import decompose, load_mesh")
"""The imports timed: the package, and the package with what a first decomposition needs."""


def import_once(statement: str = IMPORTS[0], tree: Path = ROOT) -> float:
    return wall([sys.executable, "-c", statement], tree)


def import_seconds(runs: int, statement: str = IMPORTS[0]) -> float:
    """``statement`` in a fresh process, the median of ``runs``."""
    return median_of(runs, lambda: import_once(statement))


def command_once(folder: str, tree: Path = ROOT) -> float:
    """``shapespectra decompose cow.obj -m m3`` (as ``python -m shapespectra``), read to written."""
    cow = str(tree / "shapespectra" / "data" / "cow.obj")
    return wall(
        [sys.executable, "-m", "shapespectra", "decompose", cow, "-m", "m3", "-o", f"{folder}/cow.npz"], tree
    )


def command_line_seconds(runs: int) -> float:
    """``shapespectra decompose cow.obj -m m3``, read to written, the median of ``runs``."""
    with tempfile.TemporaryDirectory() as folder:
        return median_of(runs, lambda: command_once(folder))


def first_and_steady_once(path: Path, method: str, params: dict, tree: Path = ROOT) -> list[float]:
    """One fresh process of ``tree``: its first decomposition and its steady time after it."""
    return printed(FIRST_AND_STEADY, [str(path), method, json.dumps(params)], tree)


def first_and_steady(path: Path, method: str, params: dict, runs: int) -> tuple[float, float]:
    """A fresh process's first decomposition of the mesh at ``path`` and the steady time of a
    process that goes on (after ``warm_up``), each the median of ``runs`` processes."""
    measured = [first_and_steady_once(path, method, params) for _ in range(runs)]
    first, steady = (statistics.median(r[i] for r in measured) for i in (0, 1))
    return first, steady


@contextlib.contextmanager
def worktree(ref: str, compiled: bool):
    """A checkout of commit ``ref`` in a temporary folder, its bytecode written when ``compiled``
    (as ``dev.sh`` does for the checkout); removed afterwards."""
    folder = Path(tempfile.mkdtemp(prefix="cold-start-"))
    tree = folder / "tree"
    subprocess.run(
        ["git", "worktree", "add", "--detach", str(tree), ref], cwd=ROOT, check=True, capture_output=True
    )
    try:
        if compiled:
            subprocess.run(
                [sys.executable, "-m", "compileall", "-q", "shapespectra"],
                cwd=tree,
                check=True,
                capture_output=True,
            )
        yield tree
    finally:
        subprocess.run(
            ["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, check=False, capture_output=True
        )
        shutil.rmtree(folder, ignore_errors=True)


def side_by_side(ref: str, nefertiti: Path, runs: int) -> None:
    """Each measure of a cold start, run in turns by fresh processes of ``ref`` as committed (no
    bytecode: where PYTHONDONTWRITEBYTECODE is set, every module compiles in every process),
    ``ref`` with its bytecode written, and this checkout (bytecode written); medians of ``runs``
    turns after one that fills the caches."""
    subprocess.run(
        [sys.executable, "-m", "compileall", "-q", "shapespectra"], cwd=ROOT, check=True, capture_output=True
    )
    with (
        worktree(ref, compiled=False) as source,
        worktree(ref, compiled=True) as compiled,
        tempfile.TemporaryDirectory() as out,
    ):
        trees = {f"{ref}, no bytecode": source, f"{ref}, bytecode": compiled, "this checkout": ROOT}
        measures = {
            f"`{statement}`": (lambda tree, s=statement: [import_once(s, tree)]) for statement in IMPORTS
        }
        measures["`shapespectra decompose cow.obj -m m3`"] = lambda tree: [command_once(out, tree)]
        for method, params in METHOD_PARAMS.items():
            if method != "lb":  # (4 s a call: its ratio was 1.08 and no change here touches it)
                measures[f"{method} first call, 18k v (first s, steady s)"] = (
                    lambda tree, m=method, p=params: first_and_steady_once(nefertiti, m, p, tree)
                )
        print("| measure | " + " | ".join(trees) + " |")
        print("|---|" + "---:|" * len(trees))
        for label, measure in measures.items():
            seen = {name: [] for name in trees}
            for turn in range(runs + 1):
                for name, tree in trees.items():
                    value = measure(tree)
                    if turn:  # the first turn fills the caches
                        seen[name].append(value)
            cells = []
            for name in trees:
                medians = [statistics.median(v[i] for v in seen[name]) for i in range(len(seen[name][0]))]
                cells.append(
                    f"{medians[0]:.2f}"
                    if len(medians) == 1
                    else f"{medians[0]:.3f} / {medians[1]:.3f} = {medians[0] / medians[1]:.2f}x"
                )
            print(f"| {label} | " + " | ".join(cells) + " |", flush=True)


def print_first_calls(rows: list[tuple[str, str, dict, float, float]]) -> None:
    """Each method's first call against its steady time, the peer: the headline of this bench."""
    print(
        "| nefertiti | method, first call of a fresh process against steady (a warmed process) "
        "| first s | steady s | ratio |"
    )
    print("|---|---|---:|---:|---:|")
    for size, method, params, first, steady in rows:
        print(
            f"| {size} | {method} {json.dumps(params)} | {first:.3f} | {steady:.3f} | {first / steady:.2f} |"
        )


def print_first_call_ratios(rows: list[tuple[str, str, dict, float, float]]) -> None:
    """The headline: each method's first call over its steady time, a column per mesh size."""
    sizes = list(dict.fromkeys(size for size, *_ in rows))
    print(
        "| method, first call of a fresh process over steady | "
        + " | ".join(f"nefertiti {s}" for s in sizes)
        + " |"
    )
    print("|---|" + "---:|" * len(sizes))
    ratios = {(size, method): first / steady for size, method, _, first, steady in rows}
    for method in dict.fromkeys(method for _, method, *_ in rows):
        print(f"| {method} | " + " | ".join(f"{ratios[size, method]:.2f}x" for size in sizes) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument(
        "--sizes", nargs="+", default=["5k", "10k", "20k", "50k", "100k"], help="vertex counts of nefertiti"
    )
    parser.add_argument(
        "--first-sizes", nargs="+", default=["18k", "50k"], help="nefertiti's sizes for the first-call table"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument(
        "--against",
        metavar="REF",
        help="only the side-by-side table: a commit's cold start against this checkout's",
    )
    report.add_write_flag(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.against:
        nefertiti = build_mesh(args.meshes, "18k", args.out)
        print(f"\nmachine: {machine_line()}; medians of {args.runs} turns of fresh processes\n")
        with report.recorded() as tables:
            side_by_side(args.against, nefertiti, args.runs)
        if args.write:
            report.write_section("cold_start.against", tables.getvalue(), readme=None)
        return
    imported = import_seconds(args.runs)
    with_decompose = import_seconds(args.runs, IMPORTS[1])
    decomposed = command_line_seconds(args.runs)
    numba_load = numba_load_seconds(args.runs)
    rows = []
    import shapespectra as ss

    cow = ss.load_mesh(ROOT / "shapespectra" / "data" / "cow.obj")
    cow_path = args.out / "cold-cow.npz"
    np.savez(cow_path, V=cow.vertices, F=cow.faces)
    for label, path in [("cow", cow_path)] + [
        (f"nefertiti {s}", build_mesh(args.meshes, s, args.out)) for s in args.sizes
    ]:
        faces = len(np.load(path)["F"])
        numpy_s = first_call(path, "numpy", args.runs)
        compiled_s = first_call(path, "compiled", args.runs)
        rows.append((label, faces, numpy_s, compiled_s))
        print(f"  {label}: {faces:,} faces", flush=True)
    steady_rows = []
    for size in args.first_sizes:
        nefertiti = build_mesh(args.meshes, size, args.out)
        for method, params in METHOD_PARAMS.items():
            first, steady = first_and_steady(nefertiti, method, params, args.runs)
            steady_rows.append((size, method, params, first, steady))
            print(f"  {method} on {size}: first {first:.3f} s, steady {steady:.3f} s", flush=True)
    print(
        f"\nmachine: {machine_line()}; medians of {args.runs} fresh processes after one that fills the caches\n"
    )
    with report.recorded() as tables:
        print("| measure | seconds |")
        print("|---|---:|")
        print(f"| `import shapespectra` | {imported:.2f} |")
        print(f"| `from shapespectra import decompose, load_mesh` | {with_decompose:.2f} |")
        print(f"| `shapespectra decompose cow.obj -m m3` | {decomposed:.2f} |")
        print(
            f"| numba's import and the compiled kernels from its cache (`face_kernels.warm_up`; "
            f"NUMBA_LOAD_SECONDS = {NUMBA_LOAD_SECONDS}) | {numba_load:.2f} |"
        )
        print(
            "\n| first m1 decomposition (20 steps) of a fresh process | faces | NumPy kernels s | compiled kernels s |"
        )
        print("|---|---:|---:|---:|")
        for label, faces, numpy_s, compiled_s in rows:
            print(f"| {label} | {faces:,} | {numpy_s:.3f} | {compiled_s:.3f} |")
        print()
        print_first_calls(steady_rows)
    if args.write:
        report.write_section(
            "cold_start", tables.getvalue(), report.printed(print_first_call_ratios, steady_rows)
        )


if __name__ == "__main__":
    main()
