"""Spectrum slicing gives the same eigenpairs as one shift-invert solve."""

import numpy as np
import pytest
import scipy.sparse as sp

from shapespectra import harmonics
from shapespectra.operators import Geometry


def operators(V, F):
    geom = Geometry.from_mesh(V, F)
    asm = geom.assembler
    K = asm.full_matrix(asm.stiffness_data(np.ones(len(geom.F)))).tocsc()
    return K, sp.diags(geom.mass).tocsc()


@pytest.mark.slow
@pytest.mark.parametrize("mesh", ["cow", "icosphere"])
def test_sliced_eigenpairs_equal_one_solve(request, mesh):
    """The icosphere's eigenvalues come in near-degenerate clusters (2l + 1 of them): a slice
    edge that cut one would lose or repeat pairs."""
    fixture = request.getfixturevalue(mesh)
    V, F = (fixture.vertices, fixture.faces) if mesh == "cow" else fixture
    K, M = operators(V, F)
    k = 260
    reference, ref_vectors = harmonics._nearest(
        K, M, k, harmonics.BELOW_ZERO * harmonics.spectral_scale(K, M)
    )
    values, vectors = harmonics.sliced_eigenpairs(K, M, k, per_slice=60)
    assert values.shape == (k,) and vectors.shape == (len(V), k)
    np.testing.assert_allclose(values, reference, rtol=1e-8, atol=1e-8 * reference.max())
    gram = vectors.T @ (M @ vectors)
    assert np.abs(gram - np.eye(k)).max() < 1e-8
    # the same subspace: projecting the reference vectors onto the sliced ones loses nothing
    projection = vectors @ (vectors.T @ (M @ ref_vectors))
    inner = ref_vectors.T @ (M @ projection)
    # (the top of the range may split a cluster differently: compare the spaces below it)
    below = reference < reference[-1] * (1 - 1e-6)
    assert np.abs(np.diag(inner)[below] - 1).max() < 1e-8


@pytest.mark.slow
def test_slicing_passes_a_null_space_wider_than_a_slice():
    """110 separate icosahedra: 110 zero eigenvalues, more than a slice of 60 holds; checked
    against a dense solve. (Each one jittered: exact icosahedra have 3- and 5-fold eigenvalues,
    which Lanczos, one solve or many, resolves only to about 1e-5.)"""
    import scipy.linalg
    import trimesh

    solid = np.asarray(trimesh.creation.icosahedron().vertices)
    rng = np.random.default_rng(7)
    count, size = 110, len(solid)
    V = np.vstack([solid + 0.05 * rng.standard_normal(solid.shape) + [3.0 * i, 0, 0] for i in range(count)])
    F = np.vstack([np.asarray(trimesh.creation.icosahedron().faces) + size * i for i in range(count)])
    K, M = operators(V, F)
    k = 300
    exact = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, k - 1])
    values, vectors = harmonics.sliced_eigenpairs(K, M, k, per_slice=60)
    assert np.sum(np.abs(values) < 1e-8 * values.max()) == count
    np.testing.assert_allclose(values, exact, rtol=1e-8, atol=1e-8 * exact.max())
    assert np.abs(vectors.T @ (M @ vectors) - np.eye(k)).max() < 1e-8
