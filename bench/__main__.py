"""``python -m bench``: every method on every bundled mesh; a markdown table and a JSON file.

    .venv/bin/python -m bench [--meshes ../shared/meshes] [--repeats 3] [--methods m1 m3 ...]

Each figure is the median of ``--repeats`` runs, each in a fresh process (so its peak RSS is its
own): total time, time per step, the assembly / factorisation / solve split (of all steps), and
peak memory, with the defaults of each method (lb: k = 200). The other scripts in this folder
measure the solver choice (solvers.py), re-filters over HTTP (refilter.py), scaling with n
(scaling.py) and the paper's LB comparison (lb_vs_m3.py).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

MESHES = [
    "cow.obj",
    "bob.off",
    "fandisk.obj",
    "homer.obj",
    "cheburashka.obj",
    "stanford-bunny.obj",
    "nefertiti.obj",
]
METHODS = {"naive": {}, "m1": {}, "m2": {}, "m3": {}, "lb": {"k": 200}}
ROOT = Path(__file__).resolve().parents[1]


def one_run(path: Path, method: str) -> dict:
    code = (
        "import json, sys; from bench.scaling import run_case; "
        f"print(json.dumps(run_case({str(path)!r}, {method!r}, {METHODS[method]!r})))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=ROOT / ".." / "shared" / "meshes")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--only", nargs="+", default=MESHES, metavar="MESH", help="mesh files to use")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "methods.json")
    args = parser.parse_args()
    rows = []
    for name in args.only:
        for method in args.methods:
            runs = [one_run(args.meshes / name, method) for _ in range(args.repeats)]
            row = {
                key: statistics.median(r[key] for r in runs)
                for key in ("seconds", "assembly", "factorisation", "solve", "peak_rss_gb")
            }
            row.update(mesh=name, method=method, n=runs[0]["n"], steps=runs[0]["steps"], repeats=args.repeats)
            rows.append(row)
            print(f"  {name} {method}: {row['seconds']:.2f} s", file=sys.stderr, flush=True)
    machine = {
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }
    print(f"machine: {machine['cpu']}, {machine['cores']} cores; medians of {args.repeats} runs\n")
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
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": machine, "rows": rows}, indent=2))
    print(f"\n(JSON in {args.out})")


if __name__ == "__main__":
    main()
