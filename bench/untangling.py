"""Untangling beside the re-filter's synthesis: what it found and did, and what each costs.

    .venv/bin/python -m bench.untangling [--only nefertiti.obj michael5.obj ...] [--methods naive m1 ...] [--repeats 15]
    .venv/bin/python -m bench.untangling --solo --only nefertiti.obj --methods m1 m3

Per mesh, method (its default decomposition) and the page's presets (Smooth, Exaggerate): the
tangled (turned over) faces found and left, the vertices moved against the budget of three
times the vertices of the turned faces and 1 % of the mesh, the share of the filter's
displacement kept (L1 over the vertices), the largest spike before and after
(:func:`shapespectra.diagnostics.ring_excess`, mean edge lengths), the sharp folds of the result
(:func:`shapespectra.diagnostics.fold_counts` against the input; the input's own in brackets),
and the median and least of ``--repeats`` runs of the re-filter's synthesis (float32 bands, as
the service) and of untangling its result, interleaved in this process. The whole folds
table of every bundled mesh is ``python -m bench.real_meshes --folds-only``.

``--solo``: the page's solo view of every band instead (the input with that band alone doubled,
every other gain 1), against the solo it replaced (that band alone over the base, every other
gain 0): the largest share of the vertices untangling moves over the bands, and its band.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import shapespectra as ss
from bench import MESH_DIR, report
from bench.machine import machine_line
from shapespectra.diagnostics import flipped_faces, fold_counts, ring_excess


def decompositions(mesh_dir: Path, names: list[str], methods: list[str]):
    """``(name, mesh, method, dec, synthesizer, untangler)`` of each mesh's default decomposition by each method."""
    for name in names:
        mesh = ss.load_mesh(mesh_dir / name)
        for method in methods:
            dec = ss.decompose(mesh, method=method)
            synthesizer = dec.synthesizer()
            yield name, mesh, method, dec, synthesizer, synthesizer.untangler()


def rows(mesh_dir: Path, names: list[str], methods: list[str], repeats: int) -> list[dict]:
    out = []
    for name, mesh, method, dec, synthesizer, untangler in decompositions(mesh_dir, names, methods):
        for preset in ("smooth", "exaggerate"):
            gains = dec.table.presets()[preset]
            raw = synthesizer.vertices(gains, np.float32)
            result = untangler.untangle(raw)  # (and compiled before the clock runs)
            synthesis, untangling = [], []
            for _ in range(repeats):
                started = time.perf_counter()
                synthesizer.vertices(gains, np.float32)
                synthesis.append(time.perf_counter() - started)
                started = time.perf_counter()
                untangler.untangle(raw)
                untangling.append(time.perf_counter() - started)
            folds = fold_counts(mesh.vertices, result.vertices, mesh.faces)
            V0, filtered, mended = (
                mesh.vertices,
                raw.astype(np.float64),
                result.vertices.astype(np.float64),
            )
            turned = flipped_faces(V0, filtered, mesh.faces)
            displacement = np.linalg.norm(filtered - V0, axis=1).sum()
            out.append(
                {
                    "mesh": name,
                    "method": method,
                    "preset": preset,
                    **result.summary(),
                    **folds,
                    "budget": int(3 * len(np.unique(mesh.faces[turned])) + 0.01 * len(V0)),
                    "kept": 1 - np.linalg.norm(mended - filtered, axis=1).sum() / max(displacement, 1e-300),
                    "spike_before": float(ring_excess(V0, filtered, mesh.faces).max()),
                    "spike_after": float(ring_excess(V0, mended, mesh.faces).max()),
                    "synthesis_ms": 1e3 * statistics.median(synthesis),
                    "untangle_ms": 1e3 * statistics.median(untangling),
                    "untangle_min_ms": 1e3 * min(untangling),
                }
            )
    return out


def solo_rows(mesh_dir: Path, names: list[str], methods: list[str]) -> list[dict]:
    out = []
    for name, mesh, method, dec, synthesizer, untangler in decompositions(mesh_dir, names, methods):
        shares = {"boosted": [], "alone": []}
        for b in range(dec.n_bands):
            boosted, alone = np.ones(dec.n_bands), np.zeros(dec.n_bands)
            boosted[b], alone[b] = 2.0, 1.0
            for kind, gains in (("boosted", boosted), ("alone", alone)):
                moved = untangler.untangle(synthesizer.vertices(gains, np.float32)).vertices_moved
                shares[kind].append(moved / len(mesh.vertices))
        row = {"mesh": name, "method": method, "bands": dec.n_bands}
        for kind, values in shares.items():
            row[kind] = (float(max(values)), int(np.argmax(values)))
        out.append(row)
    return out


def print_table(rows: list[dict]) -> None:
    print(
        "| mesh | method | preset | turned faces found, left | vertices moved (budget) | displacement kept "
        "| largest spike before, after | sharp folds after (input's) | synthesis ms | untangling ms |"
    )
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['mesh']} | {r['method']} | {r['preset']} | {r['faces_found']:,}, {r['faces_left']} "
            f"| {r['vertices_moved']:,} ({r['budget']:,}) | {r['kept']:.3f} "
            f"| {r['spike_before']:.1f}, {r['spike_after']:.1f} | {r['sharp']} ({r['sharp_before']}) "
            f"| {r['synthesis_ms']:.1f} | {r['untangle_ms']:.1f} ({r['untangle_min_ms']:.1f}) |"
        )


def headline(rows: list[dict]) -> str:
    """Per method, the slowest untangling, beside the re-filter's synthesis of the same case."""
    worst = report.worst_per_method(rows, lambda r: r["untangle_ms"])
    keep = {"mesh", "method", "preset", "synthesis ms", "untangling ms"}
    return report.columns(report.printed(print_table, worst), keep)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--only", nargs="+", default=["michael5.obj", "nefertiti.obj"], metavar="MESH")
    parser.add_argument("--methods", nargs="+", default=["naive", "m1", "m2", "m3", "lb", "ntv"])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--solo", action="store_true", help="the solo view of every band")
    report.add_write_flag(parser)
    args = parser.parse_args()
    if args.solo:
        print(f"machine: {machine_line()}\n")
        with report.recorded() as tables:
            print(
                "| mesh | method | bands | solo: input, band doubled: most moved (band) | band alone over the base (before) |"
            )
            print("|---|---|---:|---:|---:|")
            for r in solo_rows(args.meshes, args.only, args.methods):
                (boosted, b1), (alone, b2) = r["boosted"], r["alone"]
                print(
                    f"| {r['mesh']} | {r['method']} | {r['bands']} | {boosted:.2%} ({b1}) | {alone:.2%} ({b2}) |"
                )
        if args.write:
            report.write_section("untangling.solo", tables.getvalue(), readme=None)
        return
    table = rows(args.meshes, args.only, args.methods, args.repeats)
    print(f"machine: {machine_line()}; medians (least) of {args.repeats} interleaved runs\n")
    with report.recorded() as tables:
        print_table(table)
    if args.write:
        report.write_section("untangling", tables.getvalue(), headline(table))


if __name__ == "__main__":
    main()
