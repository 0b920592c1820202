"""The speed targets (issues 13 and 23), each beside a peer measured in the same run, and their ratio.

    .venv/bin/python -m bench.targets [--meshes ../shared/meshes] [--repeats 5] [--skip-large]

* cold start (:mod:`bench.cold_start`): ``import shapespectra`` (and, beside it, the import of
  what a decomposition needs) and ``shapespectra decompose cow.obj -m m3``, medians of three fresh processes after one that fills the caches; every
  method's first call on nefertiti at 18k vertices in a fresh process against its steady time in
  a process that goes on;
* flows on nefertiti decimated to 18k vertices: m1 with 20 steps and m3 with its defaults (3 cMCF
  + 10 TV steps, the paper's ``direction="offset"``), each method in processes of its own: steady
  state (median of ``--repeats`` after the first call) and a worker's first job (a fresh process's
  first decomposition after :func:`shapespectra.warm_up`, median of three processes), against the
  spsolve loop of :mod:`bench.solvers` run here on the same mesh (the authors' MATLAB code is not
  part of the project: their times are not rerun, and no ratio here is to them);
* reusing a factorisation: CG preconditioned by the previous step's factor, against the exact
  step, on the same matrices (:mod:`bench.factor_reuse`);
* jobs: POST to ``finished`` against the library's time on the cow (:mod:`bench.jobs`);
* re-filters: nefertiti, 4 gains, with 1 and 2 API processes (:mod:`bench.refilter`);
* response size: each ``?compress=`` against ``none`` (:func:`bench.refilter.encoding_ms`);
* scaling: m1 with 32 steps at 200k and 1M vertices, each in its own process
  (:mod:`bench.scaling`; ``--skip-large`` leaves it out, it takes about 2 minutes).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from bench import MESH_DIR, ROOT, cold_start, factor_reuse, jobs, refilter, report
from bench.machine import machine_line
from bench.scaling import build_mesh, run_case_in_fresh_process
from bench.solvers import baseline, load_cases

FLOWS = {"m1": {"steps": 20}, "m3": {"direction": "offset"}}
LOOP_RATIO = {"m1": 12.0, "m3": 10.0}
"""How many times the spsolve loop's time each flow is to take at most (issue 23: m1 12x)."""
FIRST_OVER_STEADY = 1.5
"""A fresh process's first call, at most this many times the steady time (issue 23)."""


def row(
    target: str, goal: str, measured: str, peer: str = "", ratio: str = "", met: bool | None = None
) -> dict:
    return {
        "target": target,
        "goal": goal,
        "measured": measured,
        "peer": peer,
        "ratio": ratio,
        "met": "" if met is None else ("yes" if met else "no"),
    }


def cold_start_rows(mesh_dir: Path, runs: int = 3) -> list[dict]:
    imported = cold_start.import_seconds(runs)
    statement = cold_start.IMPORTS[1]
    with_decompose = cold_start.import_seconds(runs, statement)
    command = cold_start.command_line_seconds(runs)
    rows = [
        row("`import shapespectra`, fresh process", "< 0.5 s", f"{imported:.2f} s", met=imported < 0.5),
        row(
            f"`{statement}`, fresh process",
            "(the package's names import their modules)",
            f"{with_decompose:.2f} s",
        ),
        row(
            "`shapespectra decompose cow.obj -m m3`, wall time",
            "< 1.0 s",
            f"{command:.2f} s",
            met=command < 1.0,
        ),
    ]
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    nefertiti = build_mesh(mesh_dir, "18k", out)
    for method, params in cold_start.METHOD_PARAMS.items():
        first, steady = cold_start.first_and_steady(nefertiti, method, params, runs)
        rows.append(
            row(
                f"{method} {json.dumps(params)}, 18k v, first call of a fresh process",
                f"<= {FIRST_OVER_STEADY}x steady",
                f"{first:.3f} s",
                f"steady {steady:.3f} s (a process that goes on)",
                f"{first / steady:.2f}x",
                first <= FIRST_OVER_STEADY * steady,
            )
        )
    return rows


def flow_rows(mesh_dir: Path, repeats: int) -> list[dict]:
    mesh = load_cases(mesh_dir)[0][1]
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "nefertiti-18k.npz"
        np.savez(path, V=mesh.vertices, F=mesh.faces)
        for method, params in FLOWS.items():
            # each in processes of its own, so that one method's memory does not slow the other's
            runs = [run_case_in_fresh_process(path, method, params, warm=True, repeats=repeats)]
            runs += [run_case_in_fresh_process(path, method, params, warm=True) for _ in range(2)]
            steady = runs[0]["steady_s"]
            first = sorted(r["seconds"] for r in runs)[1]
            started = time.perf_counter()
            baseline(mesh.vertices, mesh.faces, method, **params)
            loop = time.perf_counter() - started
            label = f"{method} {'20 steps' if method == 'm1' else '3 cMCF + 10 TV steps'}, {len(mesh.vertices):,} v"
            goal = LOOP_RATIO[method]
            for when, seconds in (("steady", steady), ("a worker's first job (after warm_up)", first)):
                rows.append(
                    row(
                        f"{label}, {when}",
                        f">= {goal:g}x the spsolve loop",
                        f"{seconds:.3f} s",
                        f"spsolve loop {loop:.2f} s (same run)",
                        f"{loop / seconds:.1f}x",
                        loop / seconds >= goal,
                    )
                )
    return rows


def factor_reuse_rows(mesh_dir: Path) -> list[dict]:
    return [
        row(
            f"{r['method']} 18k v, CG on the previous step's factor (rtol 1e-10)",
            "faster than the exact step",
            f"{r['cg_ms']:.1f} ms a step, {r['iterations_median']:g} iterations",
            f"exact step {r['exact_ms']:.1f} ms (same matrices)",
            f"{r['cg_over_exact']:.1f}x",
            r["cg_over_exact"] < 1,
        )
        for r in factor_reuse.measure(mesh_dir, 1e-10)
    ]


def job_rows(mesh_dir: Path, repeats: int) -> list[dict]:
    rows = []
    for r in jobs.measure(mesh_dir / "cow.obj", repeats):
        overhead = r["service_s"] - r["library_s"]
        rows.append(
            row(
                f"job overhead, cow {r['method']} (POST to finished, polling 20 ms)",
                "< 150 ms over the library",
                f"{1e3 * overhead:.0f} ms ({r['service_s']:.3f} s)",
                f"library {r['library_s']:.3f} s",
                f"{r['service_s'] / r['library_s']:.2f}x",
                overhead < 0.150,
            )
        )
    return rows


def refilter_rows(mesh_dir: Path, repeats: int) -> list[dict]:
    rows = []
    single = {}
    for processes in (1, 2):
        measured = refilter.measure(
            mesh_dir / "nefertiti.obj", requests=200, repeats=repeats, clients=(1, 4), api_processes=processes
        )
        one, four = measured
        api = f"{processes} API process{'es' if processes > 1 else ''}"
        peer = "" if processes == 1 else "1 API process"
        rows.append(
            row(
                f"re-filter nefertiti, 1 client, server time, {api}",
                "p50 < 5 ms",
                f"{one['server_p50_ms']:.1f} ms",
                peer and f"{single['server']:.1f} ms",
                peer and f"{single['server'] / one['server_p50_ms']:.2f}x",
                one["server_p50_ms"] < 5,
            )
        )
        rows.append(
            row(
                f"re-filter nefertiti, 1 client, over HTTP, {api}",
                "p50 < 8 ms",
                f"{one['p50_ms']:.1f} ms",
                peer and f"{single['http']:.1f} ms",
                peer and f"{single['http'] / one['p50_ms']:.2f}x",
                one["p50_ms"] < 8,
            )
        )
        rows.append(
            row(
                f"re-filter nefertiti, 4 clients, {api}",
                ">= 150 requests/s",
                f"{four['requests_per_s']:.0f} /s",
                peer and f"{single['rate']:.0f} /s",
                peer and f"{four['requests_per_s'] / single['rate']:.2f}x",
                four["requests_per_s"] >= 150,
            )
        )
        if processes == 1:
            single = {"server": one["server_p50_ms"], "http": one["p50_ms"], "rate": four["requests_per_s"]}
    return rows


def compress_rows(mesh_dir: Path) -> list[dict]:
    encodings = refilter.encoding_ms(mesh_dir / "nefertiti.obj")
    plain = encodings["compress=none"]
    rows = []
    for name, e in encodings.items():
        if not name.startswith("compress=") or name == "compress=none":
            continue
        rows.append(
            row(
                f"GLB of nefertiti, {name}",
                "smaller than none",
                f"{e['bytes'] / 1e6:.2f} MB in {e['p50_ms']:.1f} ms",
                f"none: {plain['bytes'] / 1e6:.2f} MB in {plain['p50_ms']:.1f} ms",
                f"{e['bytes'] / plain['bytes']:.2f}x the bytes",
                e["bytes"] < plain["bytes"],
            )
        )
    return rows


def scaling_rows(mesh_dir: Path) -> list[dict]:
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    cases = {
        size: run_case_in_fresh_process(build_mesh(mesh_dir, size, out), "m1") for size in ("200k", "1m")
    }
    small, large = cases["200k"], cases["1m"]
    growth = np.log(large["seconds"] / small["seconds"]) / np.log(large["n"] / small["n"])
    return [
        row(
            f"m1 32 steps, {large['n']:,} v",
            "< 30 s and < 3 GB",
            f"{large['seconds']:.1f} s, {large['peak_rss_gb']:.2f} GB",
            f"{small['n']:,} v: {small['seconds']:.1f} s",
            f"n^{growth:.2f}",
            large["seconds"] < 30 and large["peak_rss_gb"] < 3,
        ),
        row(
            f"m1 growth {small['n']:,} to {large['n']:,} v",
            "no worse than n^1.1",
            f"n^{growth:.2f}",
            met=growth <= 1.1,
        ),
    ]


def measure(mesh_dir: Path, repeats: int, large: bool = True) -> list[dict]:
    """Every target's row, each with the ``part`` of the project it measures."""
    parts = {
        "cold start": lambda: cold_start_rows(mesh_dir),
        "flows": lambda: flow_rows(mesh_dir, repeats),
        "factor reuse": lambda: factor_reuse_rows(mesh_dir),
        "jobs": lambda: job_rows(mesh_dir, max(repeats, 5)),
        "re-filter": lambda: refilter_rows(mesh_dir, 3),
        "response size": lambda: compress_rows(mesh_dir),
    }
    if large:
        parts["scaling"] = lambda: scaling_rows(mesh_dir)
    return [dict(r, part=part) for part, rows_of in parts.items() for r in rows_of()]


def headline(rows: list[dict]) -> str:
    """Each part's first missed target, or its first row with a peer where it met them all."""
    picked = []
    for part in dict.fromkeys(r["part"] for r in rows):
        own = [r for r in rows if r["part"] == part]
        picked.append(next((r for r in own if r["met"] == "no"), next((r for r in own if r["peer"]), own[0])))
    return report.printed(print_table, picked)


def print_table(rows: list[dict]) -> None:
    print("| target | goal | measured | peer | ratio | met |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['target']} | {r['goal']} | {r['measured']} | {r['peer']} | {r['ratio']} | {r['met']} |")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--skip-large", action="store_true", help="leave out the 200k and 1M-vertex runs")
    report.add_write_flag(parser)
    args = parser.parse_args()
    rows = measure(args.meshes, args.repeats, not args.skip_large)
    print(f"machine: {machine_line()}\n")
    with report.recorded() as tables:
        print_table(rows)
    if args.write:
        report.write_section("targets", tables.getvalue(), headline(rows))


if __name__ == "__main__":
    main()
