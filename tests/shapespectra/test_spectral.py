"""The exact spectral identity: an all-pass filter returns the input, every method, real meshes."""

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.flows import FlowState
from shapespectra.spectral import spectral_bands
from tests.conftest import REAL_MESHES


@pytest.mark.parametrize("path", REAL_MESHES, ids=lambda p: p.name)
@pytest.mark.parametrize("method", ss.METHODS)
def test_all_pass_returns_the_input(path, method):
    mesh = ss.load_mesh(path)
    dec = ss.decompose(mesh, method=method, **ss.METHODS[method].quick_params)
    V = dec.synthesize()
    scale = np.abs(mesh.vertices).max()
    assert np.abs(V - mesh.vertices).max() < 1e-10 * scale
    assert np.all(np.isfinite(dec.bands))
    # the bands are not trivially zero: the flow moved the shape
    assert dec.band_energies.sum() > 1e-4 * np.abs(dec.residual).sum() / len(mesh.vertices)


def test_identity_holds_for_an_arbitrary_trajectory():
    """Summation by parts: sum Phi_k + R = u_0 whatever the states are."""
    rng = np.random.default_rng(3)
    n, steps = 50, 9
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 1.0, steps))])
    states = [FlowState(k, t, rng.normal(size=(n, 3)) * 10) for k, t in enumerate(times)]
    result = spectral_bands(iter(states), np.ones(n), steps, 4)
    recon = result.bands.sum(axis=0) + result.residual
    assert np.abs(recon - states[0].u).max() < 1e-11 * np.abs(states[0].u).max()
    assert result.bands.shape == (4, n, 3)
    assert result.band_steps.tolist() == [[0, 1], [2, 3], [4, 5], [6, 7]]


@pytest.mark.parametrize("bands", [9, 4, 1])
def test_bands_and_spectrum_are_their_definitions(bands):
    """Against method.md's formulas written out: v_k = (u_k - u_{k-1}) / (t_k - t_{k-1}),
    phi_k = t_k (v_{k+1} - v_k), each band the sum of its components, S(t_k) = sum_i m_i |phi_k,i|,
    with one component a band (written at once) and several (added up); the states left as given."""
    rng = np.random.default_rng(5)
    n, steps = 40, 10
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.5, steps))])
    states = [FlowState(k, t, rng.normal(size=(n, 3))) for k, t in enumerate(times)]
    given = [s.u.copy() for s in states]
    mass = rng.uniform(0.5, 2.0, n)
    result = spectral_bands(iter(states), mass, steps, bands)
    u = np.array(given)
    v = (u[1:] - u[:-1]) / np.diff(times)[:, None, None]
    phi = times[1:-1, None, None] * (v[1:] - v[:-1])  # (steps - 1, n, 3)
    of_band = np.array_split(np.arange(steps - 1), bands)
    np.testing.assert_allclose(result.bands, [phi[ks].sum(axis=0) for ks in of_band], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(result.spectrum, (mass * np.linalg.norm(phi, axis=2)).sum(axis=1), rtol=1e-12)
    np.testing.assert_allclose(result.residual, u[-2] - times[-2] * v[-1], rtol=1e-12, atol=1e-12)
    assert all(np.array_equal(s.u, g) for s, g in zip(states, given, strict=True))


def test_linear_decay_puts_everything_in_one_component():
    """u(t) = (1 - lambda t)^+ f: phi is a delta at 1/lambda (method.md section 1)."""
    n, lam = 10, 4.0
    f = np.random.default_rng(4).normal(size=(n, 3))
    times = np.linspace(0, 0.5, 11)  # 1/lambda = 0.25 is t_5
    states = [FlowState(k, t, max(1 - lam * t, 0.0) * f) for k, t in enumerate(times)]
    result = spectral_bands(iter(states), np.ones(n), 10, 9)
    assert np.argmax(result.spectrum) == 4  # component k=5 sits at index 4
    assert result.spectrum[4] == pytest.approx(result.spectrum.sum(), rel=1e-12)
    np.testing.assert_allclose(result.bands[4], f, atol=1e-12)
