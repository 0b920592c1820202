"""``ntv``: spectral TV of the face normals (Fumero, Moeller & Rodola, "Nonlinear spectral geometry
processing via the TV transform", ACM TOG 39(6), 2020; section 2.4 of Brokman & Gilboa).

Not a flow of the coordinates: the field of unit face normals ``f`` ``(m, 3)`` is decomposed by an
inverse-scale-space (Bregman) iteration, from coarse to fine. With ``v_0 = 0``, for
``k = 1..K``::

    u_k = argmin_u  TV(u) + 1/(2 alpha_k) sum_f a_f |u_f - (f_f + v_{k-1,f})|^2
    v_k = (f + v_{k-1} - u_k) alpha_{k+1} / alpha_k

with ``TV(u) = sum_e l_e |u_i - u_j|`` over the interior edges ``e`` between faces ``i`` and
``j`` (``l_e`` the edge's length, Euclidean norm over the three channels, so the decomposition
commutes with rotations), ``a_f`` the face areas and ``alpha_k`` shrinking (``schedule``).
``(f + v_{k-1} - u_k) / alpha_k`` is the subgradient of TV at ``u_k``; ``v_k`` carries it to the
next step's alpha (with a constant alpha this is the plain Bregman update ``v += f - u``).

Each inner problem is convex (no unit-length constraint: Fumero et al. project their iterates onto
the sphere, which makes it non-convex; docs/method.md lists what differs from their code) and is
solved on its dual, ``max_{|y_e| <= l_e} <D g, y> - alpha/2 sum_f |(D^T y)_f|^2 / a_f``, whose
solution gives ``u = g - alpha A^-1 D^T y``, by accelerated projected gradient (FISTA) with a
step per edge (the Jacobi bound of ``D A^-1 D^T``) and adaptive restart. Its primal-dual gap is a
sum over edges, ``sum_e l_e |(D u)_e| - y_e . (D u)_e >= 0``, and bounds the error: ``u``'s
area-weighted RMS distance from the exact solution is at most ``sqrt(2 alpha gap / sum_f a_f)``.
An inner problem stops when that bound is below ``tol`` or after ``iterations``; the next starts
from its dual (a warm start).

The components are the differences of successive solutions, ``phi_k = u_k - u_{k-1}`` with
``u_0 = 0``, and the remainder ``R = f - u_K`` is what is finer than the last one:
``sum_k phi_k + R = f`` to rounding, whatever the inner solver did. Component ``k`` sits at the
scale ``t_k = 1 / sum_{j <= k} 1 / alpha_j`` (the inverse of the inverse scale space's time, a
length in normalised units); the bands are ordered by ``t``, fine detail first, as every method's,
and the remainder is band 0, under a gain like the others (as lb's unspanned remainder: a smoothing
filter must reach the finest detail), at half the finest scale. The residual is zero.

Synthesis is not affine in the gains: the filtered normals ``N = sum_b g_b band_b`` become a
shape by a screened Poisson reconstruction (:class:`NormalReconstruction`),
``min_V sum_f a_f |grad V - W_f|^2 + eps sum_v m_v |V - V0|^2`` where ``W_f = grad V0 (I - N_f N_f^T)``
maps the face's plane into the plane orthogonal to ``N_f`` (each coordinate's gradient loses its
part along ``N_f``: a face asked to tilt tilts). Its matrix ``K(1) + eps M`` does not depend on
the gains: it is factorised once per decomposition, and each re-filter is one solve. The all-pass
normals are ``V0``'s own, orthogonal to its faces' planes, so all-pass returns ``V0`` to the
solve's precision.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
from pydantic import BaseModel, ConfigDict, Field

from ..errors import ParameterError
from ..face_kernels import compiled_for, face_normals
from ..operators import Geometry
from ..params import MAX_BANDS, limited
from ..spectral import SpectralBands, band_assignment
from . import Method, register

MAX_COMPONENTS = 256
"""The library's largest number of components."""

NUMPY_SECONDS_PER_FACE_ITERATION = 6e-8
"""What one inner iteration costs the NumPy loop per face (0.4-0.6 ms on bob's 10,688 faces, 3.5-5 times
the compiled loop's): an upper bound of its work, with every problem at the cap."""

CHECK_EVERY = 10
"""Inner iterations between two convergence checks."""

FASTMATH = {"contract", "reassoc", "nsz", "arcp"}
"""The compiled loop's floating-point freedoms: fused multiply-adds and reordered sums (about a
quarter off an iteration on nefertiti), not the no-NaN and no-infinity assumptions (its tests of
sizes stay as written)."""


class NTVParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    alpha: float = Field(
        0.05,
        gt=0,
        le=10,
        description="the first (coarsest) scale alpha_1, a length in normalised units (unit total area); "
        "the first solution of a unit-area sphere is (1 - 2 alpha / r) times its normals, r = 0.28",
    )
    components: int = Field(
        16,
        ge=2,
        le=MAX_COMPONENTS,
        description="how many Bregman steps, each one spectral component, are taken",
        json_schema_extra=limited("bands"),  # (each component is a band, unless bands groups them)
    )
    shrink: float = Field(
        0.75, gt=0, le=1, description="the factor alpha shrinks by at each step (schedule 'geometric')"
    )
    schedule: Literal["geometric", "constant"] = Field(
        "geometric",
        description="how alpha changes between steps: shrinks by 'shrink' (geometric), or stays "
        "(constant: the plain Bregman iteration)",
    )
    iterations: int = Field(
        2000,
        ge=1,
        le=100000,
        description="the most iterations of one inner problem (accelerated gradient on its dual)",
    )
    tol: float = Field(
        1e-4,
        ge=0,
        le=1,
        description="an inner problem stops when its duality gap bounds the area-weighted RMS error "
        "of its solution below this (in units of the normals' length)",
    )
    screening: float = Field(
        1e-3,
        gt=0,
        le=100,
        description="the screening eps of the Poisson reconstruction (eps |V - V0|^2): larger keeps the "
        "filtered shape closer to the input",
    )
    bands: int | None = Field(
        None,
        ge=1,
        le=MAX_BANDS,
        description="how many contiguous bands the components are grouped into (default: one per component)",
        json_schema_extra=limited("bands"),
    )


# -- the face-adjacency operator -------------------------------------------------------------


@dataclass
class FaceGraph:
    """The faces' difference operator ``D`` ``(E, m)``, ``(D u)_e = u_i - u_j``, over interior edges.

    Attributes
    ----------
    first, second : (E,) int64, the two faces ``i``, ``j`` of each edge (a non-manifold edge joins
        its faces in a chain)
    lengths : (E,) the edge lengths (the TV weights)
    edge_ptr, edge_of, sign_of : the CSR rows of ``D^T``: face ``f``'s edges
        ``edge_of[edge_ptr[f]:edge_ptr[f + 1]]`` with their signs ``sign_of`` (+1 or -1)
    norm2 : an upper bound of ``|D|^2``, twice the largest face degree
    """

    first: np.ndarray
    second: np.ndarray
    lengths: np.ndarray
    edge_ptr: np.ndarray
    edge_of: np.ndarray
    sign_of: np.ndarray
    norm2: float

    @classmethod
    def of(cls, V: np.ndarray, F: np.ndarray) -> FaceGraph:
        """The graph of ``F`` ``(m, 3)`` with edge lengths from ``V`` ``(n, 3)``."""
        m, n = len(F), len(V)
        p = F.ravel()
        q = F[:, [1, 2, 0]].ravel()
        keys = np.minimum(p, q) * n + np.maximum(p, q)
        faces = np.repeat(np.arange(m), 3)
        order = np.argsort(keys, kind="stable")
        keys, faces = keys[order], faces[order]
        chained = keys[1:] == keys[:-1]  # consecutive half-edges of one edge: a pair of faces
        first, second = faces[:-1][chained], faces[1:][chained]
        ends = keys[:-1][chained]
        # edges in the order of their faces: the loops over them read the faces' rows nearly in
        # order (about 1.5 times as fast on nefertiti as in the order of their vertices)
        by_face = np.lexsort((second, first))
        first, second, ends = first[by_face], second[by_face], ends[by_face]
        lengths = np.linalg.norm(V[ends // n] - V[ends % n], axis=1)
        D = difference_matrix(first, second, m)
        DT = D.T.tocsr()
        DT.sort_indices()
        degree = np.diff(DT.indptr)
        return cls(
            first=first.astype(np.int64),
            second=second.astype(np.int64),
            lengths=lengths,
            edge_ptr=DT.indptr.astype(np.int64),
            edge_of=DT.indices.astype(np.int64),
            sign_of=DT.data.astype(np.float64),
            norm2=float(2 * max(int(degree.max(initial=0)), 1)),
        )

    def matrix(self) -> sp.csr_matrix:
        """``D`` ``(E, m)`` as a sparse matrix."""
        return difference_matrix(self.first, self.second, len(self.edge_ptr) - 1)


def difference_matrix(first: np.ndarray, second: np.ndarray, m: int) -> sp.csr_matrix:
    """``D`` ``(E, m)``: +1 at ``(e, first[e])``, -1 at ``(e, second[e])``."""
    E = len(first)
    rows = np.tile(np.arange(E), 2)
    signs = np.concatenate([np.ones(E), -np.ones(E)])
    return sp.csr_matrix((signs, (rows, np.concatenate([first, second]))), shape=(E, m))


def unit_face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m, 3)`` unit face normals (zero on a face without area)."""
    N = face_normals(V, F)
    length = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, length, out=np.zeros_like(N), where=length > 0)


# -- the inner problem: accelerated projected gradient on its dual -----------------------------


@dataclass
class DualState:
    """One mesh's inner-problem state, carried from one problem to the next (a warm start).

    Attributes
    ----------
    y : (E, 3) the dual field on the interior edges, ``|y_e| <= l_e``
    z : (E, 3) its extrapolation (scratch); u : (m, 3) the primal solution ``u(y)``
    """

    y: np.ndarray
    z: np.ndarray
    u: np.ndarray


def _face_step_py(edge_ptr, edge_of, sign_of, areas, g, alpha, y, u):
    """``u = g - alpha A^-1 D^T y`` ``(m, 3)``: the primal solution of a dual field ``y``."""
    for f in range(u.shape[0]):
        k0 = k1 = k2 = 0.0
        for slot in range(edge_ptr[f], edge_ptr[f + 1]):
            e, s = edge_of[slot], sign_of[slot]
            k0 += s * y[e, 0]
            k1 += s * y[e, 1]
            k2 += s * y[e, 2]
        w = alpha / areas[f]
        u[f, 0], u[f, 1], u[f, 2] = g[f, 0] - w * k0, g[f, 1] - w * k1, g[f, 2] - w * k2


def _gap_py(first, second, lengths, y, u):
    """The primal-dual gap at ``y`` with ``u = u(y)``: ``sum_e l_e |(D u)_e| - y_e . (D u)_e``."""
    gap = 0.0
    for e in range(y.shape[0]):
        i, j = first[e], second[e]
        d0, d1, d2 = u[i, 0] - u[j, 0], u[i, 1] - u[j, 1], u[i, 2] - u[j, 2]
        gap += lengths[e] * np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - (
            y[e, 0] * d0 + y[e, 1] * d1 + y[e, 2] * d2
        )
    return gap


def _dual_fista_py(first, second, lengths, edge_ptr, edge_of, sign_of, areas, steps, g, alpha,
                   y, z, u, iterations, tol, check_every):  # fmt: skip
    """At most ``iterations`` of FISTA on the dual (module docstring), stopping when the gap
    certifies ``sqrt(2 alpha gap / sum a) <= tol``; returns (iterations, that bound), ``u = u(y)``."""
    E = y.shape[0]
    total_area = 0.0
    for f in range(u.shape[0]):
        total_area += areas[f]
    for e in range(E):
        z[e, 0], z[e, 1], z[e, 2] = y[e, 0], y[e, 1], y[e, 2]
    t = 1.0
    done = 0
    bound = np.inf
    for it in range(iterations):
        _face_step(edge_ptr, edge_of, sign_of, areas, g, alpha, z, u)
        t_next = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        beta = (t - 1.0) / t_next
        uphill = 0.0
        for e in range(E):
            i, j = first[e], second[e]
            s = steps[e]
            c0 = z[e, 0] + s * (u[i, 0] - u[j, 0])
            c1 = z[e, 1] + s * (u[i, 1] - u[j, 1])
            c2 = z[e, 2] + s * (u[i, 2] - u[j, 2])
            # onto the ball of radius l_e, without a branch (which half the edges take either way)
            r = lengths[e] / max(np.sqrt(c0 * c0 + c1 * c1 + c2 * c2), lengths[e], 1e-300)
            c0, c1, c2 = c0 * r, c1 * r, c2 * r
            p0, p1, p2 = c0 - y[e, 0], c1 - y[e, 1], c2 - y[e, 2]
            uphill += (z[e, 0] - c0) * p0 + (z[e, 1] - c1) * p1 + (z[e, 2] - c2) * p2
            z[e, 0], z[e, 1], z[e, 2] = c0 + beta * p0, c1 + beta * p1, c2 + beta * p2
            y[e, 0], y[e, 1], y[e, 2] = c0, c1, c2
        if uphill > 0.0:  # the momentum points uphill: restart it (O'Donoghue and Candes' rule)
            for e in range(E):
                z[e, 0], z[e, 1], z[e, 2] = y[e, 0], y[e, 1], y[e, 2]
            t = 1.0
        else:
            t = t_next
        done = it + 1
        if done % check_every == 0 or done == iterations:
            _face_step(edge_ptr, edge_of, sign_of, areas, g, alpha, y, u)
            gap = _gap(first, second, lengths, y, u)
            bound = np.sqrt(2.0 * alpha * max(gap, 0.0) / total_area)
            if bound <= tol:
                break
    if done == 0:
        _face_step(edge_ptr, edge_of, sign_of, areas, g, alpha, y, u)
    return done, bound


def _dual_fista_np(graph: FaceGraph, D: sp.csr_matrix, DT: sp.csr_matrix, areas, steps, g, alpha,
                   state: DualState, iterations: int, tol: float, check_every: int) -> tuple[int, float]:  # fmt: skip
    """The same iteration with scipy's sparse products and NumPy arrays (small meshes, a process
    without numba, and the plain reference of ``bench/ntv.py``)."""
    y, lengths = state.y, graph.lengths
    weight = alpha / areas[:, None]
    total_area = float(areas.sum())

    def primal(at: np.ndarray) -> np.ndarray:
        return g - weight * (DT @ at)

    z, t, done, bound = y.copy(), 1.0, 0, np.inf
    for it in range(iterations):
        c = z + steps[:, None] * (D @ primal(z))
        size = np.sqrt(np.einsum("ec,ec->e", c, c))
        c *= np.where(size > lengths, lengths / np.maximum(size, 1e-300), 1.0)[:, None]
        t_next = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        if np.einsum("ec,ec->", z - c, c - y) > 0.0:
            z, t = c.copy(), 1.0
        else:
            z, t = c + ((t - 1.0) / t_next) * (c - y), t_next
        y[:] = c
        done = it + 1
        if done % check_every == 0 or done == iterations:
            state.u[:] = primal(y)
            Du = D @ state.u
            gap = float(lengths @ np.sqrt(np.einsum("ec,ec->e", Du, Du)) - np.einsum("ec,ec->", y, Du))
            bound = float(np.sqrt(2.0 * alpha * max(gap, 0.0) / total_area))
            if bound <= tol:
                break
    if done == 0:
        state.u[:] = primal(y)
    return done, bound


_face_step = _face_step_py
_gap = _gap_py
"""The helpers as the compiled loop calls them: numba's dispatchers once :func:`compiled_kernels`
ran (numba resolves a global when it compiles its caller)."""

_compiled: dict[str, object] = {}
_compile_lock = threading.Lock()


def _poisson_rhs_py(hat, F, areas, gradV0, N, out):
    """``out = -G^T A ((grad V0 . N) N^T)`` ``(n, 3)``, one pass over the faces (numba)."""
    out[:] = 0.0
    for f in range(F.shape[0]):
        n0, n1, n2 = N[f, 0], N[f, 1], N[f, 2]
        size = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        if size == 0.0:
            continue
        n0, n1, n2 = n0 / size, n1 / size, n2 / size
        # q_d: the derivative along d of the coordinates' component along N
        q0 = gradV0[f, 0, 0] * n0 + gradV0[f, 0, 1] * n1 + gradV0[f, 0, 2] * n2
        q1 = gradV0[f, 1, 0] * n0 + gradV0[f, 1, 1] * n1 + gradV0[f, 1, 2] * n2
        q2 = gradV0[f, 2, 0] * n0 + gradV0[f, 2, 1] * n1 + gradV0[f, 2, 2] * n2
        for k in range(3):
            s = areas[f] * (hat[f, k, 0] * q0 + hat[f, k, 1] * q1 + hat[f, k, 2] * q2)
            v = F[f, k]
            out[v, 0] -= s * n0
            out[v, 1] -= s * n1
            out[v, 2] -= s * n2
    return out


def compiled_kernels() -> dict[str, object]:
    """ntv's compiled loops (numba), compiled or loaded from numba's cache on first use:
    ``"dual_fista"`` and ``"poisson_rhs"``. Safe to call from several threads."""
    with _compile_lock:
        if not _compiled:
            from ..face_kernels import compile_loop

            # serial: numba's parallel loops took 2.5 times as long on the project's 2-core machine
            # when it had other work, and a worker shares its cores with other jobs' factorisations
            globals()["_face_step"] = compile_loop(_face_step_py, fastmath=FASTMATH)
            globals()["_gap"] = compile_loop(_gap_py, fastmath=FASTMATH)
            _compiled["dual_fista"] = compile_loop(_dual_fista_py, fastmath=FASTMATH)
            _compiled["poisson_rhs"] = compile_loop(_poisson_rhs_py)
    return _compiled


def compile_now() -> None:
    """ntv's right-hand-side loop compiled (or loaded from numba's cache) now, called as a
    reconstruction calls it, on a tetrahedron. Only meshes past ``COMPILED_FROM_FACES`` run it,
    which :func:`~shapespectra.decomposition.warm_up`'s sphere is not: uncached, every process
    that loaded ntv's loops said it was compiling."""
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    reconstruction = NormalReconstruction(V, F, eps=1e-3)
    reconstruction.compiled = True  # (the loop a large mesh takes)
    reconstruction.right_hand_side(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]))


class NormalTV:
    """The operators of one mesh's inner problems, built once, and the solver of one problem.

    Parameters
    ----------
    V : (n, 3) normalised vertices; F : (m, 3) faces; areas : (m,) face areas
    compiled : use the compiled loop (default: :func:`compiled_for` the mesh)
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, areas: np.ndarray, compiled: bool | None = None):
        self.graph = FaceGraph.of(V, F)
        areas = np.asarray(areas, dtype=np.float64)
        # a face without area has no data term: a floor keeps its step finite (and its say nil)
        self.areas = np.maximum(areas, 1e-12 * max(float(areas.max(initial=0.0)), 1e-300))
        self.compiled = compiled_for(len(F)) if compiled is None else compiled
        gr = self.graph
        degree = np.diff(gr.edge_ptr).astype(np.float64)
        # (E,) c_e, the Jacobi bound of D A^-1 D^T per edge (Gershgorin: its rows' absolute sums);
        # the step of edge e is 1 / (alpha c_e)
        self.curvature = degree[gr.first] / self.areas[gr.first] + degree[gr.second] / self.areas[gr.second]
        if not self.compiled:
            self.D = gr.matrix()
            self.DT = self.D.T.tocsr()
        self.iterations_run = 0
        self.worst_bound = 0.0

    def start(self) -> DualState:
        """A state with zero dual (the first problem's solution starts at ``g``)."""
        m, E = len(self.areas), len(self.graph.first)
        return DualState(np.zeros((E, 3)), np.zeros((E, 3)), np.zeros((m, 3)))

    def solve(self, g: np.ndarray, alpha: float, state: DualState, iterations: int, tol: float) -> np.ndarray:
        """``argmin_u TV(u) + 1/(2 alpha) sum_f a_f |u_f - g_f|^2`` for ``g`` ``(m, 3)``, from
        ``state`` (updated in place: the next problem starts from this one's dual); returns
        ``state.u``, within ``tol`` of the exact solution unless ``iterations`` ran out first."""
        g = np.ascontiguousarray(g, dtype=np.float64)
        steps = 1.0 / (alpha * self.curvature)
        if self.compiled:
            gr = self.graph
            done, bound = compiled_kernels()["dual_fista"](
                gr.first, gr.second, gr.lengths, gr.edge_ptr, gr.edge_of, gr.sign_of, self.areas, steps,
                g, float(alpha), state.y, state.z, state.u, int(iterations), float(tol), CHECK_EVERY,
            )  # fmt: skip
        else:
            done, bound = _dual_fista_np(
                self.graph, self.D, self.DT, self.areas, steps, g, alpha, state, iterations, tol, CHECK_EVERY
            )
        self.iterations_run += int(done)
        self.worst_bound = max(self.worst_bound, float(bound))
        return state.u


def face_order(F: np.ndarray, n: int) -> np.ndarray:
    """``(m,)`` the faces in reverse Cuthill-McKee order of their adjacency: neighbours near in
    memory, so the loops over faces and edges read their rows nearly in order (about a quarter off
    an iteration on nefertiti, whose file lists faces far apart)."""
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    m = len(F)
    p, q = F.ravel(), F[:, [1, 2, 0]].ravel()
    edge = np.minimum(p, q) * n + np.maximum(p, q)
    _, edge_id = np.unique(edge, return_inverse=True)
    incidence = sp.csr_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), edge_id.ravel())))
    adjacency = (incidence @ incidence.T).tocsr()
    return np.asarray(reverse_cuthill_mckee(adjacency, symmetric_mode=True), dtype=np.int64)


def alphas(params: dict) -> np.ndarray:
    """``alpha_k``, ``(K,)``, of resolved ``params``."""
    K = params["components"]
    if params["schedule"] == "constant":
        return np.full(K, params["alpha"])
    return params["alpha"] * params["shrink"] ** np.arange(K)


def scales(alpha: np.ndarray) -> np.ndarray:
    """``t_k = 1 / sum_{j <= k} 1 / alpha_j``, ``(K,)``, decreasing: each component's scale."""
    return 1.0 / np.cumsum(1.0 / alpha)


def normal_tv_bands(
    geom: Geometry, params: dict, progress=None, compiled: bool | None = None
) -> SpectralBands:
    """The Bregman iteration on ``geom``'s face normals (module docstring) for resolved ``params``.

    Returns
    -------
    SpectralBands
        bands ``(bands + 1, m, 3)`` on faces, ordered by scale (finest first, the remainder band 0),
        a zero residual ``(m, 3)``, ``base`` the normalised input vertices ``(n, 3)`` (what the
        reconstruction needs)
    """
    order = face_order(geom.F, geom.n)  # the iterations run on the faces in this order
    F, areas = geom.F[order], geom.areas[order]
    f = unit_face_normals(geom.V, F)
    alpha = alphas(params)
    K = len(alpha)
    if compiled is None:  # compiled when the NumPy loop would cost more than loading numba
        work = len(F) * len(alpha) * params["iterations"] * NUMPY_SECONDS_PER_FACE_ITERATION
        compiled = compiled_for(len(F), work)
    problem = NormalTV(geom.V, F, areas, compiled)
    state = problem.start()
    v = np.zeros_like(f)
    previous = np.zeros_like(f)
    components = np.empty((K, *f.shape))
    for k in range(K):
        g = f + v
        u = problem.solve(g, alpha[k], state, params["iterations"], params["tol"])
        components[k] = u - previous
        previous = u.copy()
        # v_k = alpha_{k+1} p_k, p_k = (g - u_k) / alpha_k the subgradient of TV at u_k
        following = alpha[k + 1] if k + 1 < K else alpha[k]
        v = (g - u) * (following / alpha[k])
        if progress is not None:
            progress(k + 1, K)
    unordered = np.empty((K + 1, *f.shape))
    unordered[0, order] = f - previous  # the remainder, finer than every component (as lb's)
    unordered[1:, order] = components[::-1]  # fine detail first: component K (the smallest alpha)
    components = unordered
    times = scales(alpha)[::-1]
    times = np.concatenate([[times[0] / 2], times])  # the remainder's place: only its order is a fact
    band_of = np.concatenate([[0], band_assignment(K, params["bands"]) + 1])
    bands = np.zeros((params["bands"] + 1, *f.shape))
    np.add.at(bands, band_of, components)
    first = np.array([np.flatnonzero(band_of == b)[0] for b in range(params["bands"] + 1)])
    last = np.array([np.flatnonzero(band_of == b)[-1] for b in range(params["bands"] + 1)])
    spectrum = np.linalg.norm(components, axis=2) @ geom.areas
    return SpectralBands(
        bands=bands,
        residual=np.zeros_like(f),  # everything is in a band: the remainder is band 0
        band_steps=np.column_stack([first, last]),
        spectrum_times=times,
        spectrum=spectrum,
        steps_run=K,
        base=geom.V.copy(),
        start=unit_face_normals(geom.V, geom.F),
        solver=f"dual FISTA ({'compiled' if problem.compiled else 'NumPy'}, "
        f"{problem.iterations_run} iterations, error bound {problem.worst_bound:.1e})",
    )


# -- synthesis: the screened Poisson reconstruction ---------------------------------------------


class NormalReconstruction:
    """Vertices whose gradients best match ``V0``'s projected onto filtered normals' planes.

    ``min_V sum_f a_f |grad V - P_f grad V0|^2 + eps sum_v m_v |V - V0|^2`` with
    ``P_f = I - N_f N_f^T``: ``(K(1) + eps M) V = G^T A W + eps M V0``, ``W = P grad V0``, solved
    for ``V - V0`` (whose right-hand side vanishes for the input's own normals). The
    matrix is factorised once (:class:`~shapespectra.solver.SPDSolver`); each call is one solve
    of three columns, and safe from several threads.

    Parameters
    ----------
    V0 : (n, 3) normalised input vertices; F : (m, 3) faces; eps : the screening
    solver : the sparse solver backend
    """

    def __init__(self, V0: np.ndarray, F: np.ndarray, eps: float, solver: str | None = None):
        from ..face_kernels import face_areas, lumped_mass

        self.V0 = np.ascontiguousarray(V0, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        areas, mass = face_areas(self.V0, self.F), lumped_mass(self.V0, self.F)
        geom = Geometry(self.V0, self.F, np.zeros(3), 1.0, areas, mass)
        m = len(F)
        self.compiled = compiled_for(m)
        self.hat, self.areas = geom.hat, areas
        G = geom.hat_matrix  # (3m, n), rows 3f + d
        self.gradV0 = (G @ self.V0).reshape(m, 3, 3)  # [f, d, c]: d/dx_d of coordinate c
        self.divergence = None if self.compiled else (G.T @ sp.diags(np.repeat(areas, 3))).tocsr()  # G^T A
        data = geom.assembler.system_data(eps * mass, 1.0, np.ones(m))
        self.solver = geom.solver(solver)
        self.solver.factor(data)
        self._lock = threading.Lock()
        divergence = 0 if self.divergence is None else 2 * self.divergence.data.nbytes
        # the factor: about ten times the matrix's entries (in MKL's memory)
        self.nbytes = int(self.V0.nbytes + self.gradV0.nbytes + self.hat.nbytes + divergence + 80 * len(data))

    def right_hand_side(self, normals: np.ndarray) -> np.ndarray:
        """``G^T A (W - grad V0)`` ``(n, 3)`` for filtered normals ``(m, 3)``: ``W - grad V0 =
        -(grad V0 . N) N^T`` with ``N`` normalised (a face whose filtered normal vanishes adds nothing)."""
        N = np.ascontiguousarray(normals, dtype=np.float64)
        if self.compiled:
            return compiled_kernels()["poisson_rhs"](
                self.hat, self.F, self.areas, self.gradV0, N, np.empty((len(self.V0), 3))
            )
        length = np.linalg.norm(N, axis=1, keepdims=True)
        N = np.divide(N, length, out=np.zeros_like(N), where=length > 0)
        across = np.einsum("fdc,fc->fd", self.gradV0, N)  # (m, 3): d/dx_d of the coordinates along N
        return -(self.divergence @ (across[:, :, None] * N[:, None, :]).reshape(-1, 3))

    def __call__(self, normals: np.ndarray) -> np.ndarray:
        """Normalised vertices ``(n, 3)`` for filtered normals ``(m, 3)`` (normalised here)."""
        # solved for X = V - V0, whose right-hand side vanishes for the input's own normals: all-pass
        # gives X at rounding, however the matrix is conditioned (slivers)
        rhs = self.right_hand_side(normals)
        with self._lock:
            X = self.solver.solve(rhs)
        return self.V0 + X

    def close(self) -> None:
        """Release the factor (PARDISO keeps it in MKL's memory, which Python does not collect)."""
        self.solver.close()

    def __del__(self):
        # a re-filter cache drops a decomposition by forgetting it: its factor goes with it
        try:
            self.close()
        except Exception:  # noqa: BLE001 (at interpreter exit MKL may be gone already)
            pass


@register
class NTV(Method):
    name = "ntv"
    summary = (
        "spectral TV of the face normals (Fumero et al. 2020): rotation invariant, sharp features kept, "
        "reconstructed by screened Poisson"
    )
    reference = "Sec. 2.4 (Fumero, Moeller, Rodola 2020, the paper's [12])"
    Params = NTVParams
    bands_on = "faces"
    own_synthesis = True
    bytes_per_face = 800
    seconds_per_face_step = 2e-8  # per inner iteration, compiled (1.06e-8 on nefertiti)
    time_knob = "iterations"
    memory_knob = "components"
    form = ("alpha", "components", "shrink", "iterations", "screening")
    rank = 5

    quick_params = {"components": 6, "iterations": 30}
    cost_params = {"components": 8, "iterations": 100}

    def finish_params(self, values, given):
        values["bands"] = values["bands"] or values["components"]
        if values["bands"] > values["components"]:
            raise ParameterError(
                "bands", f"must be at most components = {values['components']}, got {values['bands']}"
            )
        return values

    def band_count(self, params):
        return params["bands"] + 1  # the remainder finer than the last component

    def cost_steps(self, params):
        return params["components"] * params["iterations"]

    def working_bytes(self, params, vertices, faces):
        # every component and the remainder are kept (m x 3 float64) until the bands are summed,
        # besides the inner problem's state per face and edge
        return faces * (self.bytes_per_face + 24 * (params["components"] + 1)) + 100 * vertices

    def decompose(self, geom, params, progress=None, solver=None):
        return normal_tv_bands(geom, params, progress)

    def reconstruction(self, base, faces, params, solver=None):
        return NormalReconstruction(base, faces, params["screening"], solver)
