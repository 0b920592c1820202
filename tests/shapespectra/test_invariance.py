"""Invariances (method.md section 6) and zero-homogeneity of every flow's operator, over the registry."""

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.operators import Geometry
from tests.conftest import random_similarity

FLOWS = [name for name, method in ss.METHODS.items() if isinstance(method, ss.FlowMethod)]
INVARIANT = [name for name in FLOWS if ss.METHODS[name].rotation_invariant]


def filtered(V, F, method):
    dec = ss.decompose(V, F, method=method, steps=9, bands=4)
    gains = np.random.default_rng(len(method)).permutation([0.0, 2.5, 1.0, 0.5])
    return dec.synthesize(gains)


def velocity(geom: Geometry, method: str, u: np.ndarray, **params) -> np.ndarray:
    """The operator ``p(u) = M(u)^-1 K(w(u)) u`` ``(n, C)`` of a flow: ``u_t = -p(u)``."""
    chosen = ss.METHODS[method]
    resolved = chosen.resolve(params)
    w = chosen.weights(geom, u, resolved)
    mass = chosen.mass(geom, u, resolved)[:, None]
    if chosen.per_channel:
        return np.column_stack([geom.stiffness(w[:, c]) @ u[:, c] for c in range(u.shape[1])]) / mass
    return (geom.stiffness(w) @ u) / mass


def test_the_lists_cover_the_registry():
    assert set(FLOWS) == set(ss.METHODS) - {"lb", "ntv"} and "naive" not in INVARIANT and "m1" in INVARIANT


@pytest.mark.parametrize("method", INVARIANT)
def test_commutes_with_rotation_translation_and_scaling(cow, method):
    s, R, b = random_similarity(7)
    V, F = cow.vertices, cow.faces
    expected = s * filtered(V, F, method) @ R.T + b
    got = filtered(s * V @ R.T + b, F, method)
    size = s * np.ptp(V, axis=0).max()
    assert np.abs(got - expected).max() < 1e-8 * size
    # and the filter did something
    assert np.abs(got - (s * V @ R.T + b)).max() > 1e-3 * size


@pytest.mark.parametrize("method", sorted(set(FLOWS) - set(INVARIANT)))
def test_the_others_commute_with_translation_and_scaling_but_not_rotation(cow, method):
    s, R, b = random_similarity(8)
    V, F = cow.vertices, cow.faces
    base = filtered(V, F, method)
    size = np.ptp(V, axis=0).max()
    np.testing.assert_allclose(filtered(s * V + b, F, method), s * base + b, atol=1e-8 * s * size)
    rotated = filtered(V @ R.T, F, method)
    assert np.abs(rotated - base @ R.T).max() > 1e-3 * size


@pytest.mark.parametrize("method", FLOWS)
def test_operator_is_zero_homogeneous(cow, method):
    """p(a u) = sign(a) p(u) as eps -> 0 (m2 with its default P = 3)."""
    geom = Geometry.from_mesh(cow.vertices, cow.faces)
    rng = np.random.default_rng(5)
    u = geom.V + 0.01 * rng.normal(size=geom.V.shape)
    u = u[:, : ss.METHODS[method].channels]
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
