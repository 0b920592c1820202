"""Polygons to triangles, for every reader alike.

A reader hands over its faces as they are in the file: an ``(m, k)`` array of polygons of one
size (triangles, Blender's quads), :class:`Ragged` polygons of mixed sizes (an OFF or OBJ of
triangles, quads and n-gons), or triangle strips. :func:`triangulate` makes each polygon of
``k >= 4`` corners a fan of ``k - 2`` triangles around its first corner (as ``trimesh.load``
does), its triangles in the polygon's place and winding; faces of fewer than three corners go.
:func:`strip_triangles` unrolls strips, ``-1`` restarting one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MeshError


@dataclass(frozen=True)
class Ragged:
    """Polygons of varying sizes.

    Attributes
    ----------
    corners : (N,) int64, the corners of every polygon one after the other
    sizes : (m,) int64, how many corners each polygon has (summing to N)
    """

    corners: np.ndarray
    sizes: np.ndarray

    def __len__(self) -> int:
        return len(self.sizes)

    @classmethod
    def of(cls, polygons) -> Ragged:
        """Polygons given as a sequence of index sequences (or an object array of them)."""
        sizes = np.fromiter((len(p) for p in polygons), dtype=np.int64, count=len(polygons))
        parts = [np.asarray(p, dtype=np.int64).ravel() for p in polygons]
        corners = np.concatenate(parts) if parts else np.zeros(0, np.int64)
        return cls(corners, sizes)


FaceList = np.ndarray | Ragged
"""Faces as a reader gives them: ``(m, k)`` polygons of one size, or :class:`Ragged` ones."""


def triangulate(faces: FaceList) -> tuple[np.ndarray, dict[str, int]]:
    """``(t, 3)`` int64 triangles of ``faces``, and what was done: ``polygons_triangulated`` (of
    four corners or more) and ``short_faces_removed`` (of fewer than three)."""
    if not isinstance(faces, Ragged):
        faces = np.asarray(faces)
        if faces.dtype == object or faces.ndim == 1 and faces.size and not np.isscalar(faces[0]):
            faces = Ragged.of(list(faces))
    if isinstance(faces, Ragged):
        return _fans(faces)
    if faces.size == 0:
        return np.zeros((0, 3), np.int64), {"polygons_triangulated": 0, "short_faces_removed": 0}
    if faces.ndim != 2:
        raise MeshError(f"faces must be a list of polygons, got an array of shape {faces.shape}")
    m, k = faces.shape
    if k < 3:
        return np.zeros((0, 3), np.int64), {"polygons_triangulated": 0, "short_faces_removed": m}
    F = _integers(faces)
    if k > 3:
        j = np.arange(1, k - 1)
        F = np.stack([np.repeat(F[:, :1], k - 2, axis=1), F[:, j], F[:, j + 1]], axis=2).reshape(-1, 3)
    return F, {"polygons_triangulated": m if k > 3 else 0, "short_faces_removed": 0}


def _fans(polygons: Ragged) -> tuple[np.ndarray, dict[str, int]]:
    sizes = np.asarray(polygons.sizes, np.int64)
    corners = _integers(np.asarray(polygons.corners))
    if sizes.sum() != len(corners) or np.any(sizes < 0):
        raise MeshError("the polygons' sizes do not add up to their corners")
    starts = np.cumsum(sizes) - sizes
    per_polygon = np.where(sizes >= 3, sizes - 2, 0)
    polygon = np.repeat(np.arange(len(sizes)), per_polygon)
    first = np.cumsum(per_polygon) - per_polygon
    base = starts[polygon]
    j = np.arange(len(polygon)) - first[polygon] + 1
    F = np.stack([corners[base], corners[base + j], corners[base + j + 1]], axis=1)
    return F, {"polygons_triangulated": int((sizes > 3).sum()), "short_faces_removed": int((sizes < 3).sum())}


def strip_triangles(strips: np.ndarray) -> np.ndarray:
    """``(t, 3)`` triangles of triangle strips ``(N,)``: strips one after the other, each ended
    (or the next restarted) by ``-1``; every second triangle of a strip turned to keep the winding."""
    s = _integers(np.asarray(strips).ravel())
    if len(s) < 3:
        return np.zeros((0, 3), np.int64)
    i = np.arange(len(s) - 2)
    whole = (s[:-2] >= 0) & (s[1:-1] >= 0) & (s[2:] >= 0)
    run_start = np.maximum.accumulate(np.where(s < 0, np.arange(len(s)) + 1, 0))[:-2]
    odd = ((i - run_start) % 2).astype(bool)
    a, b, c = s[:-2], s[1:-1], s[2:]
    F = np.stack([np.where(odd, b, a), np.where(odd, a, b), c], axis=1)
    return F[whole]


def _integers(values: np.ndarray) -> np.ndarray:
    """``values`` as integers (as they are when they are: the cleaning makes them int64 once);
    raises :class:`MeshError` for indices that are not whole numbers."""
    if np.issubdtype(values.dtype, np.integer):
        return values
    if values.dtype.kind not in "fb" or not np.all(np.isfinite(values)) or np.any(values != np.round(values)):
        raise MeshError("face indices must be integers")
    return values.astype(np.int64)
