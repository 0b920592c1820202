"""The operators against libigl and their stated conventions, on every bundled mesh."""

import igl
import numpy as np
import pytest
import scipy.sparse as sp

import shapespectra as ss
from shapespectra.face_gradients import hat_gradients
from shapespectra.operators import Geometry, StiffnessAssembler, face_areas, face_gradient_norms2
from shapespectra.solver import BACKENDS, SPDSolver
from tests.conftest import REAL_MESHES


@pytest.fixture(scope="module", params=REAL_MESHES, ids=lambda p: p.name)
def geometry(request) -> Geometry:
    mesh = ss.load_mesh(request.param)
    return Geometry.from_mesh(mesh.vertices, mesh.faces)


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
    ``|G u|^2``; a decomposition by the compiled path equals the sparse-product one."""
    import shapespectra as ss
    from shapespectra import operators
    from shapespectra.face_gradients import compiled_norms2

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
    np.testing.assert_allclose(compiled_norms2(hat, F, u), want, rtol=1e-10, atol=1e-12 * want.max())
    sparse = ss.decompose(cow, method="m1", steps=8)
    threshold = operators.COMPILED_FACES
    operators.COMPILED_FACES = 0
    try:
        compiled = ss.decompose(cow, method="m1", steps=8)
    finally:
        operators.COMPILED_FACES = threshold
    assert np.abs(compiled.bands - sparse.bands).max() < 1e-10 * np.abs(sparse.bands).max()
