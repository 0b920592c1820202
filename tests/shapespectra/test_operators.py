"""The operators against libigl and their stated conventions, on every bundled mesh."""

import igl
import numpy as np
import pytest
import scipy.sparse as sp

import shapespectra as ss
from shapespectra.face_kernels import hat_gradients, squared_gradient_norms
from shapespectra.intake import triangle_areas
from shapespectra.operators import Geometry, StiffnessAssembler, face_areas, face_gradient_norms2
from shapespectra.solver import BACKENDS, SPDSolver
from tests.conftest import REAL_MESHES


@pytest.fixture(scope="module", params=REAL_MESHES, ids=lambda p: p.name)
def geometry(request) -> Geometry:
    mesh = ss.load_mesh(request.param)
    return Geometry.from_mesh(mesh.vertices, mesh.faces)


def test_areas_mass_and_pattern_are_libigls(geometry):
    V, F = geometry.V, geometry.F
    np.testing.assert_allclose(face_areas(V, F), igl.doublearea(V, F) / 2, rtol=1e-12)
    np.testing.assert_allclose(triangle_areas(V, F), face_areas(V, F), rtol=1e-12)  # the intake's
    M = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC).diagonal()
    np.testing.assert_allclose(geometry.mass, M, rtol=1e-12)
    asm = geometry.assembler
    edges = igl.edges(F)
    want = sp.triu(
        sp.coo_matrix((np.ones(len(edges)), (edges.min(axis=1), edges.max(axis=1))), shape=(geometry.n,) * 2)
        + sp.identity(geometry.n)
    ).tocsr()
    want.sort_indices()
    np.testing.assert_array_equal(asm.indptr, want.indptr)
    np.testing.assert_array_equal(asm.indices, want.indices)
    np.testing.assert_array_equal(asm.indices[asm.diagonal_slot], np.arange(geometry.n))


def test_a_face_without_area_has_no_gradient():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2], [0, 1, 3]])
    hat = hat_gradients(V, F)
    assert np.all(hat[0] == 0)
    np.testing.assert_allclose(hat[1], [[-1, -1, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(face_areas(V, F), [0, 0.5])


def test_normalization_gives_unit_area_and_zero_centroid(geometry):
    a = face_areas(geometry.V, geometry.F)
    assert a.sum() == pytest.approx(1.0, rel=1e-12)
    centroid = (a[:, None] * geometry.V[geometry.F].mean(axis=1)).sum(axis=0)
    assert np.abs(centroid).max() < 1e-12


def test_unit_stiffness_is_minus_the_cotangent_matrix(geometry):
    asm = geometry.assembler
    K = asm.full_matrix(asm.stiffness_data(np.ones(len(geometry.F))))
    L = igl.cotmatrix(geometry.V, geometry.F)
    assert abs(K + L).max() < 1e-10 * abs(L).max()


def test_weighted_stiffness_matches_its_definition(geometry):
    """K(w) = G^T diag([a w, a w, a w]) G, assembled without sparse products."""
    rng = np.random.default_rng(0)
    w = rng.uniform(0.1, 10.0, len(geometry.F))
    aw = np.tile(geometry.areas * w, 3)
    expected = geometry.G.T @ sp.diags(aw) @ geometry.G
    asm = geometry.assembler
    K = asm.full_matrix(asm.stiffness_data(w))
    assert abs(K - expected).max() < 1e-10 * abs(expected).max()
    assert abs(K - K.T).max() == 0
    assert np.abs(K @ np.ones(geometry.n)).max() < 1e-10 * abs(K).max()


@pytest.mark.parametrize("backend", BACKENDS)
def test_every_solver_backend_solves_the_flow_system(geometry, backend):
    asm = geometry.assembler
    rng = np.random.default_rng(1)
    data = asm.system_data(geometry.mass, 1e-3, rng.uniform(0.5, 2.0, len(geometry.F)))
    A = asm.full_matrix(data)
    B = rng.normal(size=(geometry.n, 3))
    solver = SPDSolver(asm.indptr, asm.indices, geometry.n, backend)
    for _ in range(2):  # the second factorisation reuses the symbolic analysis
        solver.factor(data)
        X = solver.solve(B)
        assert np.abs(A @ X - B).max() < 1e-9 * np.abs(B).max()
    solver.close()


def test_assembler_pattern_is_edges_plus_diagonal():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    F = np.array([[0, 1, 2], [1, 3, 2]])
    asm = StiffnessAssembler(hat_gradients(V, F), F, face_areas(V, F), len(V))
    U = asm.upper_matrix(np.ones(asm.nnz)).toarray()
    # 4 diagonal entries, upper entries for edges 01, 02, 12, 13, 23 (no 03)
    assert asm.nnz == 9
    assert U[0, 3] == 0 and U[0, 1] == U[1, 3] == U[2, 3] == 1


def test_hat_gradients_are_libigls_gradient_and_the_compiled_norms_its_products(cow):
    """The per-face hat gradients equal libigl's G row by row; the compiled squared norms equal
    ``|G u|^2``; a decomposition equals the same flow written with libigl's operators, sparse
    products and ``spsolve``."""
    import scipy.sparse.linalg as spla

    from shapespectra.flows import FlowState
    from shapespectra.params import flow_times
    from shapespectra.spectral import spectral_bands

    V, F = cow.vertices, cow.faces
    hat = hat_gradients(V, F)
    G = igl.grad(V, F).toarray() if len(V) < 3000 else None
    if G is not None:
        m = len(F)
        rebuilt = np.zeros_like(G)
        for i in range(3):
            for d in range(3):
                rebuilt[d * m + np.arange(m), F[:, i]] += hat[:, i, d]
        assert np.abs(rebuilt - G).max() < 1e-9 * np.abs(G).max()
    u = np.random.default_rng(0).normal(size=(len(V), 3))
    want = face_gradient_norms2(igl.grad(V, F).tocsr(), u)
    np.testing.assert_allclose(squared_gradient_norms(hat, F, u), want, rtol=1e-10, atol=1e-12 * want.max())

    params = ss.resolve_params("m1", steps=8)
    geom = Geometry.from_mesh(V, F)
    Gs, a, M = igl.grad(geom.V, geom.F).tocsr(), igl.doublearea(geom.V, geom.F) / 2, sp.diags(geom.mass)

    def reference_flow(times):
        state = geom.V.copy()
        yield FlowState(0, 0.0, state.copy())
        for k in range(1, len(times)):
            w = 1.0 / np.sqrt(face_gradient_norms2(Gs, state).sum(axis=1) + params["eps"] ** 2)
            K = Gs.T @ sp.diags(np.tile(a * w, 3)) @ Gs
            state = spla.spsolve((M + (times[k] - times[k - 1]) * K).tocsc(), M @ state)
            yield FlowState(k, float(times[k]), state.copy())

    reference = spectral_bands(
        reference_flow(flow_times(params)), geom.mass, params["steps"], params["bands"]
    )
    ours = ss.decompose(cow, method="m1", steps=8)
    assert np.abs(ours.bands - reference.bands).max() < 1e-8 * np.abs(reference.bands).max()
