"""Real, imperfect triangulations: slivers, T-junctions, near-collinear caps, 44 components.

Each test states a fact that held on clean meshes and checks it where bad triangles used to
break it: no needles under strong gains, no false singular systems, no holes opened at intake,
the linear baseline's spectrum unmoved by slivers. The all-pass identity is checked on every
mesh built here.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import trimesh

import shapespectra as ss
from shapespectra.diagnostics import SPIKE_LIMIT, count_spikes, ring_excess
from shapespectra.errors import FlowError
from shapespectra.flows import tv_weights
from shapespectra.harmonics import manifold_harmonics, spectral_scale
from shapespectra.methods import m3, singular_hint
from shapespectra.operators import Geometry
from shapespectra.solver import BACKENDS, NotPositiveDefinite, SPDSolver, available
from shapespectra.testing import boundary_edges, dust, hand, scanned, with_t_junctions
from tests.conftest import COW, DATA, REAL_MESHES, THIN_MESHES


def all_pass_error(dec: ss.Decomposition, mesh: ss.Mesh) -> float:
    """Largest all-pass error relative to the bounding-box diagonal."""
    diag = np.linalg.norm(np.ptp(mesh.vertices, axis=0))
    return float(np.abs(dec.synthesize(np.ones(dec.n_bands)) - mesh.vertices).max() / diag)


@functools.cache
def mesh_named(name: str) -> ss.Mesh:
    """A real mesh by file name, or ``"<file>+scan"``: that mesh through :func:`scanned`."""
    if name.endswith("+scan"):
        return scanned(mesh_named(name.removesuffix("+scan") + ".obj"))
    return ss.load_mesh(next(p for p in REAL_MESHES + THIN_MESHES if p.name == name))


def test_the_scan_generator_makes_what_it_says():
    scan, cow = mesh_named("cow+scan"), mesh_named(COW.name)
    mass = Geometry.from_mesh(scan.vertices, scan.faces).mass
    assert mass.min() < 1e-5 * np.median(mass)  # vertices of a millionth of the usual mass
    assert scan.area == pytest.approx(cow.area, rel=1e-4)  # the same surface, caps aside
    assert boundary_edges(scan.faces) == 0


# -- 1. no needles -----------------------------------------------------------------------------


def gains_of(dec: ss.Decomposition, which: str) -> np.ndarray:
    """Gains 2 on the finest third of the bands, or the exaggerate preset (2 on the middle)."""
    if which == "exaggerate":
        return dec.table.presets()["exaggerate"]
    position = np.arange(dec.n_bands) / max(dec.n_bands - 1, 1)
    return np.where(position < 1 / 3, 2.0, 1.0)


def slow_but(*quick: str):
    """Every real and scanned mesh as a test parameter, those not in ``quick`` marked slow."""
    names = [p.name for p in REAL_MESHES + THIN_MESHES] + ["cow+scan", "cheburashka+scan"]
    return [pytest.param(n, marks=() if n in quick else pytest.mark.slow) for n in names]


@pytest.mark.parametrize("method", ["m3", "m1"])
@pytest.mark.parametrize("name", slow_but(COW.name, "cow+scan"))
def test_strong_gains_grow_no_needles(name, method):
    mesh = mesh_named(name)
    dec = ss.decompose(mesh, method=method)
    assert all_pass_error(dec, mesh) < 1e-13
    for which in ("finest third x2", "exaggerate"):
        moved = dec.synthesize(gains_of(dec, which))
        excess = ring_excess(mesh.vertices, moved, mesh.faces)
        assert (excess > SPIKE_LIMIT).sum() == 0, f"{which}: worst vertex {excess.max():.1f} edge lengths"
        assert np.median(np.abs(moved - mesh.vertices)) > 0  # the gains did move the shape


@pytest.mark.parametrize("name", [COW.name, "cheburashka.obj", "homer.obj", "cow+scan"])
@pytest.mark.slow
def test_the_papers_offset_direction_is_what_grew_them(name):
    """The same decomposition with the paper's signed offset (``direction="offset"``) grows
    needles on these meshes where ``d`` runs along the surface: the metric sees them."""
    mesh = mesh_named(name)
    dec = ss.decompose(mesh, method="m3", direction="offset")
    assert all_pass_error(dec, mesh) < 1e-13
    moved = dec.synthesize(gains_of(dec, "exaggerate"))
    assert count_spikes(mesh.vertices, moved, mesh.faces) > 0


def test_the_spike_metric_is_measured_against_the_ring():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    V, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    mean_edge = np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1).mean()
    grown = 1.1 * V  # everyone moves the same: no spike
    assert count_spikes(V, grown, F) == 0
    grown[7] = V[7] * (1 + 8 * mean_edge)  # one vertex 8 edge lengths out, its ring 0.1 radius
    excess = ring_excess(V, grown, F)
    assert excess[7] == pytest.approx((8 * mean_edge - 0.1) / mean_edge, rel=1e-9)
    assert count_spikes(V, grown, F) == 1


def test_m3_exaggerates_a_hand_without_needles_at_the_fingertips(monkeypatch):
    """On a coarse hand (thin fingers on a palm) three cMCF steps pull the fingertips in, and the
    base's normal turns from vertex to vertex over each tip's small cap: heights measured along
    it grew needles under an exaggeration (4 vertices up to 15 mean edge lengths beyond their
    ring). Along the base's normals smoothed where the base shrank (``m3.smoothed_directions``)
    there are none; the same decomposition without that smoothing has them."""
    mesh = ss.clean_mesh(*hand())
    assert mesh.report["components"] == 1
    dec = ss.decompose(mesh, method="m3")
    assert all_pass_error(dec, mesh) < 1e-13
    excess = ring_excess(mesh.vertices, dec.synthesize(dec.table.presets()["exaggerate"]), mesh.faces)
    assert excess.max() < SPIKE_LIMIT
    monkeypatch.setattr(m3, "NORMAL_SMOOTHING", 0.0)
    unsmoothed = ss.decompose(mesh, method="m3")
    assert (
        count_spikes(mesh.vertices, unsmoothed.synthesize(dec.table.presets()["exaggerate"]), mesh.faces) > 0
    )


def test_m3_grows_no_needles_at_a_bodys_fingertips_and_toes():
    """The TOSCA body, filtered by m3 and not untangled: its fingertips and toes, where cMCF pulls
    the base in, moved up to 9 mean edge lengths beyond their ring when the heights were measured
    along the base's raw normals; along the smoothed directions no vertex moves 5."""
    mesh = ss.load_mesh(DATA / "michael5.zip")
    dec = ss.decompose(mesh, method="m3")
    for which in ("finest third x2", "exaggerate", "smooth"):
        gains = dec.table.presets()["smooth"] if which == "smooth" else gains_of(dec, which)
        excess = ring_excess(mesh.vertices, dec.synthesize(gains), mesh.faces)
        assert excess.max() < SPIKE_LIMIT, f"{which}: worst vertex {excess.max():.1f} edge lengths"


@pytest.mark.parametrize("name", ["cow.obj", "homer.obj", "cheburashka.obj"])
def test_m3_directions_are_the_bases_normals_where_the_base_did_not_shrink(name):
    """The smoothing acts where cMCF shrank the base (a tip's cap, a thin part): elsewhere the
    direction is the base's normal, within a few degrees."""
    mesh = ss.load_mesh(COW if name == "cow.obj" else DATA / name)
    geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
    with geom.solver() as solver:
        _, directions, _ = m3.m3_base(geom, 3, 1e-3, solver)
        cmcf, _, _ = m3.m3_base(geom, 3, 1e-3, solver, direction="offset")  # the cMCF base itself
    normals = ss.operators.vertex_normals(cmcf, geom.F)
    angle = np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", directions, normals)), 0, 1)))
    kept = ss.operators.lumped_mass(cmcf, geom.F) > 0.5 * geom.mass
    assert kept.mean() > 0.3 and np.median(angle[kept]) < 3


def test_normal_direction_keeps_the_sphere_fact():
    """On a sphere the base is a concentric sphere: the height over it is constant, so the bands
    vanish and the shape stays in the residual (method.md section 6), up to the discretisation
    error of the icosahedron's 12 irregular vertices, which halves with each subdivision."""
    ratios = []
    for subdivisions in (3, 4):
        sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
        dec = ss.decompose(sphere.vertices, sphere.faces, method="m3")
        residual = np.abs(dec.residual)
        assert np.ptp(residual) < 1e-6 * residual.max()
        ratios.append(np.abs(dec.bands).max() / residual.max())
    assert ratios[1] < 3e-3 and ratios[1] < 0.6 * ratios[0]


# -- 2. no false singular systems --------------------------------------------------------------


@pytest.fixture(scope="module")
def dust_mesh() -> ss.Mesh:
    mesh = ss.clean_mesh(*dust(count=44, smallest=1e-4))
    assert mesh.report["components"] == 44
    return mesh


@pytest.mark.parametrize("method", ["m3", "m2", "m1"])
def test_tiny_components_do_not_end_the_flow(dust_mesh, method):
    """44 spheres whose areas span 4 orders of magnitude: the smallest collapse within the
    first steps, their systems all but singular; every solver backend that imports is tried
    before a step is given up, so the flow runs its steps (m2 until the whole shape collapses)."""
    params = ss.resolve_params(method)
    dec = ss.decompose(dust_mesh, method=method)
    assert all_pass_error(dec, dust_mesh) < 1e-13
    assert dec.solver.split(",")[0] in BACKENDS
    if method == "m2":
        assert dec.stop_reason.startswith("the shape had collapsed by t = ")
        assert dec.steps_run >= 20  # PARDISO alone stopped at step 5
    else:
        assert dec.stop_reason is None and dec.steps_run == params["steps"]
        assert dec.n_bands == params["bands"]


def test_a_collapsing_component_stays_where_it_was(dust_mesh):
    """Each step keeps every component's mass-weighted mean; the smallest spheres, all but
    collapsed after the first cMCF steps, used to drift off by hundreds of their radii when the
    factorisation left that mean to rounding, and m3's bands then carried the drift as needles."""
    dec = ss.decompose(dust_mesh, method="m3")
    count, label = Geometry.from_mesh(dust_mesh.vertices, dust_mesh.faces).components
    base = dec.synthesize(np.zeros(dec.n_bands))  # the residual: base plus the height left in it
    for c in range(count):
        part = label == c
        radius = np.linalg.norm(dust_mesh.vertices[part] - dust_mesh.vertices[part].mean(0), axis=1).max()
        offset = np.linalg.norm(base[part].mean(0) - dust_mesh.vertices[part].mean(0))
        assert offset < 0.5 * radius, f"component {c} moved {offset / radius:.1f} radii"
    for which in ("finest third x2", "exaggerate"):
        moved = dec.synthesize(gains_of(dec, which))
        assert count_spikes(dust_mesh.vertices, moved, dust_mesh.faces) == 0, which


def indefinite_system(n: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A tridiagonal symmetric matrix, nonsingular but indefinite: a Cholesky factorisation
    fails on it, an LDL^T or an LU does not. Returns its upper-triangle CSR arrays."""
    diagonal = np.where(np.arange(n) % 7 == 3, -4.0, 4.0)
    upper = sp.csr_matrix(sp.diags([diagonal, np.ones(n - 1)], [0, 1]))
    upper.sort_indices()
    return upper.indptr, upper.indices, upper.data


@pytest.mark.skipif(not available("pardiso"), reason="PARDISO (pypardiso) does not import here")
def test_a_factorisation_pardiso_refuses_goes_to_the_next_backend():
    indptr, indices, data = indefinite_system()
    n = len(indptr) - 1
    with SPDSolver(indptr, indices, n, "pardiso") as solver:
        # the improved two-level factorisation refuses nothing: its factor holds NaN, which the
        # first solve finds, and the same matrix goes to the next backend there
        solver.factor(data)
        b = np.arange(n, dtype=float)[:, None]
        x = solver.solve(b)
        assert solver.backend != "pardiso"
        assert solver.description.startswith(f"pardiso, then {solver.backend} from factorisation 1 (")
        full = sp.csr_matrix((data, indices, indptr), shape=(n, n))
        full = full + sp.triu(full, 1).T
        np.testing.assert_allclose(full @ x, b, atol=1e-12)
        # and stays there: the next factorisation and solve are the next backend's
        solver.factor(data)
        np.testing.assert_allclose(full @ solver.solve(b), b, atol=1e-12)
        assert solver.description.count(", then ") == 1


def test_a_singular_matrix_fails_every_backend_as_a_flow_error():
    indptr, indices, data = indefinite_system()
    data = data.copy()
    data[indptr[5] : indptr[6]] = 0.0  # row 5 of the upper triangle empty: column 5 is then
    data[indptr[4] + 1] = 0.0  # all zero as well, the matrix singular
    solver = SPDSolver(indptr, indices, len(indptr) - 1, "qdldl" if available("qdldl") else "superlu")
    with pytest.raises(NotPositiveDefinite) as caught:
        solver.factor(data)
    assert isinstance(caught.value, FlowError) and isinstance(caught.value, ss.ShapeSpectraError)
    for backend in BACKENDS:
        if available(backend):
            assert backend in str(caught.value)


def test_a_singular_start_names_the_mesh_property_at_fault(dust_mesh):
    """What a flow whose start no backend can factor says about the mesh (the flow raises it
    as a FlowError): which part is at fault and what to change."""
    hint = singular_hint(Geometry.from_mesh(dust_mesh.vertices, dust_mesh.faces))
    smallest = float(hint.split("the smallest ")[1].split(" ")[0])
    assert hint.startswith("the mesh has 44 components")
    assert smallest == pytest.approx(1e-4 / np.geomspace(1e-4, 1, 44).sum(), rel=0.05)
    one = ss.load_mesh(COW)
    assert "components" not in singular_hint(Geometry.from_mesh(one.vertices, one.faces))


# -- 3. m2's defaults fit the flow ---------------------------------------------------------------


def test_m2_defaults_end_just_past_the_spheres_collapse(icosphere):
    """Of all unit-area shapes the sphere lasts longest under m2; its collapse (0.0281 in
    continuous time) falls in the last steps of the default schedule, not a third before its end."""
    params = ss.resolve_params("m2")
    assert 0.0281 < params["t_end"] < 1.3 * 0.0281
    dec = ss.decompose(*icosphere, method="m2")
    assert dec.steps_run >= params["steps"] - 2
    assert all_pass_error(dec, ss.clean_mesh(*icosphere)) < 1e-13


@pytest.mark.parametrize("path", REAL_MESHES + THIN_MESHES, ids=lambda p: p.name)
@pytest.mark.slow
def test_m2_defaults_use_their_steps_on_real_meshes(path):
    mesh = ss.load_mesh(path)
    dec = ss.decompose(mesh, method="m2")
    steps = ss.resolve_params("m2")["steps"]
    assert dec.steps_run >= steps - 3
    if dec.stop_reason is not None:  # an early end is information, worded as such
        assert dec.stop_reason.startswith("the shape had collapsed by t = ")


# -- 4. lb's shift is not set by the worst triangle ------------------------------------------------


def test_slivers_leave_the_spectral_scale_and_the_spectrum_alone():
    clean, scan = mesh_named(COW.name), mesh_named("cow+scan")

    def operators(mesh):
        geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
        K = geom.assembler.full_matrix(geom.assembler.stiffness_data(np.ones(len(geom.F)))).tocsc()
        return geom, K, sp.diags(geom.mass).tocsc()

    geom, K, M = operators(clean)
    bad_geom, bad_K, bad_M = operators(scan)
    ratio = bad_K.diagonal() / bad_M.diagonal()
    assert ratio.max() > 1e9 * np.median(ratio)  # the slivers are there, and extreme
    # the mean ratio, the scale the shift was set by, moves a billion-fold; the median not 2-fold
    assert ratio.mean() > 1e6 * (K.diagonal() / M.diagonal()).mean()
    assert 0.5 < spectral_scale(bad_K, bad_M) / spectral_scale(K, M) < 2
    values, _ = manifold_harmonics(bad_geom, 40)
    plain, _ = spla.eigsh(bad_K, k=40, M=bad_M, sigma=-1e-6)
    np.testing.assert_allclose(values, np.sort(plain), rtol=1e-7, atol=1e-9 * values.max())
    clean_values, _ = manifold_harmonics(geom, 40)
    np.testing.assert_allclose(values[1:], clean_values[1:], rtol=2e-2)  # the same surface


# -- 5. intake keeps a closed surface closed ---------------------------------------------------


def test_zero_area_faces_are_flipped_away_and_the_surface_stays_closed(icosphere):
    V, F = with_t_junctions(*icosphere, count=50, lift=0.0)
    assert boundary_edges(F) == 0
    mesh = ss.clean_mesh(V, F)
    assert mesh.report["degenerate_faces_flipped"] == 50
    assert mesh.report["degenerate_faces_removed"] == 0
    assert boundary_edges(mesh.faces) == 0  # dropping them would have left 150
    assert trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).is_watertight
    assert mesh.area == pytest.approx(trimesh.Trimesh(*icosphere).area, rel=1e-14)
    areas = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).area_faces
    assert areas.min() > 1e-3 * np.median(areas)
    dec = ss.decompose(mesh, method="m3")
    assert np.all(np.isfinite(dec.bands))
    assert all_pass_error(dec, mesh) < 1e-13


def test_a_chain_of_collinear_points_is_flipped_as_a_whole():
    """A zero-area fan: five points on one edge of a tetrahedron, closed by four flat faces.
    Each flip can leave another flat face; they go on until none is left."""
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    inner = [[t, 0, 0] for t in (0.2, 0.4, 0.6, 0.8)]  # on the edge 0-1
    V = np.vstack([V, inner])
    # face (0, 2, 1) split on edge 0-1 into a fan from 2; face (0, 1, 3) keeps the edge 0-1: a flat
    # face (0, 4, 5, 6, 7, 1) fan closes the T-junction
    F = np.array(
        [[0, 2, 4], [4, 2, 5], [5, 2, 6], [6, 2, 7], [7, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]
        + [[0, 4, 1], [4, 5, 1], [5, 6, 1], [6, 7, 1]]  # flat, closing 0-1 against 0-4-5-6-7-1
    )
    assert boundary_edges(F) == 0
    mesh = ss.clean_mesh(V, F)
    assert mesh.report["degenerate_faces_flipped"] >= 4 and mesh.report["degenerate_faces_removed"] == 0
    assert boundary_edges(mesh.faces) == 0
    areas = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).area_faces
    assert areas.min() == pytest.approx(0.1)  # each of the two faces along the edge split in five
    assert areas.sum() == pytest.approx(trimesh.Trimesh(V[:4], F[5:8].tolist() + [[0, 2, 1]]).area)


def test_a_flat_face_on_the_boundary_is_dropped_without_a_new_hole():
    V = np.array([[0, 0, 0], [2, 0, 0], [1, 1, 0], [1, 0, 0]], float)  # vertex 3 on the edge 0-1
    F = np.array([[0, 3, 2], [3, 1, 2], [0, 1, 3]])  # the last is flat, its long edge 0-1 open
    mesh = ss.clean_mesh(np.vstack([V, [[1, 0.5, 1]]]), np.vstack([F, [[0, 2, 4]]]))
    assert mesh.report["degenerate_faces_flipped"] == 0
    assert mesh.report["degenerate_faces_removed"] == 1
    assert len(mesh.faces) == 3  # boundary now runs 0-3-1, where the flat face's edge 0-1 lay


def test_degenerate_scan_decomposes_exactly_with_every_method():
    """Every method on the scan, the all-pass identity to rounding."""
    mesh = mesh_named("cow+scan")
    for method in ss.METHODS:
        chosen = ss.METHODS[method]  # the flows at their defaults, the others quick
        dec = ss.decompose(
            mesh, method=method, **({} if isinstance(chosen, ss.FlowMethod) else chosen.quick_params)
        )
        assert np.all(np.isfinite(dec.bands)), method
        assert all_pass_error(dec, mesh) < 1e-12, method


# -- 6. the authors' regularisation -------------------------------------------------------------


def test_authors_regularisation_is_their_formula():
    grad2 = np.array([0.0, 0.05**2, 1.0, 100.0])
    np.testing.assert_allclose(tv_weights(grad2, 0.05, "authors"), 1 / (np.sqrt(grad2) + 0.05))
    np.testing.assert_allclose(tv_weights(grad2, 0.05), 1 / np.sqrt(grad2 + 0.05**2))
    ratio = tv_weights(grad2, 0.05) / tv_weights(grad2, 0.05, "authors")
    assert ratio[1] == pytest.approx(np.sqrt(2))  # sqrt(2) apart at |grad| = eps
    assert ratio[3] == pytest.approx(1 + 0.05 / 10, rel=1e-4)  # 1 + eps / |grad| where |grad| >> eps


@pytest.mark.parametrize("method", ["m3", "m1", "naive"])
def test_authors_regularisation_changes_the_bands_not_the_identity(cow, method):
    ours = ss.decompose(cow, method=method)
    theirs = ss.decompose(cow, method=method, regularization="authors")
    assert theirs.params["regularization"] == "authors"
    assert all_pass_error(theirs, cow) < 1e-13
    diff = np.abs(theirs.bands - ours.bands).max() / np.abs(ours.bands).max()
    assert 1e-4 < diff < 0.5


def test_regularization_is_refused_for_m2():
    with pytest.raises(ss.ParameterError, match="regularization"):
        ss.resolve_params("m2", regularization="authors")
