"""Render the README's picture: one mesh smoothed and exaggerated by m1, m3 and ntv.

.venv/bin/python docs/make_methods_figure.py [MESH] [-o docs/methods.png]

Each method with its defaults and the page's presets (``smooth``: the finer half of the bands
dropped; ``exaggerate``: the middle bands doubled), as the service returns them (untangled). It
prints, per panel, how far the filter moved the shape (RMS of the vertices' displacement over the
bounding box's diagonal) and the change of its surface area: the reading of the figure in
docs/methods.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import shapespectra as ss
from shapespectra.operators import face_areas

sys.path.insert(0, str(Path(__file__).parent))
from make_figure import draw, save  # noqa: E402

METHODS = ("m1", "m3", "ntv")
PRESETS = ("smooth", "exaggerate")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument(
        "mesh", nargs="?", default=str(Path(__file__).parents[2] / "shared" / "meshes" / "nefertiti.obj")
    )
    parser.add_argument("--view", type=float, nargs=2, default=(10.0, -70.0), metavar=("ELEV", "AZIM"))
    parser.add_argument("--up", choices=("y", "z"), default="z", help="the file's up axis")
    parser.add_argument("-o", "--output", default=str(Path(__file__).parent / "methods.png"))
    args = parser.parse_args()
    if not Path(args.mesh).is_file():
        parser.error(
            f"{args.mesh} is not here (the README's figure is of nefertiti, in ../shared/meshes beside "
            "the checkout); give a mesh: docs/make_methods_figure.py shapespectra/data/cow.obj"
        )
    mesh = ss.load_mesh(args.mesh)
    diagonal = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    area = face_areas(mesh.vertices, mesh.faces).sum()
    fig = plt.figure(figsize=(12, 8.4), dpi=100)
    print("| method | preset | RMS displacement / diagonal | area change |\n|---|---|---|---|")
    for column, method in enumerate(METHODS):
        dec = ss.decompose(mesh, method=method)
        for row, preset in enumerate(PRESETS):
            V = dec.filtered(dec.table.presets()[preset]).vertices
            moved = np.sqrt(np.mean(np.sum((V - mesh.vertices) ** 2, axis=1))) / diagonal
            grown = face_areas(V, dec.faces).sum() / area - 1
            print(f"| {method} | {preset} | {moved:.2%} | {grown:+.1%} |", flush=True)
            ax = fig.add_subplot(len(PRESETS), len(METHODS), row * len(METHODS) + column + 1, projection="3d")
            draw(ax, V, dec.faces, f"{method}, {preset}", tuple(args.view), args.up)
    save(fig, f"{Path(args.mesh).name}: the page's presets, each method with its defaults", args.output)


if __name__ == "__main__":
    main()
