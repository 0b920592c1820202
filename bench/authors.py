"""The authors' MATLAB code, run by GNU Octave, against this library: M1 and M3 with the authors'
parameters, timed side by side, and how far apart the two results are.

    .venv/bin/python -m bench.authors --authors DIR --gptoolbox DIR [--meshes ../shared/meshes]
                                      [--sizes 18k 50k] [--repeats 3] [--timeout 3600]

The project does not ship their code: ``--authors`` is a folder holding the .m files of
"shape nonlinear spectral (clean)/" in https://github.com/vision-and-sensing/shape-nonlinear-spectral,
``--gptoolbox`` a checkout of https://github.com/alecjacobson/gptoolbox (massmatrix, grad, div,
cotmatrix and what they call); ``octave`` must be on the PATH. Octave 7 lacks ``triangulation``,
whose ``vertexNormal`` signs their M3's offset: a stand-in (area-weighted unit vertex normals, the
library's "offset" normal) goes last on Octave's path. Their calls, with their parameters:

* m1 (lion vase): ``ShapeSpectralTVFlow(F, V, 7e-5, 20, 5e-4, 1e10, [0 90])``;
* m3 (armadillo): ``UnscaledcMCF(F, V, 10, 3)``, ``DeformationFieldSignedMagnitudesUnsignedDirections``,
  ``NonEuclideanSpectralTV(F, V, f0, 1, 10, 5e-2, 1e10, [180 -90], true)`` (their decomposition;
  their script's filtered reconstruction is not timed, nor a synthesis of the library's);

and the library's (docs/method.md, section 7): ``schedule="uniform"``, ``dt = mu / (2 A)``, their
eps, ``regularization="authors"``; m3 also ``base_steps=3``, ``base_dt = 10 / A``, ``direction="offset"``.
Their mu is in their mesh's units, so each mesh (nefertiti decimated by libigl to 18k vertices,
and nefertiti: ``bench.floor.meshes``) is centred and scaled to area ``A``: the lion vase's for m1;
1e4 for m3 (their armadillo is not public; at 1e4 their cMCF step is the library's default base_dt).

Timing: per case a fresh Octave process, then a fresh Python process, each timing its first call
(the mesh read before) and then ``--repeats`` more, whose median is the steady time (the library's
process calls ``shapespectra.warm_up`` first, as a worker does). A child is killed at ``--timeout``
seconds or when this script ends. Agreement, in input units: their component ``i`` is labelled by
its iteration (``t = i``), ``i / (i - 1)`` times the library's ``i - 1`` (method.md, section 7); the
table gives the components' relative difference, all and the worst one; below it the residuals'
(relative to the components' sum), and for m3 the base's and the height's.
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.io

import shapespectra as ss
from bench import MESH_DIR, report
from bench.floor import meshes
from bench.machine import machine_line
from shapespectra.operators import normalization
from store.processes import die_with_parent

THEIRS = {
    "m1": {"mu": 7e-5, "steps": 20, "eps": 5e-4},
    "m3": {"mu": 1.0, "steps": 10, "eps": 5e-2, "base_mu": 10.0, "base_steps": 3},
}
"""Their parameters, in their units (docs/method.md, section 7)."""

HEADLINE = ("method", "vertices", "authors steady s", "library steady s", "steady ratio", "first-call ratio")
"""The README's columns of the table."""

M3_AREA = 1e4
"""The area m3's meshes are scaled to (module docstring)."""

OCTAVE_FILES = {
    "triangulation.m": "function TR = triangulation(F, V)\n  TR = struct('F', F, 'V', V);\nend\n",
    "vertexNormal.m": """function N = vertexNormal(TR)
  F = TR.F; V = TR.V; FN = cross(V(F(:,2),:) - V(F(:,1),:), V(F(:,3),:) - V(F(:,1),:), 2);
  N = sparse(F(:), repmat((1:size(F,1))', 3, 1), 1, size(V,1), size(F,1)) * FN;
  N = N ./ sqrt(sum(N.^2, 2));
end
""",
    "authors_driver.m": """function authors_driver(method, mesh_file, out_file, p, repeats)
  fid = fopen(mesh_file, 'r'); nm = fread(fid, 2, 'int64');
  V = fread(fid, [nm(1) 3], 'double'); F = fread(fid, [nm(2) 3], 'double'); fclose(fid);
  times = zeros(1 + repeats, 1); V_hat = []; f0 = [];
  for k = 1:(1 + repeats)
    started = tic;
    if strcmp(method, 'm1')
      [res, Phi] = ShapeSpectralTVFlow(F, V, p.mu, p.steps, p.eps, 1e10, [0 90]);
    else
      V_hat = UnscaledcMCF(F, V, p.base_mu, p.base_steps);
      [f0, d] = DeformationFieldSignedMagnitudesUnsignedDirections(F, V, V_hat, false, [180 -90]);
      [res, Phi] = NonEuclideanSpectralTV(F, V, f0, p.mu, p.steps, p.eps, 1e10, [180 -90], true);
    end
    times(k) = toc(started);
  end
  Phi = cat(3, Phi{:});
  save('-v7', out_file, 'times', 'res', 'Phi', 'V_hat', 'f0');
end
""",
}
"""MATLAB's ``triangulation`` and ``vertexNormal`` (Octave 7 lacks them), and the Octave side:
read the mesh, call their functions ``1 + repeats`` times, save the times and the last results."""

LIBRARY = """
import json, sys, time, numpy as np
import shapespectra as ss
data = np.load(sys.argv[1])
mesh = ss.clean_mesh(data["V"], data["F"], max_vertices=10**8)
assert np.array_equal(mesh.vertices, data["V"]) and np.array_equal(mesh.faces, data["F"])
params, times = json.loads(sys.argv[3]), []
for k in range(1 + int(sys.argv[5])):
    if k == 1:
        ss.warm_up()  # a process that goes on (bench.cold_start)
    started = time.perf_counter()
    dec = ss.decompose(mesh, method=sys.argv[2], **params)
    times.append(time.perf_counter() - started)
np.savez(sys.argv[4], times=times, bands=dec.bands, residual=dec.residual, center=dec.table.center,
         scale=dec.table.scale, base=np.zeros(0) if dec.base is None else dec.base)
"""
"""The library's side, the same in a fresh Python process."""


def run_child(argv: list[str], timeout: float, cwd: Path) -> None:
    """Run ``argv``, killed at ``timeout`` seconds or when this script ends; raises on failure."""
    child = subprocess.Popen(
        argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=die_with_parent
    )
    try:
        out, err = child.communicate(timeout=timeout)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    if child.returncode:
        raise RuntimeError(f"{argv[0]} failed ({child.returncode}):\n{out[-2000:]}\n{err[-2000:]}")


def library_params(method: str, area: float) -> dict:
    """The library's parameters that run their flow on a mesh of total area ``area``."""
    p = THEIRS[method]
    params = {"steps": p["steps"], "schedule": "uniform", "dt": p["mu"] / (2 * area), "eps": p["eps"]}
    params |= {"regularization": "authors", "bands": p["steps"] - 1}
    if method == "m3":
        params |= {"base_steps": p["base_steps"], "base_dt": p["base_mu"] / area, "direction": "offset"}
    return params


def scaled(mesh: ss.Mesh, area: float) -> ss.Mesh:
    """``mesh`` with its area centroid at 0 and total area ``area`` (vertex order kept)."""
    center, scale = normalization(mesh.vertices, mesh.faces)
    return ss.clean_mesh((mesh.vertices - center) * (np.sqrt(area) / scale), mesh.faces, max_vertices=10**8)


def rel(a: np.ndarray, b: np.ndarray, of: np.ndarray | None = None) -> float:
    """``|a - b| / |of|`` (Frobenius norms), ``of`` being ``a`` unless given."""
    return float(np.linalg.norm(a - b) / np.linalg.norm(a if of is None else of))


def agreement(method: str, V: np.ndarray, theirs: dict, ours: dict) -> dict[str, float]:
    """Relative differences of their results and the library's (module docstring).

    Parameters
    ----------
    V : (n, 3) the input vertices; theirs, ours : what the Octave and the library's sides saved
    """
    s, c = float(ours["scale"]), ours["center"]
    phi = np.transpose(theirs["Phi"], (2, 1, 0))  # (components, n, channels)
    i = np.arange(2, len(phi) + 2, dtype=float)[:, None, None]  # the iteration of their component
    mine = s * ours["bands"] * i / (i - 1)
    found = {"components": rel(phi, mine)}
    found["worst component"] = max(rel(a, b) for a, b in zip(phi, mine, strict=True))
    residual = s * ours["residual"] + (c if method == "m1" else 0.0)
    found["residual"] = rel(np.reshape(theirs["res"], residual.shape), residual, s * ours["bands"].sum(0))
    if method == "m3":
        found["base"] = rel(theirs["V_hat"], c + s * ours["base"], V - theirs["V_hat"])
        f0 = s * (ours["residual"] + ours["bands"].sum(axis=0))
        found["height f0"] = rel(np.reshape(theirs["f0"], f0.shape), f0)
    return found


def speed_marker() -> float:
    """Seconds of ``sum(range(10**8))`` in a fresh Python: the machine's speed just now."""
    code = "import time;t=time.time();sum(range(10**8));print(time.time()-t)"
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout)


def measure(args: argparse.Namespace, folder: Path, label: str, mesh: ss.Mesh, method: str) -> dict:
    """One case, the Octave process then the library's, in ``folder`` (holding :data:`OCTAVE_FILES`).

    Returns
    -------
    dict: ``authors`` and ``library`` (first s, steady s), ``agreement``, ``clock`` (each side's start)
    """
    V, F = mesh.vertices, mesh.faces
    raw, npz, mat = folder / "mesh.bin", folder / "mesh.npz", folder / "theirs.mat"
    with raw.open("wb") as out:
        np.array([len(V), len(F)], dtype=np.int64).tofile(out)
        V.ravel(order="F").tofile(out)
        (F + 1.0).ravel(order="F").tofile(out)  # (Octave's indices start at 1)
    np.savez(npz, V=V, F=F)
    fields = ", ".join(f"'{k}', {v!r}" for k, v in THEIRS[method].items())
    call = (
        f"addpath('{args.authors.resolve()}'); addpath(genpath('{args.gptoolbox.resolve()}')); "
        f"addpath('{folder}', '-end'); authors_driver('{method}', '{raw}', '{mat}', struct({fields}), "
        f"{args.repeats});"
    )
    row = {"method": method, "mesh": label, "vertices": len(V), "clock": [time.strftime("%H:%M:%S")]}
    run_child(["octave", "--no-gui", "--no-window-system", "-q", "--eval", call], args.timeout, folder)
    row["clock"].append(time.strftime("%H:%M:%S"))
    params = json.dumps(library_params(method, float(normalization(V, F)[1] ** 2)))
    ours_file = str(folder / "ours.npz")
    argv = [sys.executable, "-c", LIBRARY, str(npz), method, params, ours_file, str(args.repeats)]
    run_child(argv, args.timeout, folder)
    theirs, ours = scipy.io.loadmat(mat), dict(np.load(ours_file))
    for side, found in (("authors", theirs), ("library", ours)):
        times = np.ravel(found["times"])
        row[side] = (float(times[0]), statistics.median(times[1:]))
    row["agreement"] = agreement(method, V, theirs, ours)
    print(f"  {label} {method}, {row['clock']}: {row['authors']} {row['library']}", flush=True)
    return row


def print_table(rows: list[dict]) -> None:
    print(
        "| method | mesh | vertices | authors first s | authors steady s | library first s | library steady s "
        "| steady ratio | first-call ratio | agreement: components (worst one) |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        (af, ast), (lf, lst), a = r["authors"], r["library"], r["agreement"]
        print(
            f"| {r['method']} | {r['mesh']} | {r['vertices']:,} | {af:.2f} | {ast:.2f} | {lf:.3f} | {lst:.3f} "
            f"| {ast / lst:.1f}x | {af / lf:.1f}x | {a['components']:.1e} ({a['worst component']:.1e}) |"
        )


def print_agreement(rows: list[dict]) -> None:
    print("| method | mesh | started: Octave, library | relative differences |\n|---|---|---|---|")
    for r in rows:
        diffs = ", ".join(f"{k} {v:.1e}" for k, v in r["agreement"].items())
        print(f"| {r['method']} | {r['mesh']} | {', '.join(r['clock'])} | {diffs} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--authors", type=Path, required=True, help="a folder of the authors' .m files")
    parser.add_argument("--gptoolbox", type=Path, required=True, help="a gptoolbox checkout")
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--sizes", nargs="+", default=["18k", "50k"], choices=["18k", "50k"])
    parser.add_argument("--methods", nargs="+", default=["m1", "m3"], choices=list(THEIRS))
    parser.add_argument("--repeats", type=int, default=3, help="calls after the first: the steady median")
    parser.add_argument("--timeout", type=float, default=3600, help="seconds a child process may take")
    report.add_write_flag(parser)
    args = parser.parse_args()
    if not (args.authors.is_dir() and args.gptoolbox.is_dir()):
        parser.error("--authors and --gptoolbox must be folders")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # (the children are killed on the way out)
    lion = ss.load_mesh(args.meshes / "vase-lion.off")
    areas = {"m1": normalization(lion.vertices, lion.faces)[1] ** 2, "m3": M3_AREA}
    cases = [c for c, size in zip(meshes(args.meshes), ["18k", "50k"], strict=True) if size in args.sizes]
    before, rows = speed_marker(), []
    with tempfile.TemporaryDirectory(prefix="authors-") as folder:
        for name, text in OCTAVE_FILES.items():
            (Path(folder) / name).write_text(text)
        for label, mesh in cases:
            for method in args.methods:
                rows.append(measure(args, Path(folder), label, scaled(mesh, areas[method]), method))
    after = speed_marker()
    print(f"\nmachine: {machine_line()}; first call, then the median of {args.repeats} in the same process")
    print(f"speed marker (sum(range(10**8)) in a fresh Python): {before:.2f} s before, {after:.2f} s after\n")
    with report.recorded() as ratios:
        print_table(rows)
    print()
    with report.recorded() as agreements:
        print_agreement(rows)
    if args.write:
        headline = report.columns(ratios.getvalue(), HEADLINE)
        report.write_section("authors", f"{ratios.getvalue()}\n{agreements.getvalue()}", headline)


if __name__ == "__main__":
    main()
