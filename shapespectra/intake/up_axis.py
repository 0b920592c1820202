"""Which way is up: a guess for viewers, from the format's convention or a flat base."""

from __future__ import annotations

import numpy as np

from ..formats import FORMATS

FLAT_BASE_SHARE = 0.02
"""A flat base: faces facing straight down (within 2.5 degrees) of at least this share of the area."""


def guess_up_axis(V: np.ndarray, F: np.ndarray, format: str | None = None) -> str:
    """The axis that is most likely up for a viewer, ``"y"`` or ``"z"``.

    glTF is Y-up by its specification (its format's ``y_up``). Other files follow no rule: scans (busts, statues on a
    cut base) are often Z-up, models from modelling tools Y-up. A mesh with a flat base facing
    -Z (faces within 2.5 degrees of straight down covering :data:`FLAT_BASE_SHARE` of the area,
    more than face -Y) is taken as Z-up, any other as Y-up.

    Parameters
    ----------
    V : (n, 3) vertices; F : (m, 3) faces; format : the file's format (``"glb"``, ``"obj"``, ...)
    """
    if format in FORMATS and FORMATS[format].y_up:
        return "y"
    normals = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    areas = np.linalg.norm(normals, axis=1)
    total = areas.sum()
    if not total > 0:
        return "y"
    facing = normals / np.maximum(areas, np.finfo(float).tiny)[:, None]
    down_z = areas[facing[:, 2] < -0.999].sum() / total
    down_y = areas[facing[:, 1] < -0.999].sum() / total
    return "z" if down_z >= FLAT_BASE_SHARE and down_z > down_y else "y"
