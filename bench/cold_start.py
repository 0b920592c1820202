"""A fresh process's fixed costs: the import, the command line on a small mesh, and which kernels
a first decomposition should take.

    .venv/bin/python -m bench.cold_start [--meshes ../shared/meshes] [--runs 3]

Every figure is the median wall time of ``--runs`` fresh processes (after one run that fills the
caches: numba's, the page cache):

* ``import shapespectra``;
* ``shapespectra decompose cow.obj -m m3`` (the whole command, read to written);
* the first decomposition of a fresh process (m1, 20 steps; the import not counted, numba's
  import and cache load counted where it is used), on meshes from the cow's 5,804 faces to
  nefertiti decimated to 100,000, with ``SHAPESPECTRA_KERNELS=numpy`` against ``compiled``:
  where the two cross is what :data:`shapespectra.face_kernels.COMPILED_FROM_FACES` is set by;
* every method's first call on nefertiti at 18k vertices in a fresh process, against its steady
  time in a process that goes on (after ``warm_up``, the median of three more calls).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench import MESH_DIR, ROOT
from bench.machine import machine_line
from bench.scaling import build_mesh

METHOD_PARAMS = {"naive": {"steps": 20}, "m1": {"steps": 20}, "m2": {"steps": 20}, "m3": {}, "lb": {"k": 200}}
"""Each method's request in the first-call table: m1 and m3 as the speed targets ask them."""

FIRST_AND_STEADY = """
import json, sys, time, numpy as np
import shapespectra as ss
data = np.load(sys.argv[1])
mesh = ss.clean_mesh(data["V"], data["F"], max_vertices=10**8)
params = json.loads(sys.argv[3])
started = time.perf_counter()
ss.decompose(mesh, method=sys.argv[2], **params)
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
started = time.perf_counter()
ss.decompose(mesh, method="m1", steps=20)
print(time.perf_counter() - started)
"""


def wall(argv: list[str], env: dict | None = None) -> float:
    started = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=env, cwd=ROOT)
    return time.perf_counter() - started


def median_of(runs: int, fn) -> float:
    fn()  # fills the caches
    return statistics.median(fn() for _ in range(runs))


def first_call(path: Path, kernels: str, runs: int) -> float:
    env = {**os.environ, "SHAPESPECTRA_KERNELS": kernels}

    def once() -> float:
        out = subprocess.run(
            [sys.executable, "-c", FIRST_CALL, str(path)],
            check=True,
            capture_output=True,
            env=env,
            cwd=ROOT,
            text=True,
        )
        return float(out.stdout.strip().splitlines()[-1])

    return median_of(runs, once)


def import_seconds(runs: int) -> float:
    """``import shapespectra`` in a fresh process, the median of ``runs``."""
    return median_of(runs, lambda: wall([sys.executable, "-c", "import shapespectra"]))


def command_line_seconds(runs: int) -> float:
    """``shapespectra decompose cow.obj -m m3``, read to written, the median of ``runs``."""
    cli = str(Path(sys.executable).with_name("shapespectra"))
    with tempfile.TemporaryDirectory() as folder:
        cow = str(ROOT / "shapespectra" / "data" / "cow.obj")
        command = [cli, "decompose", cow, "-m", "m3", "-o", f"{folder}/cow.npz"]
        return median_of(runs, lambda: wall(command))


def first_and_steady(path: Path, method: str, params: dict, runs: int) -> tuple[float, float]:
    """A fresh process's first decomposition of the mesh at ``path`` and the steady time of a
    process that goes on (after ``warm_up``), each the median of ``runs`` processes."""
    measured = []
    for _ in range(runs):
        out = subprocess.run(
            [sys.executable, "-c", FIRST_AND_STEADY, str(path), method, json.dumps(params)],
            check=True,
            capture_output=True,
            cwd=ROOT,
            text=True,
        )
        measured.append([float(v) for v in out.stdout.split()[-2:]])
    first, steady = (statistics.median(r[i] for r in measured) for i in (0, 1))
    return first, steady


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument(
        "--sizes", nargs="+", default=["5k", "10k", "20k", "50k"], help="vertex counts of nefertiti"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    imported = import_seconds(args.runs)
    decomposed = command_line_seconds(args.runs)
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
    nefertiti = build_mesh(args.meshes, "18k", args.out)
    for method, params in METHOD_PARAMS.items():
        first, steady = first_and_steady(nefertiti, method, params, args.runs)
        steady_rows.append((method, params, first, steady))
        print(f"  {method}: first {first:.3f} s, steady {steady:.3f} s", flush=True)
    print(
        f"\nmachine: {machine_line()}; medians of {args.runs} fresh processes after one that fills the caches\n"
    )
    print("| measure | seconds |")
    print("|---|---:|")
    print(f"| `import shapespectra` | {imported:.2f} |")
    print(f"| `shapespectra decompose cow.obj -m m3` | {decomposed:.2f} |")
    print(
        "\n| first m1 decomposition (20 steps) of a fresh process | faces | NumPy kernels s | compiled kernels s |"
    )
    print("|---|---:|---:|---:|")
    for label, faces, numpy_s, compiled_s in rows:
        print(f"| {label} | {faces:,} | {numpy_s:.3f} | {compiled_s:.3f} |")
    print(
        "\n| nefertiti 18k, first call of a fresh process against steady (a warmed process) | first s | steady s | ratio |"
    )
    print("|---|---:|---:|---:|")
    for method, params, first, steady in steady_rows:
        print(f"| {method} {json.dumps(params)} | {first:.3f} | {steady:.3f} | {first / steady:.2f} |")


if __name__ == "__main__":
    main()
