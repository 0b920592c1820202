"""Render docs/methods.md's picture of m3: a mesh, smoothed and exaggerated by one decomposition.

.venv/bin/python docs/make_figure.py [MESH] [-m METHOD] [-o docs/filtered.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

import shapespectra as ss
from shapespectra.cli import EXAMPLE_MESH


def draw(ax, V: np.ndarray, F: np.ndarray, title: str, view: tuple[float, float], up: str) -> None:
    tri = V[F][:, :, [0, 2, 1]] * [1, -1, 1] if up == "y" else V[F]  # matplotlib's axes are z-up
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-30
    light = np.array([0.4, 0.3, 1.0]) / np.linalg.norm([0.4, 0.3, 1.0])
    elev, azim = np.radians(view)
    eye = np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
    frame = np.linalg.qr(np.column_stack([eye, [0, 0, 1], [1, 0, 0]]))[0]
    shade = 0.25 + 0.75 * np.abs(normals @ (frame @ light))
    colors = plt.cm.bone(0.35 + 0.6 * shade)
    ax.add_collection3d(Poly3DCollection(tri, facecolors=colors, edgecolor="none"))
    lo, hi = tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)
    c, r = (lo + hi) / 2, 0.36 * (hi - lo).max()  # tight framing; 3D axes pad a lot
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.view_init(*view)
    ax.set_axis_off()
    ax.set_title(title, fontsize=10)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("mesh", nargs="?", default=str(EXAMPLE_MESH))
    parser.add_argument("-m", "--method", default="m3")
    parser.add_argument("--view", type=float, nargs=2, default=(10.0, -70.0), metavar=("ELEV", "AZIM"))
    parser.add_argument("--up", choices=("y", "z"), default="y", help="the file's up axis")
    parser.add_argument("--gain", type=float, default=1.8, help="exaggeration of the coarse bands")
    parser.add_argument("-o", "--output", default=str(Path(__file__).parent / "filtered.png"))
    args = parser.parse_args()
    mesh = ss.load_mesh(args.mesh)
    dec = ss.decompose(mesh, method=args.method)
    B = dec.n_bands
    fine = np.arange(B) < B // 2
    shapes = [
        (mesh.vertices, "input"),
        (dec.synthesize(np.where(fine, 0.0, 1.0)), "smoothed (fine bands x 0)"),
        (dec.synthesize(np.where(fine, 1.0, args.gain)), f"exaggerated (coarse bands x {args.gain:g})"),
    ]
    fig = plt.figure(figsize=(12, 4.2), dpi=100)
    for i, (V, title) in enumerate(shapes):
        draw(fig.add_subplot(1, 3, i + 1, projection="3d"), V, dec.faces, title, tuple(args.view), args.up)
    save(fig, f"{Path(args.mesh).name}, method {args.method}, {B} bands", args.output)


def save(fig, title: str, output) -> None:
    """Title ``fig``, lay it out, write it to ``output`` and print where."""
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(output)
    print(output)


if __name__ == "__main__":
    main()
