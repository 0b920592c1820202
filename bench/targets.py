"""Issue 13's speed targets, each beside its peer and their ratio, measured in one run.

    .venv/bin/python -m bench.targets [--meshes ../shared/meshes] [--repeats 5] [--skip-large]

* flows on nefertiti decimated to 18k vertices: m1 with 20 steps and m3 with its defaults (3 cMCF
  + 10 TV steps, the paper's ``direction="offset"``), each method in processes of its own (with
  both in one process, m3's steady state came out 0.21-0.27 s against 0.16-0.18 s): steady
  state (median of ``--repeats`` after the first call), first call, a fresh process's first
  decomposition after :func:`shapespectra.warm_up`, as a worker's first job (median of three
  processes), and without it, as a library user's first call (one process). Peers:
  the spsolve loop of :mod:`bench.solvers`, run here, and the authors' MATLAB code under Octave
  7.3, whose times (3.3-3.5 s and 1.8-1.9 s on this machine) were measured by issue 13's reporter
  and are not rerun (Octave and their code are not part of the project);
* jobs: POST to ``finished`` against the library's time on the cow (:mod:`bench.jobs`);
* re-filters: nefertiti, 4 gains, with 1 and 2 API processes (:mod:`bench.refilter`);
* response size: each ``?compress=`` against ``none`` (:func:`bench.refilter.encoding_ms`);
* scaling: m1 with 32 steps at 200k and 1M vertices, each in its own process
  (:mod:`bench.scaling`; ``--skip-large`` leaves it out, it takes about 2 minutes).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from bench import MESH_DIR, ROOT, jobs, refilter
from bench.machine import machine_line
from bench.scaling import build_mesh, run_case_in_fresh_process
from bench.solvers import baseline, load_cases

AUTHORS_SECONDS = {"m1": 3.3, "m3": 1.8}
"""The faster end of the authors' times under Octave 7.3 on an 18.5k-vertex scan (issue 13)."""
FLOWS = {"m1": {"steps": 20}, "m3": {"direction": "offset"}}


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
            first = statistics.median(r["seconds"] for r in runs)
            cold = run_case_in_fresh_process(path, method, params)["seconds"]
            started = time.perf_counter()
            baseline(mesh.vertices, mesh.faces, method, **params)
            loop = time.perf_counter() - started
            goal = AUTHORS_SECONDS[method] / 10
            label = f"{method} {'20 steps' if method == 'm1' else '3 cMCF + 10 TV steps'}, {len(mesh.vertices):,} v"
            for when, seconds in (
                ("steady", steady),
                ("first call after warm_up (a worker's first job)", first),
                ("first call in a cold process (no warm_up)", cold),
            ):
                rows.append(
                    row(
                        f"{label}, {when}",
                        f"< {goal:.2f} s (authors / 10)",
                        f"{seconds:.3f} s",
                        f"authors {AUTHORS_SECONDS[method]:.1f} s (reported); spsolve loop {loop:.2f} s (here)",
                        f"{AUTHORS_SECONDS[method] / seconds:.1f}x; {loop / seconds:.1f}x",
                        seconds < goal,
                    )
                )
    return rows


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
            "< 60 s and < 3 GB",
            f"{large['seconds']:.1f} s, {large['peak_rss_gb']:.2f} GB",
            f"{small['n']:,} v: {small['seconds']:.1f} s",
            f"n^{growth:.2f}",
            large["seconds"] < 60 and large["peak_rss_gb"] < 3,
        ),
        row(
            f"m1 growth {small['n']:,} to {large['n']:,} v",
            "no worse than n^1.1",
            f"n^{growth:.2f}",
            met=growth <= 1.1,
        ),
    ]


def measure(mesh_dir: Path, repeats: int, large: bool = True) -> list[dict]:
    rows = flow_rows(mesh_dir, repeats)
    rows += job_rows(mesh_dir, max(repeats, 5))
    rows += refilter_rows(mesh_dir, 3)
    rows += compress_rows(mesh_dir)
    if large:
        rows += scaling_rows(mesh_dir)
    return rows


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
    args = parser.parse_args()
    rows = measure(args.meshes, args.repeats, not args.skip_large)
    print(f"machine: {machine_line()}\n")
    print_table(rows)


if __name__ == "__main__":
    main()
