"""How a filtered shape moved: spikes and folds, the failures a filter must not have.

A filter that exaggerates detail moves neighbouring vertices by similar amounts: a vertex that
moves far more than the vertices around it is a needle, grown by the operators and not by the
shape. :func:`ring_excess` measures that, in mean edge lengths of the input, and
:func:`count_spikes` counts the vertices past a limit (the tests and the bench's "real meshes"
table use 5).

A filter that smooths moves the surface, not the way it is cut into triangles: a face whose
normal turned more than 90 degrees from the input's (:func:`flipped_faces`) or two neighbouring
faces more than 120 degrees apart (:func:`sharp_edges`, a fold shown as a dark crease) are
tangles of the triangulation.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .face_kernels import face_normals

SPIKE_LIMIT = 5.0
"""A vertex is a spike when it moves more than this many mean edge lengths beyond the median
move of its 1-ring."""


def ring_excess(before: np.ndarray, after: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each vertex's move beyond the median move of its 1-ring, in mean edge lengths of ``before``.

    Parameters
    ----------
    before, after : (n, 3) float arrays, the same vertices before and after a filter
    faces : (m, 3) int array

    Returns
    -------
    (n,) float array; negative where a vertex moved less than its neighbours
    """
    n = len(before)
    move = np.linalg.norm(after - before, axis=1)
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    mean_edge = float(np.linalg.norm(before[edges[:, 0]] - before[edges[:, 1]], axis=1).mean())
    ring = sp.csr_matrix((np.ones(2 * len(edges)), (edges.T.ravel(), edges[:, ::-1].T.ravel())), shape=(n, n))
    ring.sum_duplicates()
    counts = np.diff(ring.indptr)
    rows = np.repeat(np.arange(n), counts)
    order = np.lexsort((move[ring.indices], rows))  # by vertex, then by the neighbour's move
    moves = move[ring.indices][order]
    lower = ring.indptr[:-1] + np.maximum(counts - 1, 0) // 2
    upper = ring.indptr[:-1] + counts // 2
    has_ring = counts > 0
    median = np.zeros(n)
    median[has_ring] = (moves[lower[has_ring]] + moves[np.minimum(upper, len(moves) - 1)[has_ring]]) / 2
    return (move - median) / mean_edge


def count_spikes(before: np.ndarray, after: np.ndarray, faces: np.ndarray, limit: float = SPIKE_LIMIT) -> int:
    """How many vertices move more than ``limit`` mean edge lengths beyond their 1-ring's median."""
    return int((ring_excess(before, after, faces) > limit).sum())


FOLD_DEGREES = 120.0
"""Two faces sharing an edge are a sharp fold when their normals are more than this far apart."""


def flipped_faces(before: np.ndarray, after: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(m,)`` bool: faces whose normal in ``after`` turned more than 90 degrees from ``before``'s
    (or lost its area), among those with an area in ``before``.

    Parameters
    ----------
    before, after : (n, 3) float arrays, the same vertices before and after a filter
    faces : (m, 3) int array
    """
    n0, n1 = face_normals(before, faces), face_normals(after, faces)
    had_area = np.einsum("ij,ij->i", n0, n0) > 0
    return had_area & (np.einsum("ij,ij->i", n0, n1) <= 0)


def face_pairs(faces: np.ndarray) -> np.ndarray:
    """``(e, 2)`` int: the two faces of each edge that has exactly two (boundary and non-manifold
    edges have no pair)."""
    return edge_pairs(faces) // 3


def edge_pairs(faces: np.ndarray) -> np.ndarray:
    """``(e, 2)`` int: :func:`face_pairs` as the two faces' sides, ``3 f + k`` for face ``f``'s
    edge from its corner ``k`` to the next."""
    m = len(faces)
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1).astype(np.int64)
    keys = edges[:, 0] * (int(faces.max(initial=0)) + 1) + edges[:, 1]
    order = np.argsort(keys, kind="stable")
    keys = keys[order]
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    counts = np.diff(np.r_[starts, len(keys)])
    two = starts[counts == 2]
    return order[np.stack([two, two + 1], axis=1)].reshape(-1, 2) if m else np.zeros((0, 2), np.int64)


def sharp_edges(
    V: np.ndarray, faces: np.ndarray, pairs: np.ndarray | None = None, degrees: float = FOLD_DEGREES
) -> np.ndarray:
    """``(e,)`` bool over :func:`face_pairs`: the edges whose two faces' normals are more than
    ``degrees`` apart (faces without area count as apart from nothing)."""
    pairs = face_pairs(faces) if pairs is None else pairs
    return normals_apart(face_normals(V, faces), pairs, degrees)


def normals_apart(normals: np.ndarray, pairs: np.ndarray, degrees: float = FOLD_DEGREES) -> np.ndarray:
    """``(e,)`` bool: the face pairs ``(e, 2)`` whose ``normals`` ``(m, 3)`` are more than
    ``degrees`` apart (a face without area is apart from nothing)."""
    a, b = normals[pairs[:, 0]], normals[pairs[:, 1]]
    cos = np.cos(np.radians(degrees))
    return np.einsum("ij,ij->i", a, b) < cos * np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)


def fold_counts(before: np.ndarray, after: np.ndarray, faces: np.ndarray) -> dict[str, int]:
    """``{"flipped": ..., "sharp": ..., "sharp_before": ...}``: the faces of ``after`` flipped from
    ``before``, and the sharp folds (:func:`sharp_edges`) of each."""
    pairs = face_pairs(faces)
    return {
        "flipped": int(flipped_faces(before, after, faces).sum()),
        "sharp": int(sharp_edges(after, faces, pairs).sum()),
        "sharp_before": int(sharp_edges(before, faces, pairs).sum()),
    }
