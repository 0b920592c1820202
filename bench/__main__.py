"""``python -m bench``: the benchmark suite; a markdown table per section and one JSON file.

    .venv/bin/python -m bench [--meshes ../shared/meshes] [--repeats 3] [--sections methods refilter lb]

Sections (all by default; about 30 minutes on 2 cores, most of it lb with k = 2000):

* ``methods``: every method on every bundled mesh with its defaults (lb: k = 200): total time,
  time per step, the assembly / factorisation / solve split (of all steps) and peak memory;
  medians of ``--repeats`` runs, each in a fresh process (so its peak RSS is its own);
* ``refilter``: re-filter latency (p50, p95) and throughput over HTTP with 1, 4 and 16 concurrent
  clients on nefertiti (``shapespectra serve`` in a subprocess); medians of ``--repeats`` rounds;
* ``lb``: the paper's comparison, m3 against lb with k = 200 and 2000 on 18k vertices (``--lb-k``);
* ``targets``: the speed targets (issues 13 and 23), each with a peer run beside it and the ratio (:mod:`bench.targets`,
  about 8 minutes).

The solver comparison (solvers.py), the scaling curve to 1M vertices (scaling.py) and large
uploads (upload.py) are scripts of their own in this folder.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from bench import MESH_DIR, MESHES, ROOT, lb_vs_m3, refilter, targets
from bench.machine import machine, machine_line
from bench.report import add_write_flag, columns, printed, recorded, write_section
from bench.scaling import run_case_in_fresh_process

METHODS = {"naive": {}, "m1": {}, "m2": {}, "m3": {}, "lb": {"k": 200}}
SECTIONS = ("methods", "refilter", "lb", "targets")


def methods_section(mesh_dir: Path, names: list[str], methods: list[str], repeats: int) -> list[dict]:
    rows = []
    for name in names:
        for method in methods:
            runs = [
                run_case_in_fresh_process(mesh_dir / name, method, METHODS[method]) for _ in range(repeats)
            ]
            row = {
                key: statistics.median(r[key] for r in runs)
                for key in ("seconds", "assembly", "factorisation", "solve", "peak_rss_gb")
            }
            row.update(mesh=name, method=method, n=runs[0]["n"], steps=runs[0]["steps"], repeats=repeats)
            rows.append(row)
            print(f"  {name} {method}: {row['seconds']:.2f} s", file=sys.stderr, flush=True)
    return rows


def print_methods(rows: list[dict]) -> None:
    print(
        "| mesh | vertices | method | steps | total s | per step ms | assembly s | factorisation s | solve s | peak GB |"
    )
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        per_step = f"{1e3 * r['seconds'] / r['steps']:.0f}" if r["steps"] else "-"
        print(
            f"| {r['mesh']} | {r['n']:,} | {r['method']} | {r['steps'] or '-'} | {r['seconds']:.2f} | {per_step} | "
            f"{r['assembly']:.2f} | {r['factorisation']:.2f} | {r['solve']:.2f} | {r['peak_rss_gb']:.2f} |"
        )


def methods_headline(rows: list[dict]) -> str:
    """Every method on the largest mesh: its steps, time and peak memory."""
    largest = max(rows, key=lambda r: r["n"])["mesh"]
    table = printed(print_methods, [r for r in rows if r["mesh"] == largest])
    return columns(table, {"mesh", "method", "steps", "total s", "peak GB"})


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sections", nargs="+", default=list(SECTIONS), choices=SECTIONS)
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--only", nargs="+", default=MESHES, metavar="MESH", help="mesh files to use")
    parser.add_argument("--lb-k", nargs="+", type=int, default=[200, 2000], help="eigenvector counts for lb")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "bench.json")
    add_write_flag(parser)
    args = parser.parse_args()
    report: dict = {"machine": machine(), "date": time.strftime("%Y-%m-%d %H:%M"), "repeats": args.repeats}
    if "methods" in args.sections:
        report["methods"] = methods_section(args.meshes, args.only, args.methods, args.repeats)
    if "refilter" in args.sections:
        nefertiti = args.meshes / "nefertiti.obj"
        report["refilter"] = refilter.measure(nefertiti, repeats=args.repeats)
        report["glb_encoding"] = refilter.encoding_ms(nefertiti)
    if "lb" in args.sections:
        report["lb_vs_m3"] = lb_vs_m3.measure(args.meshes, args.lb_k, args.repeats)
    if "targets" in args.sections:
        report["targets"] = targets.measure(args.meshes, max(args.repeats, 5))

    print(f"machine: {machine_line()}; medians of {args.repeats} runs\n")
    tables, headlines = {}, {}  # each part in the section of the bench that runs it alone
    if "methods" in report:
        print("## Every method on every bundled mesh\n")
        with recorded() as tables["suite"]:
            print_methods(report["methods"])
        headlines["suite"] = methods_headline(report["methods"])
    if "refilter" in report:
        print("\n## Re-filter over HTTP (nefertiti, 32 bands, 4 gains changed per request)\n")
        with recorded() as tables["refilter"]:
            refilter.print_table(report["refilter"], report["glb_encoding"])
        headlines["refilter"] = refilter.headline(report["refilter"], report["glb_encoding"])
    if "lb_vs_m3" in report:
        print("\n## m3 against Laplace-Beltrami filtering (the paper's Fig. 6)\n")
        with recorded() as tables["lb_vs_m3"]:
            lb_vs_m3.print_table(report["lb_vs_m3"])
    if "targets" in report:
        print("\n## Speed targets (issues 13 and 23), each with a peer run beside it\n")
        with recorded() as tables["targets"]:
            targets.print_table(report["targets"])
        headlines["targets"] = targets.headline(report["targets"])
    if args.write:
        for name, table in tables.items():
            write_section(name, table.getvalue(), headlines.get(name))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"\n(JSON in {args.out})")


if __name__ == "__main__":
    main()
