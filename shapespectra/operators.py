"""Discrete operators on a fixed triangle mesh (method.md section 2).

Conventions
-----------
* ``G`` is libigl's per-face gradient, ``(3m, n)``: rows ``d*m + f`` hold component ``d`` of the
  gradient on face ``f``.
* ``K(w) = G^T diag([a*w, a*w, a*w]) G`` is the weighted stiffness, ``(n, n)``, symmetric
  positive semi-definite; ``K(1) = -igl.cotmatrix``. Constants are in its null space.
* The mass matrix is lumped barycentric (a third of each incident face's area per vertex): it
  needs no cotangents, so it stays finite and non-negative on the degenerating shapes of ``m2``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import igl
import numpy as np
import scipy.sparse as sp

from .face_gradients import COMPILED_FACES, compiled_norms2, hat_gradients
from .solver import SPDSolver

_CHUNK = 1 << 16
"""Faces per chunk of the per-face computations that would otherwise make mesh-sized temporaries."""


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Triangle areas.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    (m,) float array
    """
    areas = np.empty(len(F))
    for start in range(0, len(F), _CHUNK):  # in chunks: the temporaries stay small on big meshes
        f = F[start : start + _CHUNK]
        e1 = V[f[:, 1]] - V[f[:, 0]]
        e2 = V[f[:, 2]] - V[f[:, 0]]
        areas[start : start + len(f)] = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    return areas


def lumped_mass(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Diagonal of the lumped barycentric mass matrix, ``(n,)``: a third of the incident area."""
    a = face_areas(V, F)
    return np.bincount(F.ravel(), weights=np.repeat(a / 3.0, 3), minlength=len(V))


def normalization(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and scale that map ``V`` to unit total area with its area centroid at 0.

    Returns
    -------
    center : (3,) float array, the area-weighted centroid of the surface
    scale : float, ``sqrt(total area)``; ``V_norm = (V - center) / scale``
    """
    a = face_areas(V, F)
    area = float(a.sum())
    centroids = V[F].mean(axis=1)
    center = (a[:, None] * centroids).sum(axis=0) / area
    return center, float(np.sqrt(area))


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals, ``(n, 3)`` (libigl)."""
    N = igl.per_vertex_normals(V, F, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA)
    return np.nan_to_num(N)


def gradient(V: np.ndarray, F: np.ndarray) -> sp.csr_matrix:
    """libigl's gradient ``G``, ``(3m, n)``, as CSR for fast products ``G @ u``."""
    return igl.grad(V, F).tocsr()


def face_gradient_norms2(G: sp.csr_matrix, u: np.ndarray) -> np.ndarray:
    """Squared gradient norms per face and channel.

    Parameters
    ----------
    G : (3m, n) sparse gradient
    u : (n, C) per-vertex functions

    Returns
    -------
    (m, C) float array: ``|grad u_c|^2`` on each face
    """
    g = G @ u
    m = G.shape[0] // 3
    g = g.reshape(3, m, -1)
    return np.einsum("dmc,dmc->mc", g, g)


class StiffnessAssembler:
    """Assembles ``M + dt K(w)`` into one fixed upper-triangular CSR pattern.

    The pattern (every mesh edge once, plus the diagonal) is computed once; each call scatters
    the per-face local matrices ``w_f a_f G_f^T G_f`` into it with one ``bincount``, so a flow step
    does no sparse matrix product.

    Parameters
    ----------
    hat : (m, 3, 3) the hat gradients of the fixed metric (:func:`.face_gradients.hat_gradients`)
    F : (m, 3) faces
    areas : (m,) face areas of the fixed metric
    n : number of vertices
    """

    def __init__(self, hat: np.ndarray, F: np.ndarray, areas: np.ndarray, n: int):
        m = len(F)
        local_k = areas[:, None, None] * np.einsum("fid,fjd->fij", hat, hat)

        rows = np.repeat(F, 3, axis=1).ravel()  # F[f, i] for (i, j) in row-major order
        cols = np.tile(F, (1, 3)).ravel()  # F[f, j]
        upper = rows <= cols
        keys = np.concatenate([rows[upper] * n + cols[upper], np.arange(n) * (n + 1)])
        unique_keys, inverse = np.unique(keys, return_inverse=True)
        self.n = n
        self.indices = (unique_keys % n).astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(unique_keys // n, minlength=n))]).astype(
            np.int32
        )
        self.nnz = len(unique_keys)
        self._upper = upper.reshape(m, 9)
        self._local_k = local_k.reshape(m, 9)[self._upper]
        self._face_of_entry = np.nonzero(self._upper)[0]
        self._entry_slot = inverse[: upper.sum()]
        self.diagonal_slot = inverse[upper.sum() :]

    def stiffness_data(self, w: np.ndarray) -> np.ndarray:
        """Data array of ``K(w)`` in the fixed pattern, for per-face weights ``w`` ``(m,)``."""
        return np.bincount(
            self._entry_slot, weights=self._local_k * w[self._face_of_entry], minlength=self.nnz
        )

    def system_data(self, mass: np.ndarray, dt: float, w: np.ndarray) -> np.ndarray:
        """Data array of ``diag(mass) + dt K(w)`` in the fixed pattern."""
        data = dt * self.stiffness_data(w)
        data[self.diagonal_slot] += mass
        return data

    def upper_matrix(self, data: np.ndarray) -> sp.csr_matrix:
        """The upper triangle as a CSR matrix, ``(n, n)``."""
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))

    def full_matrix(self, data: np.ndarray) -> sp.csr_matrix:
        """The whole symmetric matrix, ``(n, n)``."""
        U = self.upper_matrix(data)
        return (U + U.T - sp.diags(U.diagonal())).tocsr()


@dataclass
class Geometry:
    """A mesh in normalised units with the operators of its fixed metric (method.md section 2).

    Attributes
    ----------
    V : (n, 3) normalised vertices (area-weighted centroid 0, total area 1)
    F : (m, 3) faces
    center : (3,), scale : float -- ``V_input = center + scale * V``
    areas : (m,) face areas; mass : (n,) lumped mass
    G : (3m, n) gradient; hat : (m, 3, 3) hat gradients; assembler : the fixed pattern of
    ``M + dt K(w)`` (each built when first used: the linear baseline needs none, large meshes no G)
    """

    V: np.ndarray
    F: np.ndarray
    center: np.ndarray
    scale: float
    areas: np.ndarray
    mass: np.ndarray

    @classmethod
    def from_mesh(cls, vertices: np.ndarray, faces: np.ndarray) -> Geometry:
        """Normalise ``vertices`` ``(n, 3)`` and build the operators of the mesh with ``faces`` ``(m, 3)``."""
        V0 = np.asarray(vertices, dtype=np.float64)
        F = np.ascontiguousarray(faces, dtype=np.int64)
        center, scale = normalization(V0, F)
        V = (V0 - center) / scale
        return cls(V, F, center, scale, face_areas(V, F), lumped_mass(V, F))

    @cached_property
    def G(self) -> sp.csr_matrix:
        """The gradient ``(3m, n)`` of the fixed metric."""
        return gradient(self.V, self.F)

    @cached_property
    def hat(self) -> np.ndarray:
        """``(m, 3, 3)`` the hat gradients of the fixed metric (:mod:`.face_gradients`)."""
        return hat_gradients(self.V, self.F)

    @cached_property
    def assembler(self) -> StiffnessAssembler:
        """The fixed pattern of ``M + dt K(w)``."""
        return StiffnessAssembler(self.hat, self.F, self.areas, self.n)

    def face_gradient_norms2(self, u: np.ndarray) -> np.ndarray:
        """``|grad u_c|^2`` per face and channel ``(m, C)`` of ``u`` ``(n, C)`` on the fixed metric:
        ``G @ u`` on small meshes, the compiled loop on large ones (:mod:`.face_gradients`)."""
        if len(self.F) >= COMPILED_FACES:
            return compiled_norms2(self.hat, self.F, u)
        return face_gradient_norms2(self.G, u)

    def cotangent_stiffness(self) -> sp.csc_matrix:
        """``K(1)`` ``(n, n)``, the cotangent Laplacian (libigl's, negated: positive semi-definite),
        equal to the assembler's ``K(1)`` to rounding but without building the pattern."""
        return (-igl.cotmatrix(self.V, self.F)).tocsc()

    @property
    def n(self) -> int:
        return len(self.V)

    def solver(self, backend: SPDSolver | str | None = None) -> SPDSolver:
        """A solver for this mesh's fixed pattern (``backend`` may already be one: it is returned)."""
        if isinstance(backend, SPDSolver):
            return backend
        return SPDSolver(self.assembler.indptr, self.assembler.indices, self.n, backend)

    def stiffness(self, w: np.ndarray) -> sp.csr_matrix:
        """The whole weighted stiffness ``K(w)`` ``(n, n)`` for per-face weights ``w`` ``(m,)``."""
        return self.assembler.full_matrix(self.assembler.stiffness_data(w))

    @cached_property
    def components(self) -> tuple[int, np.ndarray]:
        """The connected components: their number and each vertex's component ``(n,)``."""
        from scipy.sparse.csgraph import connected_components

        F = self.F
        edges = sp.coo_matrix((np.ones(F.size), (F.ravel(), F[:, [1, 2, 0]].ravel())), shape=(self.n, self.n))
        count, label = connected_components(edges, directed=False)
        return int(count), label

    def keep_component_means(self, mass: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """``after`` ``(n, C)`` moved per component so its ``mass``-weighted mean is that of ``before``.

        Every step ``(M + dt K(w)) u' = M u`` keeps each component's ``M``-weighted mean, since
        ``K(w)`` has every component's constant in its null space. Where a component has all but
        collapsed (``M`` a millionth of a millionth of ``dt K``) the factorisation leaves that
        mean to rounding, and the component drifts off by the size of the whole shape: this puts
        it back, exactly, and changes nothing else. ``after`` is changed in place and returned.
        """
        count, label = self.components
        if count == 1:  # most meshes: one weighted sum per column
            total = mass.sum()
            if total > 0:
                after += (mass @ (before - after)) / total
            return after
        weight = np.bincount(label, weights=mass, minlength=count)
        if not np.all(weight > 0):
            return after
        for c in range(after.shape[1]):
            drift = np.bincount(label, weights=mass * (before[:, c] - after[:, c]), minlength=count)
            after[:, c] += (drift / weight)[label]
        return after
