"""The four zero-homogeneous flows of Brokman & Gilboa (SSVM 2021), method.md section 3.

Each flow is semi-implicit with lagged weights,

    (M_k + dt_k K(w_k)) u_{k+1} = M_k u_k,

on the fixed metric of the (normalised) input shape: ``K(w)`` is assembled into one fixed pattern
(:class:`~shapespectra.operators.StiffnessAssembler`) and factorised numerically per step after
one symbolic analysis (:class:`~shapespectra.solver.SPDSolver`). Per method:

* :func:`naive` -- unpaired coordinates (Sec. 3.1): the 1-Laplacian of each coordinate alone;
* :func:`m1` -- shape spectral TV (Eq. 9): one weight ``1/|grad S|`` shared by x, y, z;
* :func:`m2` -- conformalised P-Laplacian (Eqs. 10-11): weight ``|grad S|^(P-2)``, mass of the
  current shape (the ``sqrt(|g0|/|g_t|)`` factor); P = 3 is zero-homogeneous;
* :func:`m3` -- directional shape TV (Sec. 3.4): scalar TV flow of the signed distance ``f0`` to
  a cMCF-smoothed base shape (:func:`m3_base`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .errors import MeshError, ParameterError
from .mesh import clean_mesh
from .operators import (
    StiffnessAssembler,
    face_areas,
    face_gradient_norms2,
    gradient,
    lumped_mass,
    normalization,
    vertex_normals,
)
from .params import check_method, flow_times, resolve_params
from .solver import NotPositiveDefinite, SPDSolver, single_threaded_openblas


@dataclass
class Geometry:
    """A mesh in normalised units with the operators of its fixed metric.

    Attributes
    ----------
    V : (n, 3) normalised vertices (area-weighted centroid 0, total area 1)
    F : (m, 3) faces
    center : (3,), scale : float -- ``V_input = center + scale * V``
    G : (3m, n) gradient; areas : (m,) face areas; mass : (n,) lumped mass
    assembler : the fixed pattern of ``M + dt K(w)``
    """

    V: np.ndarray
    F: np.ndarray
    center: np.ndarray
    scale: float
    G: sp.csr_matrix
    areas: np.ndarray
    mass: np.ndarray
    assembler: StiffnessAssembler

    @classmethod
    def from_mesh(cls, vertices: np.ndarray, faces: np.ndarray) -> Geometry:
        V0 = np.asarray(vertices, dtype=np.float64)
        F = np.ascontiguousarray(faces, dtype=np.int64)
        center, scale = normalization(V0, F)
        V = (V0 - center) / scale
        G = gradient(V, F)
        areas = face_areas(V, F)
        return cls(V, F, center, scale, G, areas, lumped_mass(V, F), StiffnessAssembler(G, F, areas))

    @property
    def n(self) -> int:
        return len(self.V)

    def solver(self, backend: SPDSolver | str | None = None) -> SPDSolver:
        """A solver for this mesh's fixed pattern (``backend`` may already be one: it is returned)."""
        if isinstance(backend, SPDSolver):
            return backend
        return SPDSolver(self.assembler.indptr, self.assembler.indices, self.n, backend)

    def denormalize(self, V: np.ndarray) -> np.ndarray:
        """Map normalised vertices ``(n, 3)`` back to input coordinates."""
        return self.center + self.scale * V


@dataclass
class FlowState:
    """One state of a flow: step index, time and ``u`` ``(n, C)`` in normalised units."""

    step: int
    t: float
    u: np.ndarray


WeightFn = Callable[[np.ndarray], np.ndarray]
MassFn = Callable[[np.ndarray], np.ndarray]


class Flow:
    """An iterable flow: yields :class:`FlowState` for ``t_0 = 0`` and each step.

    After the iteration, :attr:`stop_reason` is ``None`` when every step ran, or says why the flow
    stopped early (the last yielded state is then the last valid one).
    """

    def __init__(
        self,
        geometry: Geometry,
        u0: np.ndarray,
        times: np.ndarray,
        weights: WeightFn,
        mass: MassFn | None = None,
        min_area_ratio: float | None = None,
        per_channel: bool = False,
        solver: SPDSolver | str | None = None,
    ):
        self.geometry = geometry
        self.u0 = u0
        self.times = times
        self._weights = weights
        self._mass = mass
        self._min_area_ratio = min_area_ratio
        self._per_channel = per_channel
        self._solver = solver
        self.stop_reason: str | None = None
        self.base: np.ndarray | None = None
        self.direction: np.ndarray | None = None

    def __iter__(self) -> Iterator[FlowState]:
        geom = self.geometry
        u = self.u0.copy()
        yield FlowState(0, 0.0, u.copy())
        solver = geom.solver(self._solver)
        threads = single_threaded_openblas()
        try:
            for k in range(1, len(self.times)):
                dt = self.times[k] - self.times[k - 1]
                mass = geom.mass if self._mass is None else self._mass(u)
                if self._min_area_ratio is not None:
                    # The state u is kept (it came from a definite system); the step that would
                    # build its system on u's vanishing mass is not taken.
                    area = mass.sum()  # the normalised initial area is 1
                    if not area >= self._min_area_ratio:
                        self.stop_reason = (
                            f"stopped before step {k}: the shape's area fell to {area:.3g} of the "
                            f"initial area, below min_area_ratio = {self._min_area_ratio:g} "
                            "(the shape is collapsing)"
                        )
                        return
                try:
                    u_next = self._step(solver, mass, dt, self._weights(u), u)
                except NotPositiveDefinite as exc:
                    self.stop_reason = f"stopped before step {k}: the system became singular ({exc})"
                    return
                if not np.all(np.isfinite(u_next)):
                    self.stop_reason = f"stopped before step {k}: the solution was not finite"
                    return
                u = u_next
                yield FlowState(k, float(self.times[k]), u.copy())
        finally:
            solver.close()
            threads.restore_original_limits()

    def _step(self, solver: SPDSolver, mass, dt, w, u) -> np.ndarray:
        asm = self.geometry.assembler
        rhs = mass[:, None] * u
        if not self._per_channel:
            solver.factor(asm.system_data(mass, dt, w))
            return solver.solve(rhs)
        out = np.empty_like(u)
        for c in range(u.shape[1]):
            solver.factor(asm.system_data(mass, dt, w[:, c]))
            out[:, c] = solver.solve(rhs[:, c : c + 1])[:, 0]
        return out


def tv_weights(grad2: np.ndarray, eps: float) -> np.ndarray:
    """``1 / sqrt(grad2 + eps^2)``: the regularised total-variation weight."""
    return 1.0 / np.sqrt(grad2 + eps * eps)


def naive_weights(geom: Geometry, u: np.ndarray, eps: float) -> np.ndarray:
    """Per-face, per-channel weights ``(m, 3)`` of the unpaired flow (Sec. 3.1)."""
    return tv_weights(face_gradient_norms2(geom.G, u), eps)


def m1_weights(geom: Geometry, u: np.ndarray, eps: float) -> np.ndarray:
    """Per-face weights ``(m,)`` of shape spectral TV, Eq. (9): ``1/sqrt(sum_c |grad u_c|^2 + eps^2)``."""
    return tv_weights(face_gradient_norms2(geom.G, u).sum(axis=1), eps)


def m2_weights(geom: Geometry, u: np.ndarray, eps: float, p: int) -> np.ndarray:
    """Per-face weights ``(m,)`` of the P-Laplacian, Eq. (11): ``(sum_c |grad u_c|^2 + eps^2)^((P-2)/2)``."""
    return (face_gradient_norms2(geom.G, u).sum(axis=1) + eps * eps) ** ((p - 2) / 2.0)


def m2_mass(geom: Geometry, u: np.ndarray) -> np.ndarray:
    """Lumped mass ``(n,)`` of the current shape ``u`` ``(n, 3)``: the conformal factor of Eq. (10)."""
    return lumped_mass(u, geom.F)


def naive(geom: Geometry, times: np.ndarray, eps: float, solver: str | None = None) -> Flow:
    """Unpaired-coordinates 1-Laplace flow (Sec. 3.1); three factorisations per step."""
    return Flow(geom, geom.V, times, lambda u: naive_weights(geom, u, eps), per_channel=True, solver=solver)


def m1(geom: Geometry, times: np.ndarray, eps: float, solver: str | None = None) -> Flow:
    """Shape spectral TV flow, Eq. (9): x, y, z share one weight and one factorisation."""
    return Flow(geom, geom.V, times, lambda u: m1_weights(geom, u, eps), solver=solver)


def m2(
    geom: Geometry,
    times: np.ndarray,
    eps: float,
    p: int = 3,
    min_area_ratio: float = 1e-3,
    solver: str | None = None,
) -> Flow:
    """Conformalised P-Laplace flow, Eqs. (10)-(11).

    The mass matrix of the evolving shape vanishes as the shape collapses to a point, and the
    system ``M_k + dt K(w_k)`` turns singular (``w -> eps``). The flow does not take a step whose
    system would be built on a shape of area below ``min_area_ratio`` of the initial area (the
    last state, which reached that area from a definite system, is kept: it holds the collapse),
    nor a step whose factorisation fails or whose solution is not finite. Thin parts that pinch earlier keep the system definite: their rows become
    harmonic averages of their neighbours.
    """
    return Flow(
        geom,
        geom.V,
        times,
        lambda u: m2_weights(geom, u, eps, p),
        mass=lambda u: m2_mass(geom, u),
        min_area_ratio=min_area_ratio,
        solver=solver,
    )


def m3_base(geom: Geometry, base_steps: int, base_dt: float, solver: SPDSolver | str | None = None):
    """Base shape and signed offsets of directional shape TV (Sec. 3.4, method.md section 3).

    ``S_hat`` is ``base_steps`` steps of unscaled cMCF, ``(M(V_k) + tau L0) V_{k+1} = M(V_k) V_k``
    with ``L0 = K(1)`` fixed. Then ``d = V0 - S_hat``, ``alpha = sign(d . n)`` (``+1`` at 0),
    ``f0 = alpha |d|`` and ``d_hat = alpha d / |d|``, or the vertex normal ``n`` where ``|d|`` is
    negligible.

    Returns
    -------
    S_hat : (n, 3), d_hat : (n, 3), f0 : (n, 1), all normalised
    """
    asm = geom.assembler
    ones = np.ones(len(geom.F))
    S = geom.V.copy()
    lin = geom.solver(solver)
    for _ in range(base_steps):
        mass = lumped_mass(S, geom.F)
        lin.factor(asm.system_data(mass, base_dt, ones))
        S = lin.solve(mass[:, None] * S)
    if not isinstance(solver, SPDSolver):
        lin.close()
    d = geom.V - S
    normals = vertex_normals(geom.V, geom.F)
    alpha = np.where(np.einsum("ij,ij->i", d, normals) < 0, -1.0, 1.0)
    length = np.linalg.norm(d, axis=1)
    tiny = length <= 1e-12
    d_hat = np.where(tiny[:, None], normals, alpha[:, None] * d / np.where(tiny, 1.0, length)[:, None])
    return S, d_hat, (alpha * length)[:, None]


def m3(
    geom: Geometry, f0: np.ndarray, times: np.ndarray, eps: float, solver: SPDSolver | str | None = None
) -> Flow:
    """Scalar TV flow of ``f0`` ``(n, 1)`` on the fixed metric (the flow of directional shape TV)."""
    return Flow(geom, f0, times, lambda f: m1_weights(geom, f, eps), solver=solver)


def flow(vertices, faces=None, method: str = "m1", solver: str | None = None, **params) -> Flow:
    """The flow of ``method`` on a mesh, step by step.

    Parameters
    ----------
    vertices : (n, 3) array, or a :class:`~shapespectra.mesh.Mesh` (then ``faces`` is ``None``)
    faces : (m, 3) int array
    method : ``"naive"``, ``"m1"``, ``"m2"`` or ``"m3"``
    **params : see :mod:`shapespectra.params`

    Returns
    -------
    Flow
        iterate it for :class:`FlowState` ``(step, t, u)``; ``u`` is ``(n, 3)``, or ``(n, 1)`` for
        ``m3``, in normalised units. ``flow.params`` holds every parameter used.
    """
    check_method(method)
    if method == "lb":
        raise ParameterError("method", "'lb' is linear and has no flow; use decompose(method='lb')")
    vertices, faces = mesh_arrays(vertices, faces)
    resolved = resolve_params(method, **params)
    geom = Geometry.from_mesh(vertices, faces)
    result = _build_flow(geom, method, resolved, solver)
    result.method = method
    result.params = resolved
    return result


def _build_flow(geom: Geometry, method: str, p: dict, solver: str | None) -> Flow:
    times = flow_times(p)
    if method == "naive":
        return naive(geom, times, p["eps"], solver)
    if method == "m1":
        return m1(geom, times, p["eps"], solver)
    if method == "m2":
        return m2(geom, times, p["eps"], p["p"], p["min_area_ratio"], solver)
    shared = geom.solver(solver)  # one symbolic analysis for the base and the flow
    base, direction, f0 = m3_base(geom, p["base_steps"], p["base_dt"], shared)
    result = m3(geom, f0, times, p["eps"], shared)
    result.base, result.direction = base, direction
    return result


def velocity(geom: Geometry, method: str, u: np.ndarray, eps: float, p: int = 3) -> np.ndarray:
    """The operator ``p(u) = M^-1 K(w(u)) u`` of a flow, ``(n, C)``: ``u_t = -p(u)``.

    For tests of zero-homogeneity, ``p(a u) = sign(a) p(u)`` as ``eps -> 0``.
    """
    asm = geom.assembler
    if method == "naive":
        w = naive_weights(geom, u, eps)
        cols = [asm.full_matrix(asm.stiffness_data(w[:, c])) @ u[:, c] for c in range(u.shape[1])]
        Ku = np.column_stack(cols)
        return Ku / geom.mass[:, None]
    if method == "m2":
        w = m2_weights(geom, u, eps, p)
        mass = m2_mass(geom, u)
    else:
        w = m1_weights(geom, u, eps)
        mass = geom.mass
    return (asm.full_matrix(asm.stiffness_data(w)) @ u) / mass[:, None]


def mesh_arrays(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces from a :class:`Mesh`, or checked raw arrays.

    Raw arrays are checked like a loaded file; arrays that would need vertices merged or dropped
    are refused (the output must keep the caller's vertex order): clean them with
    :func:`~shapespectra.mesh.clean_mesh` first.
    """
    if faces is None:
        if not hasattr(vertices, "faces"):
            raise ParameterError("faces", "give faces, or pass a Mesh as the first argument")
        return vertices.vertices, vertices.faces
    V = np.asarray(vertices, dtype=np.float64)
    mesh = clean_mesh(V, faces)
    if mesh.vertices.shape != V.shape:
        raise MeshError(
            f"the arrays need cleaning ({mesh.report}); pass shapespectra.clean_mesh(V, F) instead"
        )
    return V, mesh.faces
