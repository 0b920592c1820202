"""No silent wrong answer: every step within its bounds, every decomposition checked before it is
kept, on the failure classes that broke them (tiny parts, slivers, many components, thin parts).

The facts: the spectral identity is exact (the all-pass synthesis is the input to rounding,
whatever the flow did), a smoothing flow keeps each part within the range it started in, and a
band moves the shape by a fraction of its size. A result that breaks one is a failure, said so.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import scipy.sparse.linalg as spla

import shapespectra as ss
from shapespectra.flows import Flow
from shapespectra.guards import (
    ALLPASS_TOLERANCE,
    BAND_LIMIT,
    CheckFailed,
    UnboundedSolution,
    check_decomposition,
)
from shapespectra.operators import Geometry
from shapespectra.solver import BACKENDS, SPDSolver, available
from shapespectra.testing import robustness_corpus, with_specks
from tests.conftest import REAL_MESHES, THIN_MESHES

FLOWS = [name for name, method in ss.METHODS.items() if isinstance(method, ss.FlowMethod)]


def allpass_error(dec: ss.Decomposition, mesh: ss.Mesh) -> float:
    """The all-pass synthesis' largest distance from the input, in its bounding-box diagonal."""
    size = np.linalg.norm(np.ptp(mesh.vertices, axis=0))
    return float(np.linalg.norm(dec.synthesize() - mesh.vertices, axis=1).max() / size)


def largest_band(dec: ss.Decomposition, mesh: ss.Mesh) -> float:
    """The largest displacement of one band per unit of gain, in the input's diagonal."""
    size = np.linalg.norm(np.ptp(mesh.vertices, axis=0))
    allpass = dec.synthesize()
    moved = [dec.synthesize(np.eye(dec.n_bands)[b] + 1) - allpass for b in range(dec.n_bands)]
    return float(max(np.linalg.norm(d, axis=1).max() for d in moved) / size)


@functools.cache
def specked_cow() -> ss.Mesh:
    cow = ss.load_mesh(REAL_MESHES[0])
    return ss.clean_mesh(*with_specks(cow.vertices, cow.faces, count=3, share=3e-4))


@pytest.mark.parametrize("method", [*FLOWS, "lb"])
def test_a_cow_with_three_tiny_parts_is_exact_and_bounded(method):
    """Three spheres of 0.03 % of the cow's area each beside it: under m2 (and m3's base) each
    collapses in a time 0.03 % of the cow's, before the first step ends. The decomposition at
    the defaults is exact and its bands are of the cow's size."""
    mesh = specked_cow()
    assert mesh.components == 4
    dec = ss.decompose(mesh, method=method)
    error, band = allpass_error(dec, mesh), largest_band(dec, mesh)
    assert error < ALLPASS_TOLERANCE and band < 1.0, (error, band)
    # what the decomposition recorded of itself is what it is
    assert dec.table.checks["allpass_error"] == pytest.approx(error, abs=1e-15)
    assert dec.table.checks["largest_band"] == pytest.approx(band, rel=1e-6)


def test_m2_holds_each_tiny_part_where_it_collapsed():
    """m2 steps on the shrinking shape's own mass: each speck is held once its area falls below
    min_area_ratio of its start, and its coarsest scale is in the band of that time; the cow
    goes on to its own collapse."""
    mesh = specked_cow()
    dec = ss.decompose(mesh, method="m2")
    stops = dec.table.part_stops
    geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
    count, labels = geom.components
    sizes = np.bincount(labels)
    specks = [p for p in range(count) if sizes[p] != sizes.max()]
    assert sorted(s["part"] for s in stops) == specks
    for stop in stops:
        assert stop["vertices"] == sizes[stop["part"]]
        assert stop["area_share"] == pytest.approx(3e-4 / (1 + 9e-4), rel=1e-3)
        # no band after the one holding its last step moves it
        part = labels == stop["part"]
        later = dec.band_steps[:, 0] > stop["step"]
        assert later.any() and np.abs(dec.bands[later][:, part]).max() == 0
    assert dec.stop_reason.startswith("the shape had collapsed by t = ")
    assert "3 smaller part(s) had collapsed before" in dec.stop_reason
    assert dec.steps_run >= 20


def test_a_solution_out_of_bounds_goes_to_every_backend_then_fails():
    """A solve whose answer a caller's bound refuses is a failed solve: the same matrix goes to
    each backend in turn, and when every one's answer is refused the error says so."""
    n = 30
    upper = np.arange(n + 1), np.arange(n), np.full(n, 2.0)  # 2 I: x = b / 2, exactly
    tried = []

    def bound(x):
        tried.append(float(x.max()))
        return "the solution left its bounds" if np.abs(x).max() > 1 else None

    with SPDSolver(upper[0], upper[1], n, "pardiso" if available("pardiso") else None) as solver:
        solver.factor(upper[2])
        np.testing.assert_allclose(solver.solve(np.ones((n, 1)), bound), 0.5)  # within: accepted
        with pytest.raises(UnboundedSolution, match="the solution left its bounds") as caught:
            solver.solve(np.full((n, 1), 10.0), bound)
    backends = [b for b in BACKENDS if available(b)]
    assert tried[1:] == pytest.approx([5.0] * len(backends))  # each backend solved it, each refused
    for backend in backends:
        assert backend in str(caught.value)


def test_a_flow_that_grows_past_its_bounds_fails_naming_the_step_and_part(cow):
    """A backward heat flow (negative weights, a definite system that amplifies the finest
    modes) leaves the range it started in within a few steps: the flow fails there, naming the
    step, instead of finishing with garbage."""
    geom = Geometry.from_mesh(cow.vertices, cow.faces)
    K = geom.stiffness(np.ones(len(geom.F)))
    largest = spla.eigsh(K, k=1, M=ss.operators.sp.diags(geom.mass).tocsc(), which="LM")[0][0]
    dt = 0.9 / largest  # M - dt K stays definite, its finest mode grown tenfold a step
    flow = Flow(geom, geom.V, dt * np.arange(40.0), lambda u: -np.ones(len(geom.F)), method="backward heat")
    with pytest.raises(
        ss.FlowError, match=r"step \d+ of 39 .* of backward heat could not be solved within its bounds"
    ):
        for _ in flow:
            pass


def test_the_check_refuses_a_band_past_its_bound_and_an_allpass_that_misses():
    """The check a decomposition passes before it is kept, on one made wrong by hand: a band
    grown to 50 times the shape (the residual made up for it: the all-pass is still exact) and a
    residual off by a billionth of the shape at one vertex."""
    mesh = specked_cow()
    dec = ss.decompose(mesh, method="m1")
    check = check_decomposition(dec, mesh.vertices)
    assert check.allpass_error < ALLPASS_TOLERANCE and check.largest_band < BAND_LIMIT
    size = np.linalg.norm(np.ptp(mesh.vertices, axis=0))

    grown = ss.Decomposition(dec.table, dec.bands.copy(), dec.residual.copy(), dec.faces)
    factor = 50 * size / (dec.table.scale * np.linalg.norm(dec.bands[3], axis=1).max())  # to 50 shapes
    grown.bands[3] *= factor
    grown.residual -= (factor - 1) * dec.bands[3]
    assert allpass_error(grown, mesh) < 1e-10
    with pytest.raises(
        CheckFailed, match=r"band 3 \(steps 3-3, t = .*\) moves part \d of 4 .* times the shape's size"
    ):
        check_decomposition(grown, mesh.vertices)

    off = ss.Decomposition(dec.table, dec.bands, dec.residual.copy(), dec.faces)
    speck = len(mesh.vertices) - 1  # a vertex of the last speck
    off.residual[speck, 0] += 1e-9 * size / dec.table.scale
    with pytest.raises(
        CheckFailed, match=r"misses it by 1e-09 of the shape's size .* part 3 of 4 \(\d+ vertices\)"
    ):
        check_decomposition(off, mesh.vertices)


def test_what_was_checked_is_kept_with_the_decomposition(tmp_path):
    dec = ss.decompose(specked_cow(), method="m2")
    dec.save(tmp_path / "m2.npz")
    back = ss.Decomposition.load(tmp_path / "m2.npz")
    assert back.table.checks == dec.table.checks and back.table.part_stops == dec.table.part_stops
    assert set(back.table.checks) == {"allpass_error", "largest_band"}


@functools.cache
def corpus() -> dict[str, ss.Mesh]:
    return robustness_corpus({path.name: ss.load_mesh(path) for path in REAL_MESHES + THIN_MESHES})


@pytest.mark.slow
@pytest.mark.parametrize("method", FLOWS)
def test_the_robustness_corpus_passes_with_this_machines_solver_settings(method):
    """Every flow at its defaults on every mesh of the corpus (the bundled meshes, each with tiny
    parts and as scanned, 44 spheres, a hand) with the solver settings of this machine
    (``shapespectra.solver.PARDISO_IPARM``): exact and bounded. A setting that breaks one of them
    is not kept, whatever it gains (bench.real_meshes measures each)."""
    failures = []
    for name, mesh in corpus().items():
        try:
            dec = ss.decompose(mesh, method=method)
        except ss.FlowError as exc:
            failures.append(f"{name}: {exc}")
            continue
        error = allpass_error(dec, mesh)
        if not (error < ALLPASS_TOLERANCE and dec.table.checks["largest_band"] < BAND_LIMIT):
            failures.append(
                f"{name}: all-pass {error:.2g}, largest band {dec.table.checks['largest_band']:.3g}"
            )
    assert not failures, "\n".join(failures)


@pytest.mark.skipif(not available("pardiso"), reason="PARDISO (pypardiso) does not import here")
def test_a_pardiso_setting_that_returns_finite_garbage_is_caught(monkeypatch):
    """PARDISO's improved two-level factorisation (iparm 24 = 10) with its default minimum-degree
    ordering (iparm 2 = 0, no METIS) answers every system of the corpus with finite values up to
    1e163 of the shape on this project's machine (bench.real_meshes --corpus-only). Whatever it
    answers elsewhere, the decomposition is exact: an out-of-bounds solve goes to the next backend."""
    from shapespectra import solver

    monkeypatch.setattr(solver, "PARDISO_IPARM", {1: 1, 24: 10, 25: 2})
    mesh = specked_cow()
    dec = ss.decompose(mesh, method="m1")
    assert allpass_error(dec, mesh) < ALLPASS_TOLERANCE and largest_band(dec, mesh) < 1.0
    assert dec.solver == "pardiso" or "the solution left its bounds" in dec.solver
