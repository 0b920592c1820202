"""method.md section 6: a sphere is an eigenfunction of m1 and m2; m3 leaves it in the residual.

A unit-area sphere has r^2 = 1/(4 pi): m1 vanishes at t* = r^2/sqrt(2), m2 (P = 3) at half that.

The semi-implicit lagged step solves the eigen-decay exactly in the recursion
rho_{k+1} = rho_k^2 / (rho_k + dt lambda) for the radius ratio rho: each step falls short of the
linear decay by (dt lambda)^2 / (rho + dt lambda), so with dt = t*/51 the radius trails the line
1 - t/t* by up to 0.03 at 0.8 t* and the spectrum peaks just after t* (about 1.09 t*, as
method.md measured).
"""

import numpy as np
import pytest

import shapespectra as ss

T_STAR = {"m1": 1 / (4 * np.pi) / np.sqrt(2), "m2": 1 / (4 * np.pi) / (2 * np.sqrt(2))}


def radius_ratio(states) -> tuple[np.ndarray, np.ndarray]:
    t = np.array([s.t for s in states])
    r = np.array([np.linalg.norm(s.u, axis=1).mean() for s in states])
    return t, r / r[0]


@pytest.fixture(scope="module", params=["m1", "m2"])
def sphere_flow(request, icosphere):
    method = request.param
    V, F = icosphere
    t_star = T_STAR[method]
    params = dict(method=method, schedule="uniform", dt=t_star / 51, steps=62, eps=1e-6)
    flow = ss.flow(V, F, **params)
    states = list(flow)
    dec = ss.decompose(V, F, **params)
    return method, t_star, states, dec, flow


def test_radius_decays_linearly(sphere_flow):
    method, t_star, states, _, _ = sphere_flow
    t, rho = radius_ratio(states)
    early = t <= 0.8 * t_star
    assert np.abs(rho[early] - (1 - t[early] / t_star)).max() < 0.035
    # the exact recursion of the semi-implicit step, with the continuum eigenvalue
    dt_lambda = (t[1] - t[0]) / t_star
    predicted = [1.0]
    for _ in range(early.sum() - 1):
        predicted.append(predicted[-1] ** 2 / (predicted[-1] + dt_lambda))
    assert np.abs(rho[early] - predicted).max() < 0.006


def test_shape_stays_a_sphere(sphere_flow):
    _, t_star, states, _, _ = sphere_flow
    for s in states:
        if s.t <= 0.8 * t_star:
            r = np.linalg.norm(s.u, axis=1)
            assert r.std() < 0.01 * r.mean()


def test_spectrum_peaks_at_the_vanishing_time(sphere_flow):
    method, t_star, _, dec, _ = sphere_flow
    peak = dec.spectrum_times[np.argmax(dec.spectrum)]
    assert abs(peak - t_star) < 0.15 * t_star
    near = np.abs(dec.spectrum_times - t_star) <= 0.1 * t_star
    assert dec.spectrum[near].sum() > 0.7 * dec.spectrum.sum()


def test_m2_vanishes_twice_as_fast_as_m1(icosphere):
    V, F = icosphere
    dt = T_STAR["m1"] / 51
    t1, rho1 = radius_ratio(list(ss.flow(V, F, method="m1", schedule="uniform", dt=dt, steps=20, eps=1e-6)))
    t2, rho2 = radius_ratio(list(ss.flow(V, F, method="m2", schedule="uniform", dt=dt, steps=20, eps=1e-6)))
    slope1 = np.polyfit(t1, rho1, 1)[0]
    slope2 = np.polyfit(t2, rho2, 1)[0]
    assert slope2 / slope1 == pytest.approx(2.0, rel=0.05)


def test_m2_stops_cleanly_when_the_sphere_collapses(icosphere):
    """Only m2's mass matrix vanishes; the flow stops before the system turns singular."""
    V, F = icosphere
    params = dict(method="m2", schedule="uniform", dt=T_STAR["m2"] / 51, steps=62, eps=1e-6)
    flow = ss.flow(V, F, **params)
    states = list(flow)
    dec = ss.decompose(V, F, **params)
    assert flow.stop_reason is not None and "min_area_ratio" in flow.stop_reason
    assert dec.stop_reason == flow.stop_reason
    assert len(states) - 1 < 62
    assert all(np.all(np.isfinite(s.u)) for s in states)
    assert np.all(np.isfinite(dec.bands)) and np.all(np.isfinite(dec.residual))
    # the bands up to the stop still reconstruct the input exactly
    V0 = states[0].u * dec.normalization["scale"] + dec.normalization["center"]
    assert np.abs(dec.synthesize() - V0).max() < 1e-10
