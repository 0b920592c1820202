"""What the guards cost: each flow decomposed with and without them, in this process.

    .venv/bin/python -m bench.guards [--meshes ../shared/meshes] [--only nefertiti.obj michael5.obj] [--repeats 5]

The guards (:mod:`shapespectra.guards`) are the bound every step's solution is checked against
and the check of the finished decomposition (all-pass and largest band). Without them here means
:meth:`~shapespectra.guards.PartBounds.violation` answering ``None`` and the final check
returning at once; runs of both alternate, medians of ``--repeats`` each (on a noisy machine
their ratio moves by a few per cent either way). The last two columns time the guards themselves
inside one more guarded run: the share of its time they took.
"""

from __future__ import annotations

import argparse
import statistics
import time
from contextlib import contextmanager
from pathlib import Path

import shapespectra as ss
from bench import MESH_DIR, report
from bench.machine import machine_line
from shapespectra import decomposition, guards

FLOWS = ("naive", "m1", "m2", "m3")


@contextmanager
def timing_the_guards(spent: list[float]):
    """The guards timed while the block runs: their seconds added to ``spent[0]``."""
    violation, check = guards.PartBounds.violation, decomposition.check_decomposition

    def timed(fn):
        def run(*args, **kwargs):
            started = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - started

        return run

    guards.PartBounds.violation, decomposition.check_decomposition = timed(violation), timed(check)
    try:
        yield
    finally:
        guards.PartBounds.violation, decomposition.check_decomposition = violation, check


@contextmanager
def unguarded():
    """The guards turned off while the block runs."""
    violation, check = guards.PartBounds.violation, decomposition.check_decomposition
    guards.PartBounds.violation = lambda self, *args, **kwargs: None
    decomposition.check_decomposition = lambda dec, vertices, start=None: guards.DecompositionCheck(0.0, 0.0)
    try:
        yield
    finally:
        guards.PartBounds.violation, decomposition.check_decomposition = violation, check


def seconds(mesh: ss.Mesh, method: str) -> float:
    started = time.perf_counter()
    ss.decompose(mesh, method=method)
    return time.perf_counter() - started


HEADING = (
    "| mesh | vertices | method | with the guards s | without s | ratio | the guards' own time | share |\n"
    "|---|---:|---|---:|---:|---:|---:|---:|"
)


def headline(rows: list[dict]) -> str:
    """Per method, the mesh where the guards took the largest share of the run."""
    worst = report.worst_per_method(rows, lambda r: r["share"])
    table = "\n".join([HEADING, *(r["line"] for r in worst)])
    keep = {"mesh", "method", "with the guards s", "without s", "the guards' own time", "share"}
    return report.columns(table, keep)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--only", nargs="+", default=["nefertiti.obj", "michael5.obj"], metavar="MESH")
    parser.add_argument("--repeats", type=int, default=5)
    report.add_write_flag(parser)
    args = parser.parse_args()
    print(f"machine: {machine_line()}; medians of {args.repeats} alternating runs\n")
    rows = []
    with report.recorded() as tables:
        print(HEADING)
        for name in args.only:
            mesh = ss.load_mesh(args.meshes / name)
            for method in FLOWS:
                seconds(mesh, method)  # (the first call loads what the others share)
                on, off = [], []
                for _ in range(args.repeats):
                    on.append(seconds(mesh, method))
                    with unguarded():
                        off.append(seconds(mesh, method))
                spent = [0.0]
                with timing_the_guards(spent):
                    total = seconds(mesh, method)
                a, b = statistics.median(on), statistics.median(off)
                line = (
                    f"| {name} | {len(mesh.vertices):,} | {method} | {a:.3f} | {b:.3f} | {a / b:.3f} "
                    f"| {1e3 * spent[0]:.1f} ms | {100 * spent[0] / total:.1f} % |"
                )
                rows.append({"method": method, "share": spent[0] / total, "line": line})
                print(line, flush=True)
    if args.write:
        report.write_section("guards", tables.getvalue(), headline(rows))


if __name__ == "__main__":
    main()
