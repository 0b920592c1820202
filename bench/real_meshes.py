"""Real, imperfect meshes: spikes, solver hand-overs, m2's steps, lb against a plain ``eigsh``.

    .venv/bin/python -m bench.real_meshes [--meshes ../shared/meshes] [--only cow.obj ...] [--lb-k 200] [--repeats 3]
    .venv/bin/python -m bench.real_meshes --corpus-only [--timed-mesh nefertiti.obj]

Every bundled mesh as published, the larger ones also as a scan makes them
(:func:`shapespectra.testing.scanned`: one edge in 20 split a millionth of its length from an
end, one in 50 closed by a near-collinear cap), and 44 spheres whose areas span 4 orders of
magnitude (:func:`shapespectra.testing.dust`). For each:

* spikes (:func:`shapespectra.diagnostics.count_spikes`: vertices moving more than 5 mean edge
  lengths beyond their 1-ring's median) under gains 2 on the finest third of the bands / the
  exaggerate preset, for m3 (its ``direction="normal"`` default, the paper's ``"offset"``, and the
  authors' regularisation) and m1;
* the solver backends m3 and m2 used (a hand-over after a failed factorisation is shown);
* m2's steps used of its default 32, and why it ended;
* folds (:func:`shapespectra.diagnostics.fold_counts`) under the page's Smooth and Exaggerate
  presets, for every method (ntv: its own synthesis, the Poisson reconstruction), as recombined and as the service returns them (untangled,
  :mod:`shapespectra.untangle`): faces turned more than 90 degrees from the input's, sharp folds
  (neighbours more than 120 degrees apart) against the input's own, spikes, and what untangling
  cost beside the re-filter's synthesis (``--folds-only``: this table alone);
* the robustness corpus (:func:`shapespectra.testing.robustness_corpus`: the meshes with tiny
  parts and as scanned, dust, a hand) under every flow, each decomposition's check, and each
  PARDISO setting turned off in turn against all of them on (``--corpus-only``: this part alone);
* lb's ``--lb-k`` eigenpairs (operators included) against libigl's ``cotmatrix`` and ``massmatrix``
  and ``scipy.sparse.linalg.eigsh(K, k, M=M, sigma=-1e-6)``, alternating, medians of
  ``--repeats`` each in this process.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import igl
import numpy as np
import scipy.sparse.linalg as spla

import shapespectra as ss
from bench import MESH_DIR, MESHES, ROOT
from bench.machine import machine, machine_line
from bench.report import add_write_flag, columns, printed, recorded, worst_per_method, write_section
from shapespectra.diagnostics import count_spikes, fold_counts
from shapespectra.harmonics import manifold_harmonics
from shapespectra.operators import Geometry, normalization
from shapespectra.testing import dust, hand, scanned

SCANNED = ["cheburashka.obj", "stanford-bunny.obj", "nefertiti.obj"]
M3_VARIANTS = {"m3": {}, "m3 offset": {"direction": "offset"}, "m3 authors": {"regularization": "authors"}}


def meshes(mesh_dir: Path, names: list[str]) -> dict[str, ss.Mesh]:
    """The meshes of the table by label, in order."""
    out = {}
    for name in names:
        out[name] = ss.load_mesh(mesh_dir / name)
        if name in SCANNED:
            out[f"{name} as scanned"] = scanned(out[name])
    out["dust: 44 spheres, areas 1e-4..1"] = ss.clean_mesh(*dust())
    out["hand: 4 thin fingers on a palm"] = ss.clean_mesh(*hand())
    return out


def spikes(mesh: ss.Mesh, dec: ss.Decomposition) -> tuple[int, int]:
    """Spikes under gains 2 on the finest third of the bands, and under the exaggerate preset."""
    position = np.arange(dec.n_bands) / max(dec.n_bands - 1, 1)
    fine = dec.synthesize(np.where(position < 1 / 3, 2.0, 1.0))
    exaggerated = dec.synthesize(dec.table.presets()["exaggerate"])
    return (
        count_spikes(mesh.vertices, fine, mesh.faces),
        count_spikes(mesh.vertices, exaggerated, mesh.faces),
    )


def lb_against_eigsh(mesh: ss.Mesh, k: int, repeats: int) -> tuple[float, float]:
    """Median seconds of lb's eigenpairs, and of libigl's cotangent and mass matrices and a plain
    ``eigsh`` call, on the same normalised mesh (unit area, as the library works)."""
    center, scale = normalization(mesh.vertices, mesh.faces)
    V, F = (mesh.vertices - center) / scale, mesh.faces
    start = np.random.default_rng(0).standard_normal(len(V))

    def plain():
        K = -igl.cotmatrix(V, F)
        M = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC)
        spla.eigsh(K, k=k, M=M, sigma=-1e-6, v0=start)

    ours, theirs = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        manifold_harmonics(Geometry.from_mesh(V, F), k)
        ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        plain()
        theirs.append(time.perf_counter() - t)
    return statistics.median(ours), statistics.median(theirs)


def measure(mesh_dir: Path, names: list[str], k: int, repeats: int) -> list[dict]:
    rows = []
    for label, mesh in meshes(mesh_dir, names).items():
        row: dict = {"mesh": label, "n": len(mesh.vertices), "components": mesh.components}
        for variant, params in M3_VARIANTS.items():
            dec = ss.decompose(mesh, method="m3", **params)
            row[variant] = spikes(mesh, dec)
            if variant == "m3":
                row["m3 solver"] = dec.solver
        row["m1"] = spikes(mesh, ss.decompose(mesh, method="m1"))
        m2 = ss.decompose(mesh, method="m2")
        row.update(m2_steps=m2.steps_run, m2_stop=m2.stop_reason, m2_solver=m2.solver)
        row["lb_s"], row["eigsh_s"] = lb_against_eigsh(mesh, k, repeats)
        rows.append(row)
        print(f"  {label}: lb {row['lb_s']:.2f} s, eigsh {row['eigsh_s']:.2f} s", file=sys.stderr, flush=True)
    return rows


FOLD_METHODS = ("naive", "m1", "m2", "m3", "lb", "ntv")
FOLD_PRESETS = ("smooth", "exaggerate")


def _median_ms(fn, *args, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - started)
    return 1e3 * statistics.median(times)


def fold_rows(mesh_dir: Path, names: list[str]) -> list[dict]:
    """Per published mesh (and the synthetic hand), method and preset: folds and spikes
    recombined and untangled."""
    rows = []
    shapes = {name: ss.load_mesh(mesh_dir / name) for name in names}
    shapes["hand (shapespectra.testing.hand)"] = ss.clean_mesh(*hand())
    for name, mesh in shapes.items():
        for method in FOLD_METHODS:
            dec = ss.decompose(mesh, method=method)
            synthesizer = dec.synthesizer()  # as the service re-filters: float32 bands
            for preset in FOLD_PRESETS:
                gains = dec.table.presets()[preset]
                raw = synthesizer.vertices(gains, np.float32)
                untangled = synthesizer.filtered(gains, np.float32)
                before = fold_counts(mesh.vertices, raw, mesh.faces)
                after = fold_counts(mesh.vertices, untangled.vertices, mesh.faces)
                rows.append(
                    {
                        "mesh": name,
                        "faces": len(mesh.faces),
                        "method": method,
                        "preset": preset,
                        "flipped": (before["flipped"], after["flipped"]),
                        "sharp": (before["sharp"], after["sharp"]),
                        "sharp_input": before["sharp_before"],
                        "spikes": (
                            count_spikes(mesh.vertices, raw, mesh.faces),
                            count_spikes(mesh.vertices, untangled.vertices, mesh.faces),
                        ),
                        **untangled.summary(),
                        "synthesis_ms": _median_ms(synthesizer.vertices, gains, np.float32),
                        "untangle_ms": _median_ms(synthesizer.filtered, gains, np.float32),
                    }
                )
        print(f"  folds: {name}", file=sys.stderr, flush=True)
    return rows


def print_fold_table(rows: list[dict]) -> None:
    print(
        "| mesh | method | preset | flipped (of faces) | sharp folds (input's) | spikes | tangled faces found, left "
        "| vertices moved | synthesis ms | synthesis + untangling ms |"
    )
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['mesh']} | {r['method']} | {r['preset']} | {r['flipped'][0]} -> {r['flipped'][1]} ({r['faces']:,}) "
            f"| {r['sharp'][0]} -> {r['sharp'][1]} ({r['sharp_input']}) | {r['spikes'][0]} -> {r['spikes'][1]} "
            f"| {r['faces_found']}, {r['faces_left']} | {r['vertices_moved']:,} | {r['synthesis_ms']:.1f} "
            f"| {r['untangle_ms']:.1f} |"
        )


def _solver(description: str) -> str:
    """A solver description shortened for the table: the backends, and the step of a hand-over."""
    parts = description.split(", then ")
    return " -> ".join(
        [parts[0]] + [p.split(" (")[0].replace(" from factorisation ", " @") for p in parts[1:]]
    )


def print_table(rows: list[dict], k: int, steps: int) -> None:
    print(
        "| mesh | vertices | parts | m3 | m3 offset (paper) | m3 authors' reg. | m1 | m3 solver "
        f"| m2 steps of {steps} | m2 solver | lb k={k} s | eigsh s | lb / eigsh |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---|---:|---|---:|---:|---:|")
    for r in rows:
        spikes = " | ".join(f"{r[v][0]} / {r[v][1]}" for v in (*M3_VARIANTS, "m1"))
        print(
            f"| {r['mesh']} | {r['n']:,} | {r['components']} | {spikes} | {_solver(r['m3 solver'])} "
            f"| {r['m2_steps']} | {_solver(r['m2_solver'])} | {r['lb_s']:.2f} | {r['eigsh_s']:.2f} "
            f"| {r['lb_s'] / r['eigsh_s']:.2f} |"
        )


def headline(rows: list[dict], k: int, steps: int) -> str:
    """The hardest cases: the largest mesh as published and as scanned, and any of several parts."""
    one_part = [r for r in rows if r["components"] == 1]
    largest = max(one_part, key=lambda r: r["n"])["mesh"].removesuffix(" as scanned") if one_part else None
    picked = [r for r in rows if r["components"] > 1 or r["mesh"].removesuffix(" as scanned") == largest]
    keep = {"mesh", "m3", "m3 offset (paper)", "m1", "m3 solver", "m2 solver", "lb / eigsh"}
    return columns(printed(print_table, picked, k, steps), keep)


def fold_headline(rows: list[dict]) -> str:
    """Per method, the case with the most turned faces as recombined, and what untangling left."""
    worst = worst_per_method(rows, lambda r: r["flipped"][0])
    keep = {"mesh", "method", "preset", "flipped (of faces)", "synthesis ms", "synthesis + untangling ms"}
    return columns(printed(print_fold_table, worst), keep)


FLOWS = ("naive", "m1", "m2", "m3")


def corpus_rows(mesh_dir: Path, names: list[str]) -> list[dict]:
    """Every flow at its defaults on the robustness corpus (:func:`shapespectra.testing.robustness_corpus`,
    built on the published meshes ``names``): what each decomposition's check measured, its
    solver, and its parts held (the suite runs the same corpus on the bundled meshes)."""
    from shapespectra.testing import robustness_corpus

    rows = []
    corpus = robustness_corpus({name: ss.load_mesh(mesh_dir / name) for name in names})
    for label, mesh in corpus.items():
        for method in FLOWS:
            row = {"mesh": label, "vertices": len(mesh.vertices), "parts": mesh.components, "method": method}
            started = time.perf_counter()
            try:
                dec = ss.decompose(mesh, method=method)
                row.update(dec.table.checks, solver=dec.solver, held=len(dec.table.part_stops))
            except ss.FlowError as exc:
                row.update(error=str(exc))
            row["seconds"] = time.perf_counter() - started
            rows.append(row)
        print(f"  corpus: {label}", file=sys.stderr, flush=True)
    return rows


def print_corpus_table(rows: list[dict]) -> None:
    print(
        "| mesh | vertices | parts | method | all-pass (shape sizes) | largest band | parts held | solver | s |"
    )
    print("|---|---:|---:|---|---:|---:|---:|---|---:|")
    for r in rows:
        if "error" in r:
            print(
                f"| {r['mesh']} | {r['vertices']:,} | {r['parts']} | {r['method']} | failed: {r['error']} | | | | |"
            )
            continue
        print(
            f"| {r['mesh']} | {r['vertices']:,} | {r['parts']} | {r['method']} | {r['allpass_error']:.1e} "
            f"| {r['largest_band']:.3g} | {r['held']} | {_solver(r['solver'])} | {r['seconds']:.2f} |"
        )


def settings_rows(mesh_dir: Path, names: list[str], timed_mesh: Path, repeats: int) -> list[dict]:
    """Each PARDISO setting of :data:`shapespectra.solver.PARDISO_IPARM` (but iparm 1, which
    makes PARDISO read the rest) turned off in turn: whether the corpus still passes and m1's
    time on ``timed_mesh``, against every setting on, alternating in this process."""
    from shapespectra import solver

    chosen = dict(solver.PARDISO_IPARM)
    variants = {"every setting": chosen}
    for number in chosen:
        if number != 1:
            variants[f"without iparm {number} = {chosen[number]}"] = {
                k: v for k, v in chosen.items() if k != number
            }
    mesh = ss.load_mesh(timed_mesh)
    rows = {label: {"setting": label, "times": []} for label in variants}
    try:
        for label, values in variants.items():
            solver.PARDISO_IPARM.clear()
            solver.PARDISO_IPARM.update(values)
            corpus = corpus_rows(mesh_dir, names)
            rows[label]["failures"] = [
                f"{r['mesh']} ({r['method']}): {r.get('error') or 'hand-over ' + r['solver']}"
                for r in corpus
                if "error" in r or ", then " in r["solver"]
            ]
            rows[label]["failed"] = sum("error" in r for r in corpus)
        for _ in range(repeats):
            for label, values in variants.items():
                solver.PARDISO_IPARM.clear()
                solver.PARDISO_IPARM.update(values)
                started = time.perf_counter()
                ss.decompose(mesh, method="m1")
                rows[label]["times"].append(time.perf_counter() - started)
    finally:
        solver.PARDISO_IPARM.clear()
        solver.PARDISO_IPARM.update(chosen)
    base = statistics.median(rows["every setting"]["times"])
    for row in rows.values():
        row["m1_s"] = statistics.median(row["times"])
        row["ratio"] = row["m1_s"] / base
    return list(rows.values())


def print_settings_table(rows: list[dict], timed_mesh: Path) -> None:
    print(
        f"| PARDISO | corpus decompositions failed | hand-overs and failures | m1 on {timed_mesh.name} s | / every setting |"
    )
    print("|---|---:|---|---:|---:|")
    for r in rows:
        notes = "; ".join(r["failures"]) or "none"
        print(f"| {r['setting']} | {r['failed']} | {notes} | {r['m1_s']:.3f} | {r['ratio']:.3f} |")


def settings_headline(rows: list[dict], timed_mesh: Path) -> str:
    """Each setting off in turn: the corpus's failures and m1's time against every setting on."""
    keep = {"PARDISO", "corpus decompositions failed", f"m1 on {timed_mesh.name} s", "/ every setting"}
    return columns(printed(print_settings_table, rows, timed_mesh), keep)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--only", nargs="+", default=MESHES, metavar="MESH")
    parser.add_argument("--lb-k", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "real_meshes.json")
    parser.add_argument("--folds-only", action="store_true", help="only the folds table")
    parser.add_argument(
        "--corpus-only",
        action="store_true",
        help="only the robustness corpus and the PARDISO settings, each turned off in turn",
    )
    parser.add_argument(
        "--timed-mesh", default="nefertiti.obj", help="the mesh m1 is timed on for the settings"
    )
    add_write_flag(parser)
    args = parser.parse_args()
    if args.corpus_only:
        timed_mesh = args.meshes / args.timed_mesh
        print(f"machine: {machine_line()}\n")
        with recorded() as tables:
            print("Robustness corpus, every flow at its defaults:\n")
            corpus = corpus_rows(args.meshes, args.only)
            print_corpus_table(corpus)
            print(
                f"\nPARDISO settings, each turned off in turn (m1 medians of {args.repeats} alternating runs):\n"
            )
            settings = settings_rows(args.meshes, args.only, timed_mesh, args.repeats)
            print_settings_table(settings, timed_mesh)
        if args.write:
            write_section("real_meshes.corpus", tables.getvalue(), settings_headline(settings, timed_mesh))
        args.out.parent.mkdir(parents=True, exist_ok=True)
        out = args.out.with_name("robustness_corpus.json")
        out.write_text(json.dumps({"machine": machine(), "corpus": corpus, "settings": settings}, indent=2))
        print(f"\n(JSON in {out})")
        return
    folds = fold_rows(args.meshes, args.only)
    if args.folds_only:
        print(f"machine: {machine_line()}\n")
        with recorded() as tables:
            print("Folds, recombined -> untangled (as /filter returns them):\n")
            print_fold_table(folds)
        if args.write:
            write_section("real_meshes.folds", tables.getvalue(), fold_headline(folds))
        return
    rows = measure(args.meshes, args.only, args.lb_k, args.repeats)
    print(f"machine: {machine_line()}; lb and eigsh medians of {args.repeats} alternating runs\n")
    with recorded() as tables:
        print("Spikes: gains 2 on the finest third / exaggerate preset.\n")
        print_table(rows, args.lb_k, ss.resolve_params("m2")["steps"])
    with recorded() as fold_table:
        print("\nFolds, recombined -> untangled (as /filter returns them):\n")
        print_fold_table(folds)
    if args.write:  # the folds in the section --folds-only writes
        write_section(
            "real_meshes", tables.getvalue(), headline(rows, args.lb_k, ss.resolve_params("m2")["steps"])
        )
        write_section("real_meshes.folds", fold_table.getvalue(), fold_headline(folds))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "lb_k": args.lb_k,
        "rows": rows,
        "folds": folds,
    }
    args.out.write_text(json.dumps(report, indent=2))
    print(f"\n(JSON in {args.out})")


if __name__ == "__main__":
    main()
