"""How a filtered shape moved: spikes, the failure a filter must not have.

A filter that exaggerates detail moves neighbouring vertices by similar amounts: a vertex that
moves far more than the vertices around it is a needle, grown by the operators and not by the
shape. :func:`ring_excess` measures that, in mean edge lengths of the input, and
:func:`count_spikes` counts the vertices past a limit (the tests and the bench's "real meshes"
table use 5).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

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
