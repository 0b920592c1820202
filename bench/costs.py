"""What a decomposition costs against what the registry estimates, on the meshes that strain an
estimate: a sphere (two faces a vertex), a face-heavy soup (eight, the upload bound), a ribbon
(one) and many parts (:func:`shapespectra.testing.cost_extremes`).

    .venv/bin/python -m bench.costs [--scale 1] [--methods m1 ntv ...]

Each run is forked from this process, as a worker forks its work horse
(:func:`shapespectra.testing.measured_cost`): its seconds and the memory it added. The table
gives them beside :meth:`~shapespectra.methods.Method.estimated_seconds` (without its fixed
second) and :meth:`~shapespectra.methods.Method.working_bytes` plus the band sums, and their
ratios; below it, per method, the per-vertex and per-face costs a least-squares fit of these
runs gives (what ``seconds_per_vertex_step`` and friends were set from, rounded up).
"""

from __future__ import annotations

import argparse

import numpy as np

import shapespectra as ss
from bench import report
from bench.machine import machine_line
from shapespectra.memory import OVERHEAD_BYTES, peak_bytes
from shapespectra.testing import cost_extremes, measured_cost


def estimate(method: str, params: dict, vertices: int, faces: int) -> tuple[float, int]:
    """The registry's seconds (past the fixed second) and working bytes (past the overhead)."""
    chosen = ss.METHODS.lookup(method)
    resolved = chosen.resolve(params)
    seconds = chosen.estimated_seconds(resolved, vertices, faces) - 1.0
    return seconds, peak_bytes(method, vertices, faces, resolved) - OVERHEAD_BYTES


def fit(rows: list[dict]) -> tuple[float, float, float, float]:
    """Least-squares per-vertex and per-face seconds a step, and bytes (non-negative)."""
    from scipy.optimize import nnls

    A = np.array([[r["vertices"], r["faces"]] for r in rows], dtype=float)
    steps = np.array([r["steps"] for r in rows], dtype=float)
    seconds = nnls(A * steps[:, None], np.array([r["seconds"] for r in rows]))[0]
    memory = nnls(A, np.array([r["bytes"] - r["sums"] for r in rows], dtype=float))[0]
    return (*seconds, *memory)


HEADING = (
    "| mesh | method | vertices | faces | s | estimated s | ratio | MB | estimated MB | ratio |\n"
    "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"
)


def headline(runs: list[dict]) -> str:
    """Per method, the run furthest over the registry's estimate, in time or memory (``ratio``,
    the larger of the two; ``-inf`` for a run that failed)."""
    worst = report.worst_per_method(runs, lambda r: r["ratio"])
    table = "\n".join([HEADING, *(r["line"] for r in worst)])
    return report.columns(table, {"mesh", "method", "s", "ratio", "MB"})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=1.0, help="mesh size, 1: about 40,000 faces each")
    parser.add_argument("--methods", nargs="+", default=list(ss.METHODS))
    report.add_write_flag(parser)
    args = parser.parse_args()
    ss.warm_up()
    print(machine_line())
    with report.recorded() as tables:
        print(f"\n{HEADING}")
        rows, runs = [], []
        for name, (V, F) in cost_extremes(args.scale).items():
            for method in args.methods:
                chosen = ss.METHODS.lookup(method)
                params = chosen.cost_params
                resolved = chosen.resolve(params)
                est_seconds, est_bytes = estimate(method, params, len(V), len(F))
                seconds, added, error = measured_cost(V, F, method, params)
                sums = (
                    peak_bytes(method, len(V), len(F), resolved)
                    - OVERHEAD_BYTES
                    - chosen.working_bytes(resolved, len(V), len(F))
                )
                if error is None:
                    rows.append(dict(method=method, vertices=len(V), faces=len(F), steps=chosen.cost_steps(resolved),
                                     seconds=seconds, bytes=added, sums=sums))  # fmt: skip
                    measured = (
                        f"{seconds:.2f} | {est_seconds:.2f} | {seconds / est_seconds:.2f} | {added / 2**20:.0f} "
                        f"| {est_bytes / 2**20:.0f} | {added / est_bytes:.2f}"
                    )
                    ratio = max(seconds / est_seconds, added / est_bytes)
                else:
                    measured, ratio = f"{error} | | | | |", -np.inf
                line = f"| {name} | {method} | {len(V):,} | {len(F):,} | {measured} |"
                runs.append({"method": method, "ratio": ratio, "line": line})
                print(line, flush=True)
        print("\n| method, fitted | s/vertex/step | s/face/step | B/vertex | B/face |")
        print("|---|---:|---:|---:|---:|")
        for method in args.methods:
            own = [r for r in rows if r["method"] == method]
            if own:
                sv, sf, bv, bf = fit(own)
                print(f"| {method} | {sv:.2e} | {sf:.2e} | {bv:.0f} | {bf:.0f} |")
    if args.write:
        report.write_section("costs", tables.getvalue(), headline(runs))


if __name__ == "__main__":
    main()
