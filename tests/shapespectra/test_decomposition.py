"""Decompositions: parameters, filters, files, progress, the flow API."""

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.filters import Transfer, gains_from_transfer


@pytest.fixture(scope="module")
def dec_m1(cow) -> ss.Decomposition:
    return ss.decompose(cow, method="m1", steps=17, bands=8)


def test_params_have_every_default_filled(cow):
    dec = ss.decompose(cow, method="m3", steps=6)
    assert dec.params == {
        "steps": 6,
        "dt": 1e-5,
        "t_end": 1e-2,
        "schedule": "geometric",
        "eps": 5e-2,
        "bands": 5,
        "base_steps": 3,
        "base_dt": 1e-3,
    }
    assert dec.bands.shape == (5, len(cow.vertices), 1)
    assert dec.base.shape == dec.direction.shape == (len(cow.vertices), 3)
    np.testing.assert_allclose(np.linalg.norm(dec.direction, axis=1), 1.0, atol=1e-12)


def test_band_times_and_steps_are_consistent(dec_m1):
    t = dec_m1.spectrum_times
    assert len(t) == len(dec_m1.spectrum) == 16
    assert np.all(np.diff(t) > 0)
    assert dec_m1.band_steps[0, 0] == 0 and dec_m1.band_steps[-1, 1] == 15
    assert np.all(dec_m1.band_steps[1:, 0] == dec_m1.band_steps[:-1, 1] + 1)
    np.testing.assert_array_equal(dec_m1.band_times[:, 0], t[dec_m1.band_steps[:, 0]])
    np.testing.assert_allclose(dec_m1.band_energies.sum(), dec_m1.spectrum.sum())


def test_geometric_and_uniform_schedules(cow):
    geo = ss.decompose(cow, method="m1", steps=5, dt=1e-4, t_end=1e-2)
    np.testing.assert_allclose(geo.spectrum_times, np.geomspace(1e-4, 1e-2, 5)[:-1])
    uni = ss.decompose(cow, method="m1", steps=5, dt=1e-3, schedule="uniform")
    np.testing.assert_allclose(uni.spectrum_times, [1e-3, 2e-3, 3e-3, 4e-3])
    assert uni.params["t_end"] == pytest.approx(5e-3)


@pytest.mark.parametrize(
    "params, name, message",
    [
        ({"method": "m4"}, "method", "must be one of naive, m1, m2, m3, lb"),
        ({"dt": -1.0}, "dt", "greater than 0"),
        ({"steps": 1}, "steps", "greater than or equal to 2"),
        ({"schedule": "log"}, "schedule", "'uniform' or 'geometric'"),
        ({"bands": 40, "steps": 10}, "bands", "at most steps - 1 = 9"),
        ({"dt": 0.1, "t_end": 0.01}, "t_end", "greater than dt"),
        ({"method": "m2", "p": 4}, "p", "1, 2 or 3"),
        ({"method": "m1", "k": 10}, "k", "not a parameter of m1"),
        ({"method": "lb", "k": 1}, "k", "greater than or equal to 2"),
        ({"method": "m3", "base_steps": -1}, "base_steps", "greater than or equal to 0"),
        ({"schedule": "uniform", "dt": 1e-3, "t_end": 1.0}, "t_end", "not both"),
    ],
)
def test_parameter_errors_name_the_parameter_and_range(cow, params, name, message):
    with pytest.raises(ss.ParameterError, match=message) as info:
        ss.decompose(cow, **{"method": "m1", **params})
    assert info.value.name == name
    assert str(info.value).startswith(f"{name}:")


def test_wrong_gains_are_refused(dec_m1):
    for gains, message in [
        ([1.0] * 7, "exactly 8 values"),
        ([np.nan] * 8, "finite"),
        ([np.inf] + [1.0] * 7, "finite"),
        ([1e9] * 8, "within"),
        ("abc", "numbers"),
    ]:
        with pytest.raises(ss.ParameterError, match=message):
            dec_m1.synthesize(gains)


def test_gains_are_linear_in_the_bands(dec_m1, cow):
    """f0 + sum (g_b - 1) band_b: the re-filter formula the service uses."""
    g = np.linspace(0.0, 2.0, dec_m1.n_bands)
    V = dec_m1.synthesize(g)
    scale = dec_m1.normalization["scale"]
    expected = cow.vertices + scale * np.tensordot(g - 1, dec_m1.bands, axes=1)
    assert np.abs(V - expected).max() < 1e-10 * np.abs(cow.vertices).max()


def test_transfer_functions_become_band_gains(dec_m1):
    t = dec_m1.spectrum_times
    cutoff = t[dec_m1.band_steps[3, 0]]  # the first step of band 3
    low = dec_m1.gains(transfer={"kind": "lowpass", "cutoff": cutoff})
    np.testing.assert_array_equal(low, [0, 0, 0, 1, 1, 1, 1, 1])
    high = dec_m1.gains(transfer={"kind": "highpass", "cutoff": cutoff})
    np.testing.assert_array_equal(high, 1 - low)
    t1, t2 = t[dec_m1.band_steps[2, 0]], t[dec_m1.band_steps[4, 1]]
    ex = dec_m1.gains(transfer={"kind": "bandpass", "t1": t1, "t2": t2, "gain": 2.0, "stop": 1.0})
    np.testing.assert_array_equal(ex, [1, 1, 2, 2, 2, 1, 1, 1])
    stop = dec_m1.gains(transfer={"kind": "bandstop", "t1": t1, "t2": t2})
    np.testing.assert_array_equal(stop, [1, 1, 0, 0, 0, 1, 1, 1])
    # piecewise-linear: the mean of H over each band's two steps
    curve = Transfer(kind="piecewise", points=[(t[0], 0.0), (t[-1], 1.0)])
    gains = gains_from_transfer(curve, t, dec_m1.band_steps)
    expected = [np.interp(t[a : b + 1], [t[0], t[-1]], [0, 1]).mean() for a, b in dec_m1.band_steps]
    np.testing.assert_allclose(gains, expected)
    assert np.all(np.diff(gains) > 0)


@pytest.mark.parametrize(
    "transfer, message",
    [
        ({"kind": "lowpass"}, "needs cutoff"),
        ({"kind": "bandpass", "t1": 2.0, "t2": 1.0}, "t2 must not be below t1"),
        ({"kind": "piecewise", "points": [(1.0, 0.0), (0.5, 1.0)]}, "strictly increasing"),
        ({"kind": "notch", "cutoff": 1.0}, "transfer.kind"),
        ({"kind": "lowpass", "cutoff": 1.0, "gain": 1e6}, "transfer.gain"),
    ],
)
def test_bad_transfer_functions_are_refused(dec_m1, transfer, message):
    with pytest.raises(ss.ParameterError, match=message):
        dec_m1.synthesize(transfer=transfer)


@pytest.mark.parametrize("method", ["m1", "m3", "lb"])
def test_npz_round_trip(cow, tmp_path, method):
    params = {"k": 30} if method == "lb" else {"steps": 6}
    dec = ss.decompose(cow, method=method, **params)
    path = tmp_path / "dec.npz"
    dec.save(path)
    back = ss.Decomposition.load(path)
    assert back.method == method and back.params == dec.params and back.mesh_hash == cow.hash
    for name in ("bands", "residual", "band_times", "band_steps", "spectrum", "faces"):
        np.testing.assert_array_equal(getattr(back, name), getattr(dec, name))
    g = np.linspace(0, 2, dec.n_bands)
    np.testing.assert_array_equal(back.synthesize(g), dec.synthesize(g))
    np.load(path, allow_pickle=False)  # nothing in it needs pickle


def test_loading_a_foreign_file_is_a_clear_error(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(ss.DecompositionFileError, match="not a ShapeSpectra decomposition"):
        ss.Decomposition.load(path)
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(ss.DecompositionFileError):
        ss.Decomposition.load(tmp_path / "junk.npz")


def test_progress_is_reported_every_step(cow):
    calls = []
    ss.decompose(cow, method="m1", steps=7, progress=lambda step, total: calls.append((step, total)))
    assert calls == [(k, 7) for k in range(1, 8)]


def test_lb_progress_counts_eigenpairs_slice_by_slice(cow):
    calls = []
    ss.decompose(cow, method="lb", k=250, progress=lambda done, total: calls.append((done, total)))
    done = [d for d, _ in calls]
    assert {t for _, t in calls} == {251}
    assert len(calls) >= 4 and done == sorted(done) and done[-1] == 251 and done[-2] == 250


def test_flow_yields_states_in_normalised_units(cow):
    flow = ss.flow(cow, method="m1", steps=4)
    states = list(flow)
    assert [s.step for s in states] == [0, 1, 2, 3, 4]
    assert states[0].t == 0.0 and states[-1].t == pytest.approx(0.1)
    assert flow.params["steps"] == 4 and flow.stop_reason is None
    areas = ss.operators.face_areas(states[0].u, cow.faces)
    assert areas.sum() == pytest.approx(1.0)


def test_lb_bands_are_ordered_fine_to_coarse(cow):
    dec = ss.decompose(cow, method="lb", k=48, bands=6)
    assert dec.bands.shape == (6, len(cow.vertices), 3)
    assert np.all(np.diff(dec.spectrum_times) > 0)
    # dropping the fine bands smooths: the surface area decreases
    area = ss.operators.face_areas
    smooth = dec.synthesize([0, 0, 0, 1, 1, 1])
    assert area(smooth, cow.faces).sum() < area(cow.vertices, cow.faces).sum()


def test_raw_arrays_that_need_cleaning_are_refused():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [9, 9, 9]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    with pytest.raises(ss.MeshError, match="clean_mesh"):
        ss.decompose(V, F, method="m1", steps=3)
    assert ss.decompose(V[:4], F, method="m1", steps=3).bands.shape[1] == 4


@pytest.mark.parametrize("p", [1, 2])
def test_m2_with_p_1_and_2_stops_before_collapse(cow, p):
    """P < 3 is not zero-homogeneous and collapses faster; the stop rule keeps it finite."""
    dec = ss.decompose(cow, method="m2", p=p)
    assert np.all(np.isfinite(dec.bands)) and np.all(np.isfinite(dec.residual))
    assert dec.stop_reason is not None and "min_area_ratio" in dec.stop_reason
    assert dec.steps_run < 32 and dec.n_bands == dec.steps_run - 1
    assert np.abs(dec.synthesize() - cow.vertices).max() < 1e-10 * np.abs(cow.vertices).max()


@pytest.mark.parametrize("method", ["m1", "m3"])
def test_memory_estimate_bounds_the_measured_peak(cow, tmp_path, method):
    """A fresh process decomposing a 46k-vertex mesh stays under the estimate the service checks.

    (Its peak is read from ``VmHWM``, which starts afresh at exec; ``ru_maxrss`` would count the
    test process it was started from.)"""
    import json
    import subprocess
    import sys

    import trimesh

    from shapespectra.memory import peak_bytes

    V, F = cow.vertices, cow.faces
    for _ in range(2):
        V, F = trimesh.remesh.subdivide(V, F)
    np.savez(tmp_path / "mesh.npz", V=V, F=F)
    code = (
        "import json, sys, numpy as np, shapespectra as ss; "
        f"d = np.load({str(tmp_path / 'mesh.npz')!r}); "
        f"dec = ss.decompose(d['V'], d['F'], method={method!r}); "
        "hwm = next(line for line in open('/proc/self/status') if line.startswith('VmHWM')); "
        "print(json.dumps({'params': dec.params, 'peak': int(hwm.split()[1]) * 1024}))"
    )
    out = json.loads(
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    )
    estimate = peak_bytes(method, len(V), out["params"])
    assert out["peak"] < estimate < 3 * out["peak"], (out["peak"], estimate)
