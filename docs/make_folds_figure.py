"""Render docs/folds.png: where a TV filter turns faces over, and the same filter untangled.

.venv/bin/python docs/make_folds_figure.py MESH [-m METHOD] [-p PRESET] [-o docs/folds.png]

Faces turned more than 90 degrees from the input's are red; the view looks along the axis the
mesh is thinnest in, from both sides.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PolyCollection

import shapespectra as ss
from shapespectra.diagnostics import flipped_faces


def draw(
    ax, V: np.ndarray, F: np.ndarray, red: np.ndarray, axes: tuple[int, int, int], sign: float, title: str
):
    """Orthographic view along ``axes[2]`` (from ``sign``), faces painted back to front."""
    a, b, depth = axes
    tri = V[F]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-30
    shade = 0.2 + 0.8 * np.abs(normals[:, depth])
    order = np.argsort(sign * tri[:, :, depth].mean(axis=1))
    colours = np.where(red[:, None], [[0.85, 0.1, 0.1]], shade[:, None] * [[0.75, 0.75, 0.78]])
    polygons = tri[order][:, :, [a, b]] * [sign, 1]
    ax.add_collection(PolyCollection(polygons, facecolors=colours[order], edgecolors="none"))
    ax.autoscale()
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title, fontsize=9)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("mesh", type=Path)
    parser.add_argument("-m", "--method", default="m1")
    parser.add_argument("-p", "--preset", default="smooth")
    parser.add_argument("-o", "--output", type=Path, default=Path(__file__).with_name("folds.png"))
    args = parser.parse_args()
    mesh = ss.load_mesh(args.mesh)
    V0, F = mesh.vertices, mesh.faces
    dec = ss.decompose(mesh, method=args.method)
    gains = dec.table.presets()[args.preset]
    raw, untangled = dec.synthesize(gains), dec.filtered(gains)
    depth = int(np.argmin(np.ptp(V0, axis=0)))
    a, b = [i for i in range(3) if i != depth]
    fig, axs = plt.subplots(2, 2, figsize=(8, 8), dpi=110)
    for row, sign in enumerate((1.0, -1.0)):
        for col, (V, label) in enumerate(((raw, "as recombined"), (untangled.vertices, "untangled"))):
            red = flipped_faces(V0, V, F)
            draw(
                axs[row, col],
                V,
                F,
                red,
                (a, b, depth),
                sign,
                f"{args.method} {args.preset}, {label}: {red.sum()} turned over",
            )
    fig.tight_layout()
    fig.savefig(args.output)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
