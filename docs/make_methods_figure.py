"""Render the README's comparison: one mesh smoothed and exaggerated by m1, m3 and ntv.

.venv/bin/python docs/make_methods_figure.py [MESH] [-o docs/methods.png]

Each method with its defaults and the page's presets (``smooth``: the finer half of the bands
dropped; ``exaggerate``: the middle bands doubled), as the service returns them (untangled).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import shapespectra as ss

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
    mesh = ss.load_mesh(args.mesh)
    fig = plt.figure(figsize=(12, 8.4), dpi=100)
    for column, method in enumerate(METHODS):
        dec = ss.decompose(mesh, method=method)
        for row, preset in enumerate(PRESETS):
            V = dec.filtered(dec.table.presets()[preset]).vertices
            ax = fig.add_subplot(len(PRESETS), len(METHODS), row * len(METHODS) + column + 1, projection="3d")
            draw(ax, V, dec.faces, f"{method}, {preset}", tuple(args.view), args.up)
        print(f"  {method}", file=sys.stderr, flush=True)
    save(fig, f"{Path(args.mesh).name}: the page's presets, each method with its defaults", args.output)


if __name__ == "__main__":
    main()
