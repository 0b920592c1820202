"""The paper's speed comparison (Fig. 6): m3 against Laplace-Beltrami filtering with k eigenvectors.

    .venv/bin/python -m bench.lb_vs_m3 [--meshes ../shared/meshes] [--k 200 2000] [--repeats 3]

On nefertiti decimated by libigl to 18k vertices (the paper's 17k class). The paper reports m3 in
about 30 s and 2,000 eigenvectors in about 5 h. Times are medians of --repeats runs in this
process (lb once per k at k >= 1000: it is the slow side).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import igl
import numpy as np

import shapespectra as ss
from bench import MESH_DIR, report, timed
from bench.machine import machine_line


def measure(mesh_dir: Path, ks=(200, 2000), repeats: int = 3) -> list[dict]:
    """Rows ``{method, k, n, seconds, vs_m3, repeats}``: m3 first, then lb for each k."""
    nef = ss.load_mesh(mesh_dir / "nefertiti.obj")
    V, F, *_ = igl.decimate(
        np.asfortranarray(nef.vertices), np.asfortranarray(nef.faces.astype(np.int32)), 36000
    )
    mesh = ss.clean_mesh(np.asarray(V), np.asarray(F))
    m3, _ = timed(lambda: ss.decompose(mesh, method="m3"), repeats)
    rows = [
        {"method": "m3", "k": None, "n": len(mesh.vertices), "seconds": m3, "vs_m3": 1.0, "repeats": repeats}
    ]
    for k in ks:
        runs = 1 if k >= 1000 else repeats
        seconds, _ = timed(lambda k=k: ss.decompose(mesh, method="lb", k=k), runs)
        rows.append(
            {
                "method": "lb",
                "k": k,
                "n": len(mesh.vertices),
                "seconds": seconds,
                "vs_m3": seconds / m3,
                "repeats": runs,
            }
        )
        print(f"  lb k={k}: {seconds:.1f} s", file=sys.stderr, flush=True)
    return rows


def print_table(rows: list[dict]) -> None:
    print("| method | vertices | time s | vs m3 | runs |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        label = (
            "m3, defaults (3 cMCF + 10 TV steps)" if r["method"] == "m3" else f"lb, k = {r['k']} eigenvectors"
        )
        print(f"| {label} | {r['n']:,} | {r['seconds']:.2f} | {r['vs_m3']:.0f}x | {r['repeats']} |")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--k", type=int, nargs="+", default=[200, 2000])
    parser.add_argument("--repeats", type=int, default=3)
    report.add_write_flag(parser)
    args = parser.parse_args()
    rows = measure(args.meshes, args.k, args.repeats)
    print(f"machine: {machine_line()}\n")
    with report.recorded() as tables:
        print_table(rows)
    if args.write:
        report.write_section("lb_vs_m3", tables.getvalue())


if __name__ == "__main__":
    main()
