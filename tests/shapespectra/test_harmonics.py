"""Spectrum slicing gives the same eigenpairs as one shift-invert solve."""

import numpy as np
import pytest
import scipy.sparse as sp

from shapespectra import harmonics
from shapespectra.flows import Geometry


def operators(V, F):
    geom = Geometry.from_mesh(V, F)
    asm = geom.assembler
    K = asm.full_matrix(asm.stiffness_data(np.ones(len(geom.F)))).tocsc()
    return K, sp.diags(geom.mass).tocsc()


@pytest.mark.parametrize("mesh", ["cow", "icosphere"])
def test_sliced_eigenpairs_equal_one_solve(request, mesh):
    """The icosphere's eigenvalues come in near-degenerate clusters (2l + 1 of them): a slice
    edge that cut one would lose or repeat pairs."""
    fixture = request.getfixturevalue(mesh)
    V, F = (fixture.vertices, fixture.faces) if mesh == "cow" else fixture
    K, M = operators(V, F)
    k = 260
    reference, ref_vectors = harmonics._nearest(K, M, k, harmonics.SHIFT_BELOW_ZERO)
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
