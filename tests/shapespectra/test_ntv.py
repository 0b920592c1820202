"""``ntv``, spectral TV of the face normals: facts it must obey (docs/method.md, "ntv")."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.methods import ntv
from shapespectra.operators import Geometry
from shapespectra.testing import noisy_icosphere, normal_error
from tests.conftest import COW, DATA, random_similarity

FAST = {"components": 6, "iterations": 40, "shrink": 0.6}
"""Few components and inner iterations: the identities below hold whatever the iteration did."""


def bumpy_sphere(seed: int, subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """An icosphere with random radial bumps: every face's normal differs, no symmetry."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    V = np.asarray(sphere.vertices)
    V = V * (1 + 0.08 * np.random.default_rng(seed).standard_normal(len(V)))[:, None]
    return V, np.asarray(sphere.faces)


def energy_share(spectrum: np.ndarray, count: int) -> float:
    """The share of the spectrum's energy in its ``count`` largest components."""
    return float(np.sort(spectrum)[::-1][:count].sum() / spectrum.sum())


def test_in_the_registry_with_bands_on_faces_and_its_own_synthesis():
    method = ss.METHODS["ntv"]
    assert (method.bands_on, method.own_synthesis, method.channels, method.has_base) == (
        "faces",
        True,
        3,
        False,
    )
    assert not isinstance(method, ss.FlowMethod)


def test_a_cube_is_two_components_and_its_smooth_keeps_it_a_cube():
    """A cube's normals are piecewise constant and an eigenfunction of the TV: on a side of
    length ``s`` the subgradient is ``2 sqrt(2) / s`` times the normal (its four neighbours' normals
    cancel), so the first solution is ``(1 - 2 sqrt(2) alpha / s)`` times the normals and the second,
    with the subgradient carried to the next alpha, the normals themselves. Smooth, which drops
    the finer half of the bands, leaves the cube as it is: faces flat, edges sharp."""
    box = trimesh.creation.box().subdivide().subdivide()
    V, F = np.asarray(box.vertices), np.asarray(box.faces)
    dec = ss.decompose(V, F, method="ntv")
    shares = dec.spectrum / dec.spectrum.sum()
    first = 1 - 2 * np.sqrt(2) * 0.05 * np.sqrt(6)  # unit area: s = 1 / sqrt(6)
    assert shares[-1] == pytest.approx(first, abs=2e-3) and shares[-2] == pytest.approx(1 - first, abs=2e-3)
    normals = ntv.unit_face_normals(V, F)
    smooth = dec.synthesize(dec.table.presets()["smooth"])
    turned = np.degrees(
        np.arccos(np.clip(np.einsum("fc,fc->f", ntv.unit_face_normals(smooth, F), normals), -1, 1))
    )
    assert turned.max() < 0.01 and np.abs(smooth - V).max() < 1e-4


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_bands_and_the_residual_sum_to_the_normals(seed):
    V, F = bumpy_sphere(seed)
    dec = ss.decompose(V, F, method="ntv", bands=3, **FAST)
    normals = ntv.unit_face_normals(Geometry.from_mesh(V, F).V, F)
    assert dec.bands.shape == (4, len(F), 3)  # the remainder, then the 3 groups of components
    assert np.all(dec.residual == 0)
    np.testing.assert_allclose(dec.bands.sum(axis=0), normals, rtol=0, atol=1e-13)
    np.testing.assert_allclose(dec.f0, normals, rtol=0, atol=1e-13)
    assert np.abs(dec.bands).max() > 0.1  # the bands hold the normals, not only the residual


@pytest.mark.parametrize("mesh", ["cow", "bumpy"])
def test_all_pass_returns_the_input(cow, mesh):
    V, F = (cow.vertices, cow.faces) if mesh == "cow" else bumpy_sphere(3)
    dec = ss.decompose(V, F, method="ntv", **FAST)
    size = np.ptp(V, axis=0).max()
    assert np.abs(dec.synthesize() - V).max() < 1e-8 * size
    assert np.abs(dec.synthesizer().vertices(np.ones(dec.n_bands)) - V).max() < 1e-8 * size
    # and a filter moves it
    assert np.abs(dec.synthesize(np.linspace(0, 2, dec.n_bands)) - V).max() > 1e-3 * size


def test_rotating_the_input_rotates_the_bands_and_the_output(cow):
    s, R, b = random_similarity(11)
    V, F = cow.vertices, cow.faces
    gains = np.random.default_rng(4).permutation([0.0, 2.5, 1.0, 0.5, 1.5])
    plain = ss.decompose(V, F, method="ntv", bands=4, **FAST)
    moved = ss.decompose(s * V @ R.T + b, F, method="ntv", bands=4, **FAST)
    np.testing.assert_allclose(moved.bands, plain.bands @ R.T, rtol=0, atol=1e-8)
    size = s * np.ptp(V, axis=0).max()
    expected = s * plain.synthesize(gains) @ R.T + b
    assert np.abs(moved.synthesize(gains) - expected).max() < 1e-8 * size
    assert np.abs(moved.synthesize(gains) - (s * V @ R.T + b)).max() > 1e-3 * size


@pytest.mark.parametrize("schedule", ["geometric", "constant"])
def test_a_sphere_is_two_components(schedule):
    """The normal field of a sphere of radius r is an eigenfunction of the TV: on a fine
    near-equilateral mesh ``sum_e l_e |n_i - n_j|`` is ``2 / r`` per unit area (the edge sum's,
    sqrt(2) times the continuum's ``sqrt(2) / r``), so the first solution is ``(1 - 2 alpha / r) n``
    and, with the subgradient carried to the next alpha (``v = (g - u) alpha_2 / alpha_1``), the
    second is ``n`` itself: two components, ``1 - 2 alpha / r`` and ``2 alpha / r``, nothing after.
    Adding ``f - u`` whatever alpha does would overshoot, ``(1 + 2 (alpha_1 - alpha_2) / r) n``."""
    sphere = trimesh.creation.icosphere(subdivisions=3)
    dec = ss.decompose(np.asarray(sphere.vertices), np.asarray(sphere.faces), method="ntv", schedule=schedule)
    first = 1 - 2 * 0.05 * np.sqrt(4 * np.pi)  # unit area: r = 1 / sqrt(4 pi)
    coarse, second = (np.linalg.norm(dec.bands[i], axis=1) for i in (-1, -2))
    assert np.abs(coarse - first).max() < 0.01 and np.abs(second - (1 - first)).max() < 0.01
    assert np.abs(dec.bands[:-2]).max() < 1e-3
    np.testing.assert_allclose(dec.spectrum_times[-1], 0.05)


@pytest.mark.parametrize("kernels", ["numpy", "compiled"])
def test_a_flat_grid_asked_to_tilt_tilts(kernels, monkeypatch):
    """A 21 x 21 grid in z = 0 whose filtered normals lean 30 degrees towards -y: the target
    gradients map the plane into the plane orthogonal to the normals, so the grid comes back a
    plane tilted by 30 degrees (projected along the derivative direction instead, it stays flat)."""
    x, y = np.meshgrid(np.linspace(0, 1, 21), np.linspace(0, 1, 21))
    V = np.column_stack([x.ravel(), y.ravel(), np.zeros(441)])
    at = np.arange(441).reshape(21, 21)
    a, b, c, d = at[:-1, :-1].ravel(), at[:-1, 1:].ravel(), at[1:, 1:].ravel(), at[1:, :-1].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    tilt = np.radians(30)
    asked = np.tile([0.0, -np.sin(tilt), np.cos(tilt)], (len(F), 1))
    monkeypatch.setenv("SHAPESPECTRA_KERNELS", kernels)  # either right-hand side
    got = ntv.unit_face_normals(ntv.NormalReconstruction(V, F, 1e-3)(asked), F)
    angles = np.degrees(np.arccos(np.clip(got @ [0, 0, 1], -1, 1)))
    assert np.abs(angles - 30).max() < 1
    assert np.degrees(np.arccos(np.clip(got @ asked[0], -1, 1))).max() < 1
    # the screening pulls towards the input: a strong one keeps the grid nearer its plane (5
    # degrees on average at eps = 100; more at the border, whose vertices have less mass)
    held = ntv.unit_face_normals(ntv.NormalReconstruction(V, F, 100.0)(asked), F)
    assert np.degrees(np.arccos(np.clip(held @ [0, 0, 1], -1, 1))).mean() < 10


def test_on_a_noisy_sphere_the_finest_bands_hold_the_noise():
    """1 % radial noise on an icosphere: Smooth brings the face normals at least a quarter closer
    to the clean sphere's, turning the finest bands down brings them closer, turning them up takes
    them away, and the coarsest band alone is nearly the sphere."""
    V, F = noisy_icosphere()
    noisy = normal_error(V, F)
    dec = ss.decompose(V, F, method="ntv")
    B = dec.n_bands
    assert normal_error(dec.synthesize(dec.table.presets()["smooth"]), F) < 0.75 * noisy
    down, up = (normal_error(dec.synthesize(np.r_[np.full(8, g), np.ones(B - 8)]), F) for g in (0.0, 2.0))
    assert down < noisy < up
    assert normal_error(dec.synthesize(np.r_[np.zeros(B - 1), 1.0]), F) < 0.3 * noisy


def test_the_components_do_not_move_when_the_cap_is_raised():
    """At the defaults the inner problems are converged: with 4 times the iterations and a tenth
    of the tolerance, every component and the spectrum's shares move by less than 2 % and 0.01."""
    V, F = bumpy_sphere(8, 4)
    dec = ss.decompose(V, F, method="ntv")
    more = ss.decompose(V, F, method="ntv", iterations=8000, tol=1e-5)
    geom = Geometry.from_mesh(V, F)

    def size(bands):
        return np.sqrt(np.einsum("bfc,bfc,f->b", bands, bands, geom.areas))

    assert np.all(size(dec.bands - more.bands) <= 0.02 * size(more.bands))
    shares = dec.spectrum / dec.spectrum.sum() - more.spectrum / more.spectrum.sum()
    assert np.abs(shares).max() < 0.01


def test_the_compiled_and_the_numpy_iterations_agree():
    V, F = bumpy_sphere(5)
    geom = Geometry.from_mesh(V, F)
    params = ss.resolve_params("ntv", **FAST)
    compiled = ntv.normal_tv_bands(geom, params, compiled=True)
    plain = ntv.normal_tv_bands(geom, params, compiled=False)
    np.testing.assert_allclose(compiled.bands, plain.bands, rtol=0, atol=1e-10)


def test_saved_and_loaded_it_synthesises_the_same(tmp_path):
    V, F = bumpy_sphere(6)
    dec = ss.decompose(V, F, method="ntv", bands=4, **FAST)
    dec.save(tmp_path / "d.npz")
    again = ss.Decomposition.load(tmp_path / "d.npz")
    assert (again.table.bands_on, again.table.own_synthesis) == ("faces", True)
    gains = [0.0, 1.0, 2.0, 0.5, 1.5]
    np.testing.assert_allclose(again.synthesize(gains), dec.synthesize(gains), rtol=0, atol=1e-12)


def test_its_bands_have_no_displacements():
    dec = ss.decompose(*bumpy_sphere(7), method="ntv", bands=2, **FAST)
    with pytest.raises(ss.ParameterError, match="not affine"):
        dec.synthesizer().displacement(0)


def test_bad_parameters_are_refused():
    with pytest.raises(ss.ParameterError, match="bands"):
        ss.resolve_params("ntv", components=4, bands=5)
    with pytest.raises(ss.ParameterError, match="shrink"):
        ss.resolve_params("ntv", shrink=1.5)


@pytest.mark.parametrize(
    "path",
    [COW, *(DATA / name for name in ("bob.off", "cheburashka.obj", "fandisk.obj", "homer.obj"))],
    ids=lambda p: p.name,
)
def test_decomposes_every_bundled_mesh(path):
    mesh = ss.load_mesh(path)
    dec = ss.decompose(mesh, method="ntv", components=3, iterations=20)
    size = np.ptp(mesh.vertices, axis=0).max()
    assert np.all(np.isfinite(dec.bands)) and np.all(np.isfinite(dec.spectrum))
    assert np.abs(dec.synthesize() - mesh.vertices).max() < 1e-8 * size
    assert np.all(np.isfinite(dec.synthesize(np.linspace(0, 2, dec.n_bands))))


def test_the_command_line_decomposes_and_filters(tmp_path, capsys, monkeypatch):
    from tests.shapespectra.test_cli import in_process

    args = ("decompose", str(COW), "-m", "ntv", "--components", "4", "--iterations", "20", "-o", "c.npz")
    code, out, err = in_process(capsys, monkeypatch, tmp_path, *args)
    assert code == 0 and "5 bands of 2,903 vertices (ntv)" in out, err
    code, out, err = in_process(capsys, monkeypatch, tmp_path, "filter", "c.npz", "--allpass", "-o", "a.ply")
    assert code == 0, err
    cow = ss.load_mesh(COW)
    back = ss.load_mesh(tmp_path / "a.ply")  # the input back, to float32 (the file's precision)
    np.testing.assert_allclose(back.vertices, cow.vertices, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(back.faces, cow.faces)
    code, out, err = in_process(
        capsys, monkeypatch, tmp_path, "filter", "c.npz", "--gains", "0,0,1,1,1", "-o", "s.ply"
    )
    assert code == 0 and ss.load_mesh(tmp_path / "s.ply").hash != cow.hash, err


def test_the_face_graph_of_two_triangles():
    """Two triangles folded along their shared edge (0, 0, 0)-(2, 0, 0): one interior edge, of
    length 2, ``D = [[1, -1]]``; the four boundary edges have no term."""
    V = np.array([[0.0, 0, 0], [2, 0, 0], [1, 1, 0], [1, 0, 1]])
    F = np.array([[0, 1, 2], [1, 0, 3]])
    graph = ntv.FaceGraph.of(V, F)
    assert graph.first.tolist() == [0] and graph.second.tolist() == [1] and graph.lengths.tolist() == [2.0]
    assert graph.matrix().toarray().tolist() == [[1.0, -1.0]] and graph.norm2 == 2.0
    normals = ntv.unit_face_normals(V, F)
    np.testing.assert_allclose(normals, [[0, 0, 1], [0, 1, 0]], atol=1e-15)  # (b - a) x (c - a), unit
