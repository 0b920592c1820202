"""Panels of shapes for the paper's figures: shaded, lit, from fixed views (matplotlib, headless).

A shape is drawn as its triangles projected orthographically along the view, painted back to
front, each shaded by a headlight and a key light from the upper left (Lambert, with an
ambient term): what a reader of the paper sees of a surface. One view is fixed per figure, so
the panels of one figure, and two runs, show the shapes from the same place.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import MissingExtra
from ..plot import PLOT_EXTRA

COLOUR = np.array([0.78, 0.80, 0.84])
"""The surface's albedo: a light grey-blue, as the paper's renderings."""


_Y_UP = {
    0: np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]]),
    1: np.eye(3),
    2: np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
}
"""Rotations (determinant 1: nothing mirrored) that take each axis to y."""


@dataclass(frozen=True)
class View:
    """Where a shape is seen from: ``up`` is the shape's up axis (0, 1, 2); ``azimuth`` turns it
    about that axis and ``elevation`` tilts the view down onto it, in degrees."""

    up: int = 1
    azimuth: float = 0.0
    elevation: float = 10.0

    def rotation(self) -> np.ndarray:
        """``(3, 3)``: shape coordinates to view coordinates (x right, y up, z towards the viewer)."""
        to_y_up = _Y_UP[self.up]
        a, e = np.radians(self.azimuth), np.radians(self.elevation)
        turn = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        tilt = np.array([[1, 0, 0], [0, np.cos(e), -np.sin(e)], [0, np.sin(e), np.cos(e)]])
        return tilt @ turn @ to_y_up


def require_matplotlib() -> None:
    """Raise :class:`~shapespectra.errors.MissingExtra`, naming the extra, without matplotlib."""
    _pyplot()


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:
        raise MissingExtra(f"the paper's figures need matplotlib: {PLOT_EXTRA}") from exc
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure


def projected(V: np.ndarray, view: View) -> np.ndarray:
    """``(n, 3)`` view coordinates of a shape, centred on its vertices' mean."""
    V = np.asarray(V, float)
    return (V - V.mean(axis=0)) @ view.rotation().T


def frame_of(shapes: Sequence[np.ndarray], view: View) -> tuple[float, float, float, float]:
    """The box ``(x0, x1, y0, y1)`` every one of ``shapes`` fits in, seen from ``view``, padded."""
    P = np.concatenate([projected(V, view)[:, :2] for V in shapes])
    low, high = P.min(axis=0), P.max(axis=0)
    pad = 0.04 * (high - low).max()
    return (low[0] - pad, high[0] + pad, low[1] - pad, high[1] + pad)


def draw_shape(ax, V: np.ndarray, F: np.ndarray, view: View, frame: tuple | None = None) -> None:
    """Draw a shape ``(n, 3)``, ``(m, 3)`` on ``ax`` seen from ``view``, in ``frame`` (default
    its own box)."""
    from matplotlib.collections import PolyCollection

    P = projected(V, view)
    tri = P[F]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    facing = normals[:, 2] > 0  # (back faces of a closed surface are hidden behind front ones)
    key = np.array([-0.5, 0.6, 0.62]) / np.linalg.norm([-0.5, 0.6, 0.62])
    light = 0.18 + 0.42 * np.abs(normals[:, 2]) + 0.5 * np.clip(normals @ key, 0, None)
    order = np.argsort(tri[:, :, 2].mean(axis=1))
    order = order[facing[order]]
    colours = np.clip(light[order, None] * COLOUR, 0, 1)
    ax.add_collection(
        PolyCollection(tri[order, :, :2], facecolors=colours, edgecolors=colours, linewidths=0.1)
    )
    frame = frame or frame_of([V], view)
    ax.set_xlim(frame[0], frame[1])
    ax.set_ylim(frame[2], frame[3])
    ax.set_aspect("equal")
    ax.axis("off")


def panels(
    shapes: Sequence[tuple[str, np.ndarray]],
    faces: np.ndarray | Sequence[np.ndarray],
    view: View,
    path: str | os.PathLike,
    title: str | None = None,
    share_frame: bool = True,
    height: float = 3.4,
    columns: int | None = None,
) -> None:
    """Write a row of panels, one per ``(caption, vertices)``, as a PNG at ``path``.

    Parameters
    ----------
    shapes : captions and vertices ``(n, 3)``
    faces : ``(m, 3)``, shared, or one per shape
    view : where every panel is seen from
    share_frame : one scale for every panel (a box they all fit in), else each its own
    columns : panels a row (default all in one row)
    """
    Figure = _pyplot()
    columns = columns or len(shapes)
    rows = -(-len(shapes) // columns)
    fig = Figure(figsize=(height * 0.8 * columns, (height + 0.4) * rows), dpi=150)
    frame = frame_of([V for _, V in shapes], view) if share_frame else None
    for i, (caption, V) in enumerate(shapes):
        ax = fig.add_subplot(rows, columns, i + 1)
        draw_shape(ax, V, faces if isinstance(faces, np.ndarray) else faces[i], view, frame)
        ax.set_title(caption, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
