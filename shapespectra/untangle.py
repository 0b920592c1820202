"""Untangling a filtered shape: where a filter turns faces over, those faces are mended in place.

A face is **tangled** when its normal in the filtered shape ``V`` turned more than 90 degrees from
its normal in the input (or lost its area): the diagnostics' :func:`~shapespectra.diagnostics.flipped_faces`,
the input's own folded slivers included (a filter must not turn a face over, whatever it was).

Where do they come from? Mostly from what the filter removes. The Smooth preset drops every scale
below about 1e-3 of the normalised time, and by then the TV flows have collapsed a body's
fingers, toes, ears and the rims of its eye sockets to curves and sheets: the faces of a flattened
ear's rim lie back-to-front on the head, a finger's tip is a crumpled point. The surface turned
there, not only its triangulation. Exaggeration turns the slivers of a sharp rim (an eyelid)
through each other.

:meth:`Untangler.untangle` moves only the vertices around the tangled faces, each as little as
mends them, and leaves every other vertex where the filter put it. Around the tangled faces a
patch of vertices is free (their 1-ring, wider in later rounds for what is still tangled); its
rim keeps the filter's positions. In the patch, a **local-global** iteration (as ARAP's):

* local: each face's deformation gradient ``J`` (the map from its input triangle to its filtered
  one) is read in the input face's plane as a 2 x 2 matrix ``M``; a face whose ``det M`` (its
  area projected on the input plane, relative to the input's) is below :data:`MIN_AREA` gets as
  its target the similarity nearest ``M`` (the rotation of ``M``'s conformal part, scaled to at
  least ``sqrt(MIN_AREA)``): turned back, with some area, and well shaped. Every other face's
  target is its own gradient.
* global: the patch's positions that fit those targets best, ``K_PP X_P = G^T A J* - K_PR X_R``
  (the cotangent stiffness of the input, the rim ``R`` fixed), one factorisation per patch.

The iteration stops once no face inside the patch has less than a tenth of that area (a thin
face the filter made stays thin; only one that is turned over, or all but, must change; one on
the rim waits for the next round's wider patch). The result is
checked in ``V``'s type (float32 for the service's GLB), so when ``faces_left`` is 0 the shape
returned has no tangled face. A shape with no tangled face comes back as it came (an all-pass
filter still returns the input).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .face_kernels import face_normals, hat_gradients, local_stiffness, scatter, upper_pattern

DEFAULT_UNTANGLE = True
"""Whether a filter's output is untangled when a request does not say (the service, the command
line and :meth:`~shapespectra.decomposition.Decomposition.filtered`)."""
MIN_AREA = 0.02
"""A face of a patch whose area, projected on its input plane, is below this share of its
input area is given a target: the nearest similarity, at least this area."""
ROUNDS = 8
"""Patches at most: round ``r`` (from 1) frees the vertices of the faces still tangled and ``r``
rings around them."""
ITERATIONS = 100
"""Local-global iterations at most in one patch."""


@dataclass
class Untangled:
    """What :meth:`Untangler.untangle` did.

    Attributes
    ----------
    vertices : (n, 3) the untangled shape (the array given when nothing was tangled)
    faces_found : faces tangled in the filtered shape
    faces_left : faces still tangled afterwards
    vertices_moved : vertices untangling moved
    """

    vertices: np.ndarray
    faces_found: int = 0
    faces_left: int = 0
    vertices_moved: int = 0

    def summary(self) -> dict[str, int]:
        return {
            "faces_found": self.faces_found,
            "faces_left": self.faces_left,
            "vertices_moved": self.vertices_moved,
        }


class Untangler:
    """Untangles shapes filtered from one input.

    Parameters
    ----------
    reference : (n, 3) the input's vertices (the all-pass shape)
    faces : (m, 3) int
    """

    def __init__(self, reference: np.ndarray, faces: np.ndarray):
        self.reference = np.ascontiguousarray(reference, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        V, F = self.reference, self.faces
        n, m = len(V), len(F)
        self.n = n
        normals = face_normals(V, F)
        length = np.linalg.norm(normals, axis=1)
        self._has_area = length > 0
        self._normals = np.divide(
            normals, length[:, None], out=np.zeros_like(normals), where=length[:, None] > 0
        )
        # each face's plane: an orthonormal pair (t1, t2), t1 x t2 its unit normal
        t1 = V[F[:, 1]] - V[F[:, 0]]
        t1 /= np.maximum(np.linalg.norm(t1, axis=1), 1e-300)[:, None]
        self._plane = np.ascontiguousarray(np.stack([t1, np.cross(self._normals, t1)], axis=1))  # (m, 2, 3)
        self._hat = hat_gradients(V, F)  # (m, 3 corners, 3)
        self._areas = 0.5 * length
        indptr, indices, slots, diagonal = upper_pattern(F, n)
        upper = sp.csr_matrix(
            (
                scatter(slots, local_stiffness(self._hat, self._areas), np.ones(m), len(indices)),
                indices,
                indptr,
            ),
            shape=(n, n),
        )
        self._stiffness = (upper + sp.triu(upper, 1).T).tocsr()  # K(1), the input's cotangent stiffness
        edges = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))
        self._adjacency = ((edges + edges.T) > 0).astype(np.int8).tocsr()
        self._incidence = sp.csr_matrix(
            (np.ones(3 * m, np.int8), (F.ravel(), np.repeat(np.arange(m), 3))), shape=(n, m)
        )

    @property
    def nbytes(self) -> int:
        """Memory held (the reference, its faces, their planes and gradients, the stiffness and
        the adjacency)."""
        arrays = [
            self.reference,
            self.faces,
            self._has_area,
            self._normals,
            self._plane,
            self._hat,
            self._areas,
        ]
        matrices = [self._stiffness, self._adjacency, self._incidence]
        return sum(a.nbytes for a in arrays) + sum(
            M.data.nbytes + M.indices.nbytes + M.indptr.nbytes for M in matrices
        )

    def tangled_faces(self, V: np.ndarray) -> np.ndarray:
        """``(m,)`` bool: the faces of ``V`` ``(n, 3)`` turned more than 90 degrees from the input's
        (or without area), computed in ``V``'s type, as :meth:`untangle` finds them."""
        normals = face_normals(np.asarray(V), self.faces)
        return self._has_area & (np.einsum("ij,ij->i", normals, self._normals) <= 0)

    def untangle(self, V: np.ndarray) -> Untangled:
        """``V`` ``(n, 3)``, a filtered shape of the reference, with its tangled faces mended (see the
        module docstring); ``V`` itself when nothing is tangled. Positions come back in ``V``'s type."""
        V = np.asarray(V)
        tangled = self.tangled_faces(V)
        found = int(tangled.sum())
        if not found:
            return Untangled(V)
        dtype = V.dtype if V.dtype in (np.float32, np.float64) else np.float64
        X = V.astype(np.float64)
        out = V
        for rings in range(1, ROUNDS + 1):
            free = np.zeros(self.n, dtype=bool)
            free[self.faces[tangled].ravel()] = True
            for _ in range(rings):
                free |= (self._adjacency @ free) > 0
            self._mend(X, np.flatnonzero(free))
            out = X.astype(dtype)
            tangled = self.tangled_faces(out)
            if not tangled.any():
                break
        moved = int(np.any(out != V, axis=1).sum())
        return Untangled(out, found, int(tangled.sum()), moved)

    def _mend(self, X: np.ndarray, free: np.ndarray) -> None:
        """The local-global iteration on the patch of ``free`` vertices ``(k,)``, ``X`` ``(n, 3)``
        changed in place (its rim and everything else as they are)."""
        from .solver import SPDSolver

        is_free = np.zeros(self.n, dtype=bool)
        is_free[free] = True
        corners_free = self._incidence.T @ is_free.astype(np.int8)
        faces = np.flatnonzero((corners_free > 0) & self._has_area)
        inner = corners_free[faces] == 3  # (a face on the rim cannot be mended here: the next round)
        K = self._stiffness[free][:, free]
        # a little of each vertex's own stiffness on the diagonal: a patch that is a whole part
        # of the mesh (no rim) is definite too, and stays where it is on average
        diagonal = 1e-9 * np.maximum(K.diagonal(), 1e-300)
        upper = sp.triu(K + sp.diags(diagonal), format="csr")
        upper.sort_indices()
        rim = np.where(is_free[:, None], 0.0, X)
        with SPDSolver(upper.indptr, upper.indices, len(free)) as solver:
            solver.factor(upper.data)
            fixed = self._stiffness[free] @ rim
            rhs = np.zeros((self.n, 3))
            for _ in range(ITERATIONS):
                rhs[free] = 0.0
                short = _kernels()[0](
                    X,
                    self.faces,
                    faces,
                    inner,
                    self._hat,
                    self._plane,
                    self._normals,
                    self._areas,
                    MIN_AREA,
                    rhs,
                )
                if short == 0:
                    break
                X[free] = solver.solve(rhs[free] - fixed + diagonal[:, None] * X[free])


def untangled(
    V: np.ndarray, gains: np.ndarray, untangler: Callable[[], Untangler], wanted: bool = DEFAULT_UNTANGLE
) -> Untangled:
    """The rule for every filter's output: ``V`` ``(n, 3)``, filtered with ``gains`` ``(B,)``,
    untangled by ``untangler()`` when ``wanted``, and never for an all-pass filter (every gain 1),
    which returns the input as it is."""
    if not wanted or np.all(np.asarray(gains) == 1.0):
        return Untangled(V)
    return untangler().untangle(V)


# -- the local step, compiled ---------------------------------------------------------------------


def _targets_py(X, F, faces, inner, hat, plane, normals, areas, min_area, rhs):
    """Each face of ``faces``: its target gradient (its own, or the nearest similarity of at least
    ``min_area`` where its projected area is below that), scattered into ``rhs`` as ``G^T A J*``;
    returns how many of the ``inner`` ones have less than a tenth of ``min_area``."""
    short = 0
    J = np.empty((3, 3))
    for q in range(faces.shape[0]):
        f = faces[q]
        for c in range(3):
            for d in range(3):
                J[c, d] = (
                    X[F[f, 0], c] * hat[f, 0, d] + X[F[f, 1], c] * hat[f, 1, d] + X[F[f, 2], c] * hat[f, 2, d]
                )
        # the images of the face's plane vectors, and their parts in and out of that plane
        ax = J[0, 0] * plane[f, 0, 0] + J[0, 1] * plane[f, 0, 1] + J[0, 2] * plane[f, 0, 2]
        ay = J[1, 0] * plane[f, 0, 0] + J[1, 1] * plane[f, 0, 1] + J[1, 2] * plane[f, 0, 2]
        az = J[2, 0] * plane[f, 0, 0] + J[2, 1] * plane[f, 0, 1] + J[2, 2] * plane[f, 0, 2]
        bx = J[0, 0] * plane[f, 1, 0] + J[0, 1] * plane[f, 1, 1] + J[0, 2] * plane[f, 1, 2]
        by = J[1, 0] * plane[f, 1, 0] + J[1, 1] * plane[f, 1, 1] + J[1, 2] * plane[f, 1, 2]
        bz = J[2, 0] * plane[f, 1, 0] + J[2, 1] * plane[f, 1, 1] + J[2, 2] * plane[f, 1, 2]
        m00 = ax * plane[f, 0, 0] + ay * plane[f, 0, 1] + az * plane[f, 0, 2]
        m10 = ax * plane[f, 1, 0] + ay * plane[f, 1, 1] + az * plane[f, 1, 2]
        m01 = bx * plane[f, 0, 0] + by * plane[f, 0, 1] + bz * plane[f, 0, 2]
        m11 = bx * plane[f, 1, 0] + by * plane[f, 1, 1] + bz * plane[f, 1, 2]
        det = m00 * m11 - m01 * m10
        if det < min_area:
            if det < 0.1 * min_area and inner[q]:
                short += 1
            # the nearest rotation is the conformal part's; the scale the larger of the conformal
            # and anticonformal parts' (the larger singular value's mean with the smaller's size)
            p, s = 0.5 * (m00 + m11), 0.5 * (m10 - m01)
            r, t = 0.5 * (m00 - m11), 0.5 * (m01 + m10)
            conformal, anti = np.sqrt(p * p + s * s), np.sqrt(r * r + t * t)
            scale = max(np.sqrt(min_area), conformal, anti)
            if conformal > 0.0:
                cos, sin = p / conformal, s / conformal
            else:
                cos, sin = 1.0, 0.0
            n0x, n0y, n0z = normals[f, 0], normals[f, 1], normals[f, 2]
            an = ax * n0x + ay * n0y + az * n0z  # (what leaves the plane is kept)
            bn = bx * n0x + by * n0y + bz * n0z
            m00, m10, m01, m11 = scale * cos, scale * sin, -scale * sin, scale * cos
            for c in range(3):
                a = m00 * plane[f, 0, c] + m10 * plane[f, 1, c] + an * normals[f, c]
                b = m01 * plane[f, 0, c] + m11 * plane[f, 1, c] + bn * normals[f, c]
                for d in range(3):
                    J[c, d] = a * plane[f, 0, d] + b * plane[f, 1, d]
        for k in range(3):
            v = F[f, k]
            for c in range(3):
                rhs[v, c] += areas[f] * (
                    J[c, 0] * hat[f, k, 0] + J[c, 1] * hat[f, k, 1] + J[c, 2] * hat[f, k, 2]
                )
    return short


@functools.cache
def _kernels():
    """The local step compiled (or loaded from numba's cache) on first use."""
    from .face_kernels import compile_loop

    return (compile_loop(_targets_py),)


def compile_now() -> None:
    """Compile the kernels (or load them from numba's cache) now rather than in the first filter
    that tangles, for float64 and float32 shapes."""
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    untangler = Untangler(V, F)
    for dtype in (np.float64, np.float32):
        untangler.untangle((V * [1, 1, -1]).astype(dtype))
