"""The paper's speed comparison (Fig. 6): m3 against Laplace-Beltrami filtering with k eigenvectors.

    .venv/bin/python bench/lb_vs_m3.py [--meshes ../shared/meshes] [--k 200 2000]

On nefertiti decimated by libigl to 18k vertices (the paper's 17k class). The paper reports m3 in
about 30 s and 2,000 eigenvectors in about 5 h. Times are medians of --repeats runs (lb once per k
at k >= 1000: it is the slow side).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import igl
import numpy as np

import shapespectra as ss


def timed(fn, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--meshes", type=Path, default=Path(__file__).resolve().parents[1] / ".." / "shared" / "meshes"
    )
    parser.add_argument("--k", type=int, nargs="+", default=[200, 2000])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    nef = ss.load_mesh(args.meshes / "nefertiti.obj")
    V, F, *_ = igl.decimate(
        np.asfortranarray(nef.vertices), np.asfortranarray(nef.faces.astype(np.int32)), 36000
    )
    mesh = ss.clean_mesh(np.asarray(V), np.asarray(F))
    m3 = timed(lambda: ss.decompose(mesh, method="m3"), args.repeats)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"nefertiti decimated to {len(mesh.vertices):,} vertices\n"
    )
    print("| method | time s | vs m3 |")
    print("|---|---:|---:|")
    print(f"| m3, defaults (3 cMCF + 10 TV steps) | {m3:.2f} | 1x |")
    for k in args.k:
        seconds = timed(lambda k=k: ss.decompose(mesh, method="lb", k=k), 1 if k >= 1000 else args.repeats)
        print(f"| lb, k = {k} eigenvectors | {seconds:.1f} | {seconds / m3:.0f}x |", flush=True)


if __name__ == "__main__":
    main()
