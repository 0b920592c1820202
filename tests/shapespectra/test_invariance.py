"""Invariances (method.md section 6) and zero-homogeneity of every operator."""

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.flows import Geometry, velocity
from tests.conftest import random_similarity

GAINS = {
    "m1": [0.0, 2.5, 1.0, 0.5],
    "m2": [1.5, 0.0, 2.0, 1.0],
    "m3": [0.0, 3.0, 1.0, 1.0],
    "naive": [2.0, 0.0, 1.0, 1.5],
}


def filtered(V, F, method):
    dec = ss.decompose(V, F, method=method, steps=9, bands=4)
    return dec.synthesize(GAINS[method])


@pytest.mark.parametrize("method", ["m1", "m2", "m3"])
def test_commutes_with_rotation_translation_and_scaling(cow, method):
    s, R, b = random_similarity(7)
    V, F = cow.vertices, cow.faces
    expected = s * filtered(V, F, method) @ R.T + b
    got = filtered(s * V @ R.T + b, F, method)
    size = s * np.ptp(V, axis=0).max()
    assert np.abs(got - expected).max() < 1e-8 * size
    # and the filter did something
    assert np.abs(got - (s * V @ R.T + b)).max() > 1e-3 * size


def test_naive_commutes_with_translation_and_scaling_but_not_rotation(cow):
    s, R, b = random_similarity(8)
    V, F = cow.vertices, cow.faces
    base = filtered(V, F, "naive")
    size = np.ptp(V, axis=0).max()
    np.testing.assert_allclose(filtered(s * V + b, F, "naive"), s * base + b, atol=1e-8 * s * size)
    rotated = filtered(V @ R.T, F, "naive")
    assert np.abs(rotated - base @ R.T).max() > 1e-3 * size


@pytest.mark.parametrize("method", ["naive", "m1", "m2", "m3"])
def test_operator_is_zero_homogeneous(cow, method):
    """p(a u) = sign(a) p(u) as eps -> 0 (m2 with P = 3)."""
    geom = Geometry.from_mesh(cow.vertices, cow.faces)
    rng = np.random.default_rng(5)
    u = geom.V + 0.01 * rng.normal(size=geom.V.shape)
    if method == "m3":
        u = u[:, :1]
    base = velocity(geom, method, u, eps=1e-9)
    for a in (3.7, 0.2, -0.5):
        scaled = velocity(geom, method, a * u, eps=1e-9)
        assert np.abs(scaled - np.sign(a) * base).max() < 1e-6 * np.abs(base).max()


def test_m2_with_p_2_is_not_zero_homogeneous(cow):
    """The check above can fail: P = 2 is (-1)-homogeneous, p(a u) = p(u) / a."""
    geom = Geometry.from_mesh(cow.vertices, cow.faces)
    base = velocity(geom, "m2", geom.V, eps=1e-9, p=2)
    scaled = velocity(geom, "m2", 2.0 * geom.V, eps=1e-9, p=2)
    np.testing.assert_allclose(scaled, base / 2.0, rtol=1e-6, atol=1e-9 * np.abs(base).max())
