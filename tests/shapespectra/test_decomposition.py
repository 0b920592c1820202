"""Decompositions: what decompose returns, files, progress, the flow API."""

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.operators import Geometry, face_areas
from shapespectra.testing import noisy_icosphere, normal_error


@pytest.fixture(scope="module")
def dec_m1(cow) -> ss.Decomposition:
    return ss.decompose(cow, method="m1", steps=17, bands=8)


def test_bands_and_their_table(cow, dec_m1):
    t = dec_m1.spectrum_times
    assert len(t) == len(dec_m1.spectrum) == 16
    assert np.all(np.diff(t) > 0)
    assert dec_m1.bands.shape == (8, len(cow.vertices), 3) and dec_m1.table.channels == 3
    assert dec_m1.band_steps[0, 0] == 0 and dec_m1.band_steps[-1, 1] == 15
    assert np.all(dec_m1.band_steps[1:, 0] == dec_m1.band_steps[:-1, 1] + 1)
    np.testing.assert_array_equal(dec_m1.band_times[:, 0], t[dec_m1.band_steps[:, 0]])
    np.testing.assert_allclose(dec_m1.band_energies.sum(), dec_m1.spectrum.sum())
    m3 = ss.decompose(cow, method="m3", steps=6)
    assert m3.bands.shape == (5, len(cow.vertices), 1) and m3.table.has_base
    assert m3.base.shape == m3.direction.shape == (len(cow.vertices), 3)
    np.testing.assert_allclose(np.linalg.norm(m3.direction, axis=1), 1.0, atol=1e-12)


def test_gains_are_linear_in_the_bands(dec_m1, cow):
    """f0 + sum (g_b - 1) band_b: the re-filter formula the service uses."""
    g = np.linspace(0.0, 2.0, dec_m1.n_bands)
    V = dec_m1.synthesize(g)
    scale = dec_m1.normalization["scale"]
    expected = cow.vertices + scale * np.tensordot(g - 1, dec_m1.bands, axes=1)
    assert np.abs(V - expected).max() < 1e-10 * np.abs(cow.vertices).max()
    lowpass = {"kind": "lowpass", "cutoff": dec_m1.band_times[3, 0]}
    np.testing.assert_array_equal(dec_m1.gains(transfer=lowpass), [0, 0, 0, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(
        dec_m1.synthesize(transfer=lowpass), dec_m1.synthesize([0, 0, 0, 1, 1, 1, 1, 1])
    )


@pytest.mark.parametrize("method", ["m1", "m3", "lb"])
def test_npz_round_trip(cow, tmp_path, method):
    params = {"k": 30} if method == "lb" else {"steps": 6}
    dec = ss.decompose(cow, method=method, **params)
    path = tmp_path / "dec.npz"
    dec.save(path)
    back = ss.Decomposition.load(path)
    assert back.method == method and back.params == dec.params and back.mesh_hash == cow.hash
    for name in ("bands", "residual", "band_times", "band_steps", "spectrum", "spectrum_times", "faces"):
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
    with pytest.raises(ss.DecompositionFileError, match="not a ShapeSpectra decomposition"):
        ss.Decomposition.load(tmp_path / "junk.npz")
    with pytest.raises(ss.DecompositionFileError, match="no such file"):
        ss.Decomposition.load(tmp_path / "missing.npz")


def test_progress_is_reported_every_step(cow):
    calls = []
    ss.decompose(cow, method="m1", steps=7, progress=lambda step, total: calls.append((step, total)))
    assert calls == [(k, 7) for k in range(1, 8)]


@pytest.mark.slow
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
    areas = face_areas(states[0].u, cow.faces)
    assert areas.sum() == pytest.approx(1.0)


def test_lb_bands_are_ordered_fine_to_coarse(cow):
    dec = ss.decompose(cow, method="lb", k=48, bands=6)
    assert dec.bands.shape == (7, len(cow.vertices), 3)  # the remainder, then 6 groups
    assert np.all(np.diff(dec.spectrum_times) > 0)
    # dropping the fine bands smooths: the surface area decreases
    area = face_areas
    smooth = dec.synthesize([0, 0, 0, 0, 1, 1, 1])
    assert area(smooth, cow.faces).sum() < area(cow.vertices, cow.faces).sum()


def test_lb_finest_band_is_what_its_eigenvectors_do_not_span(cow):
    """Band 0 is M-orthogonal to every one of the k eigenvectors, the residual is the mesh's
    area-weighted centroid (its constant mode), and the rest are the eigenvectors' projections."""
    from shapespectra.harmonics import manifold_harmonics

    geom = Geometry.from_mesh(cow.vertices, cow.faces)
    dec = ss.decompose(cow, method="lb", k=48, bands=6)
    _, vectors = manifold_harmonics(geom, 48)
    remainder = dec.bands[0]
    size = np.abs(remainder).max()
    assert size > 1e-3 * np.abs(geom.V).max()  # 48 vectors leave much of a cow unspanned
    assert np.abs(vectors.T @ (geom.mass[:, None] * remainder)).max() < 1e-10 * size
    np.testing.assert_allclose(dec.residual, np.broadcast_to(dec.residual[0], dec.residual.shape), atol=1e-12)
    np.testing.assert_allclose(dec.residual[0], geom.mass @ geom.V / geom.mass.sum(), atol=1e-12)
    spanned = vectors @ (vectors.T @ (geom.mass[:, None] * geom.V)) - dec.residual
    np.testing.assert_allclose(dec.bands[1:].sum(axis=0), spanned, atol=1e-11)
    assert dec.spectrum_times[0] == pytest.approx(dec.spectrum_times[1] / 2)


def test_lb_smooth_takes_a_noisy_sphere_to_the_sphere():
    """1 % radial noise on an icosphere: the Smooth preset drops the finest bands, the remainder
    above the 200 eigenvectors among them, and the face normals come within 3 degrees of the
    clean sphere's (the input's are 13 degrees off)."""
    V, F = noisy_icosphere()
    noisy = normal_error(V, F)
    assert noisy > 12
    dec = ss.decompose(V, F, method="lb")
    assert normal_error(dec.synthesize(dec.table.presets()["smooth"]), F) < 3
    # with the remainder kept, the noise above the 200 eigenvectors stays
    kept = dec.table.presets()["smooth"]
    kept[0] = 1.0
    assert normal_error(dec.synthesize(kept), F) > 0.8 * noisy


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
