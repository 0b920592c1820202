"""The operators against libigl and their stated conventions, on every bundled mesh."""

import os
import subprocess
import sys

import igl
import numpy as np
import pytest
import scipy.sparse as sp

import shapespectra as ss
from shapespectra.face_kernels import hat_gradients, squared_gradient_norms
from shapespectra.intake import triangle_areas
from shapespectra.operators import Geometry, StiffnessAssembler, face_areas, face_gradient_norms2
from shapespectra.solver import BACKENDS, SPDSolver
from tests.conftest import COW, REAL_MESHES


@pytest.fixture(scope="module", params=REAL_MESHES, ids=lambda p: p.name)
def geometry(request) -> Geometry:
    mesh = ss.load_mesh(request.param)
    return Geometry.from_mesh(mesh.vertices, mesh.faces)


def test_areas_mass_and_pattern_are_libigls(geometry):
    V, F = geometry.V, geometry.F
    np.testing.assert_allclose(face_areas(V, F), igl.doublearea(V, F) / 2, rtol=1e-12)
    np.testing.assert_allclose(triangle_areas(V, F), face_areas(V, F), rtol=1e-12)  # the intake's
    M = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC).diagonal()
    np.testing.assert_allclose(geometry.mass, M, rtol=1e-12)
    asm = geometry.assembler
    edges = igl.edges(F)
    want = sp.triu(
        sp.coo_matrix((np.ones(len(edges)), (edges.min(axis=1), edges.max(axis=1))), shape=(geometry.n,) * 2)
        + sp.identity(geometry.n)
    ).tocsr()
    want.sort_indices()
    np.testing.assert_array_equal(asm.indptr, want.indptr)
    np.testing.assert_array_equal(asm.indices, want.indices)
    np.testing.assert_array_equal(asm.indices[asm.diagonal_slot], np.arange(geometry.n))


def test_a_face_without_area_has_no_gradient():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2], [0, 1, 3]])
    hat = hat_gradients(V, F)
    assert np.all(hat[0] == 0)
    np.testing.assert_allclose(hat[1], [[-1, -1, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(face_areas(V, F), [0, 0.5])


def test_normalization_gives_unit_area_and_zero_centroid(geometry):
    a = face_areas(geometry.V, geometry.F)
    assert a.sum() == pytest.approx(1.0, rel=1e-12)
    centroid = (a[:, None] * geometry.V[geometry.F].mean(axis=1)).sum(axis=0)
    assert np.abs(centroid).max() < 1e-12


def test_unit_stiffness_is_minus_the_cotangent_matrix(geometry):
    asm = geometry.assembler
    K = asm.full_matrix(asm.stiffness_data(np.ones(len(geometry.F))))
    L = igl.cotmatrix(geometry.V, geometry.F)
    assert abs(K + L).max() < 1e-10 * abs(L).max()


def test_weighted_stiffness_matches_its_definition(geometry):
    """K(w) = G^T diag([a w, a w, a w]) G, assembled without sparse products."""
    rng = np.random.default_rng(0)
    w = rng.uniform(0.1, 10.0, len(geometry.F))
    aw = np.tile(geometry.areas * w, 3)
    expected = geometry.G.T @ sp.diags(aw) @ geometry.G
    asm = geometry.assembler
    K = asm.full_matrix(asm.stiffness_data(w))
    assert abs(K - expected).max() < 1e-10 * abs(expected).max()
    assert abs(K - K.T).max() == 0
    assert np.abs(K @ np.ones(geometry.n)).max() < 1e-10 * abs(K).max()


@pytest.mark.parametrize("backend", BACKENDS)
def test_every_solver_backend_solves_the_flow_system(geometry, backend):
    asm = geometry.assembler
    rng = np.random.default_rng(1)
    data = asm.system_data(geometry.mass, 1e-3, rng.uniform(0.5, 2.0, len(geometry.F)))
    A = asm.full_matrix(data)
    B = rng.normal(size=(geometry.n, 3))
    solver = SPDSolver(asm.indptr, asm.indices, geometry.n, backend)
    for _ in range(2):  # the second factorisation reuses the symbolic analysis
        solver.factor(data)
        X = solver.solve(B)
        assert np.abs(A @ X - B).max() < 1e-9 * np.abs(B).max()
    solver.close()


def test_assembler_pattern_is_edges_plus_diagonal():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    F = np.array([[0, 1, 2], [1, 3, 2]])
    asm = StiffnessAssembler(hat_gradients(V, F), F, face_areas(V, F), len(V))
    U = asm.upper_matrix(np.ones(asm.nnz)).toarray()
    # 4 diagonal entries, upper entries for edges 01, 02, 12, 13, 23 (no 03)
    assert asm.nnz == 9
    assert U[0, 3] == 0 and U[0, 1] == U[1, 3] == U[2, 3] == 1


def test_hat_gradients_are_libigls_gradient_and_the_compiled_norms_its_products(cow):
    """The per-face hat gradients equal libigl's G row by row; the compiled squared norms equal
    ``|G u|^2``; a decomposition equals the same flow written with libigl's operators, sparse
    products and ``spsolve``."""
    import scipy.sparse.linalg as spla

    from shapespectra.flows import FlowState
    from shapespectra.params import flow_times
    from shapespectra.spectral import spectral_bands

    V, F = cow.vertices, cow.faces
    hat = hat_gradients(V, F)
    G = igl.grad(V, F).tocsr()  # (3m, n), rows d m + f
    m = len(F)
    # G rebuilt from the hat gradients, sparse (dense, the cow's G is 400 MB)
    rows = np.concatenate([d * m + np.arange(m) for i in range(3) for d in range(3)])
    cols = np.concatenate([F[:, i] for i in range(3) for d in range(3)])
    values = np.concatenate([hat[:, i, d] for i in range(3) for d in range(3)])
    rebuilt = sp.csr_matrix((values, (rows, cols)), shape=G.shape)
    assert abs(rebuilt - G).max() < 1e-9 * abs(G).max()
    u = np.random.default_rng(0).normal(size=(len(V), 3))
    want = face_gradient_norms2(G, u)
    np.testing.assert_allclose(squared_gradient_norms(hat, F, u), want, rtol=1e-10, atol=1e-12 * want.max())

    params = ss.resolve_params("m1", steps=8)
    geom = Geometry.from_mesh(V, F)
    Gs, a, M = igl.grad(geom.V, geom.F).tocsr(), igl.doublearea(geom.V, geom.F) / 2, sp.diags(geom.mass)

    def reference_flow(times):
        state = geom.V.copy()
        yield FlowState(0, 0.0, state.copy())
        for k in range(1, len(times)):
            w = 1.0 / np.sqrt(face_gradient_norms2(Gs, state).sum(axis=1) + params["eps"] ** 2)
            K = Gs.T @ sp.diags(np.tile(a * w, 3)) @ Gs
            state = spla.spsolve((M + (times[k] - times[k - 1]) * K).tocsc(), M @ state)
            yield FlowState(k, float(times[k]), state.copy())

    reference = spectral_bands(
        reference_flow(flow_times(params)), geom.mass, params["steps"], params["bands"]
    )
    ours = ss.decompose(cow, method="m1", steps=8)
    assert np.abs(ours.bands - reference.bands).max() < 1e-8 * np.abs(reference.bands).max()


def mesh_named(name: str) -> ss.Mesh:
    """A bundled mesh by file name, or the cow with three tiny parts (the robustness corpus's)."""
    from shapespectra.testing import with_specks

    if name != "cow with tiny parts":
        return ss.load_mesh(next(path for path in REAL_MESHES if path.name == name))
    cow = ss.load_mesh(COW)
    return ss.clean_mesh(*with_specks(cow.vertices, cow.faces))


@pytest.mark.parametrize("kernels", ["numpy", "compiled"])
@pytest.mark.parametrize("name", [path.name for path in REAL_MESHES] + ["cow with tiny parts"])
def test_either_kernels_build_libigls_operators(name, kernels, monkeypatch):
    """Whichever kernels ``SHAPESPECTRA_KERNELS`` names, the operators are libigl's on real meshes,
    tiny parts among them: the areas and lumped mass, the hat gradients as ``igl.grad``'s rows,
    ``K(1)`` as minus ``igl.cotmatrix``, and the squared norms as ``|G u|^2``."""
    monkeypatch.setenv("SHAPESPECTRA_KERNELS", kernels)
    mesh = mesh_named(name)
    geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
    V, F, m = geom.V, geom.F, len(geom.F)
    np.testing.assert_allclose(geom.areas, igl.doublearea(V, F) / 2, rtol=1e-12)
    np.testing.assert_allclose(
        geom.mass, igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC).diagonal(), rtol=1e-12
    )
    G = igl.grad(V, F).tocsr()
    rows = np.concatenate([d * m + np.arange(m) for d in range(3)] * 3)
    columns = np.concatenate([np.tile(F[:, i], 3) for i in range(3)])
    values = np.concatenate([geom.hat[:, i, d] for i in range(3) for d in range(3)])
    rebuilt = sp.csr_matrix((values, (rows, columns)), shape=G.shape)
    assert abs(rebuilt - G).max() < 1e-9 * abs(G).max()
    asm = geom.assembler
    K, L = asm.full_matrix(asm.stiffness_data(np.ones(m))), igl.cotmatrix(V, F)
    assert abs(K + L).max() < 1e-10 * abs(L).max()
    u = np.random.default_rng(0).normal(size=(geom.n, 3))
    want = face_gradient_norms2(G, u)
    np.testing.assert_allclose(geom.face_gradient_norms2(u), want, rtol=1e-10, atol=1e-12 * want.max())


@pytest.mark.parametrize("bound", [1000, 2**40, 2**62])
def test_the_patterns_unique_is_numpys(bound):
    """The pattern's packed sort gives np.unique's values and inverse, repeated keys and zero
    among them; keys too large to share an int64 with their positions take np.unique itself."""
    from shapespectra.face_kernels import _unique_inverse

    keys = np.random.default_rng(1).integers(0, bound, 5000)
    keys[:50] = keys[50:100]  # repeats
    keys[100] = 0
    expected = np.unique(keys, return_inverse=True)
    got = _unique_inverse(keys.copy(), bound)
    assert all(a.dtype == b.dtype and np.array_equal(a, b) for a, b in zip(got, expected, strict=True))


@pytest.mark.parametrize("mesh_path", REAL_MESHES, ids=lambda p: p.name)
def test_the_numpy_kernels_are_the_compiled_ones_to_the_last_bit(mesh_path, monkeypatch):
    """A process without numba takes the NumPy kernels on small meshes (face_kernels.compiled_for):
    the same loops, the same sums in the same order, the same numbers, bit for bit, with and
    without what the flows keep across steps; a face without area and a vertex no face uses
    among them."""
    from shapespectra import face_kernels as fk

    mesh = ss.load_mesh(mesh_path)
    V = np.vstack([mesh.vertices, mesh.vertices[:1] * 2])  # a vertex no face uses
    F = np.vstack([mesh.faces, [[0, 1, 1]]])  # and a face without area
    rng = np.random.default_rng(0)
    u, w = rng.random((len(V), 3)), rng.random(len(F))

    def every_kernel(kernels: str) -> list[np.ndarray]:
        monkeypatch.setenv("SHAPESPECTRA_KERNELS", kernels)
        areas, hat = fk.face_areas(V, F), fk.hat_gradients(V, F)
        indptr, indices, slots, diagonal = fk.upper_pattern(F, len(V))
        local = fk.local_stiffness(hat, areas)
        kept = fk.scatter_matrix(slots, local, len(indices))
        return [
            areas,
            fk.lumped_mass(V, F),
            hat,
            fk.squared_gradient_norms(hat, F, u),
            fk.squared_gradient_norms(hat, F, u, fk.hat_columns(hat)),
            indptr,
            indices,
            slots,
            diagonal,
            local,
            fk.scatter(slots, local, w, len(indices)),
            fk.scatter(slots, local, w, len(indices), kept),
        ]

    for a, b in zip(every_kernel("numpy"), every_kernel("compiled"), strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)


def fresh_python(script: str, **env: str) -> subprocess.CompletedProcess:
    """``script`` in a fresh Python process, ``SHAPESPECTRA_KERNELS`` as ``env`` says (unset when
    it does not), other variables from ``env`` added."""
    base = {k: v for k, v in os.environ.items() if k != "SHAPESPECTRA_KERNELS"}
    return subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, env={**base, **env}
    )


def test_a_fresh_process_loads_only_what_a_small_mesh_needs():
    """``import shapespectra`` imports none of its dependencies (each public name imports its
    module when first used, and every one of them does); what a decomposition needs imports
    neither trimesh, libigl, numba nor scipy's eigensolvers and dense linear algebra, and a first
    decomposition of the cow takes the NumPy kernels (numba unloaded); a mesh past
    COMPILED_FROM_FACES loads it."""
    script = (
        "import sys, shapespectra as ss\n"
        "print(sorted(m for m in ('numpy', 'scipy', 'pydantic', 'trimesh', 'igl', 'numba') if m in sys.modules))\n"
        "from shapespectra import decompose, load_mesh\n"
        "print(sorted(m for m in ('trimesh', 'igl', 'numba', 'matplotlib', 'scipy.sparse.linalg', 'scipy.linalg') if m in sys.modules))\n"
        f"decompose(load_mesh({str(COW)!r}), method='m1', steps=4)\n"
        "print('numba' in sys.modules)\n"
        "import trimesh\n"
        "s = trimesh.creation.icosphere(subdivisions=7)\n"
        "ss.decompose(ss.clean_mesh(s.vertices, s.faces), method='m1', steps=3)\n"
        "print('numba' in sys.modules)\n"
        "print([name for name in ss.__all__ if getattr(ss, name, None) is None], set(ss.__all__) <= set(dir(ss)))\n"
    )
    out = fresh_python(script)
    assert out.stdout.split("\n")[:5] == ["[]", "[]", "False", "True", "[] True"], out.stdout


@pytest.mark.slow
def test_a_fresh_install_says_that_it_compiles_and_then_loads_quietly(tmp_path):
    """numba compiling for seconds, on a fresh install (an empty cache), is announced on stderr,
    once: by the install's compile_kernels; the next process loads every kernel from the cache and
    says nothing, a worker's warm-up (each method once) included."""
    env = {"NUMBA_CACHE_DIR": str(tmp_path), "SHAPESPECTRA_KERNELS": "compiled"}
    first = fresh_python("from shapespectra.decomposition import compile_kernels; compile_kernels()", **env)
    second = fresh_python(
        f"import shapespectra as ss; ss.warm_up(); ss.decompose(ss.load_mesh({str(COW)!r}), method='m1', steps=4)",
        **env,
    )
    assert first.stderr.count("compiling its kernels") == 1, first.stderr
    assert "compiling" not in second.stderr, second.stderr


@pytest.mark.slow
def test_a_process_that_goes_on_takes_the_compiled_kernels_once_the_numpy_ones_cost_their_load():
    """Flows on the NumPy kernels add up; once they have taken NUMBA_LOAD_SECONDS, the next flow
    loads the compiled kernels, in its own thread (no thread of the library's: a process may fork
    a worker after it, as rq does, and a thread holding a lock at the fork hung the forked child)."""
    script = (
        "import sys, threading, shapespectra as ss\n"
        "from shapespectra import face_kernels as fk\n"
        f"mesh = ss.load_mesh({str(COW)!r})\n"
        "seen, numpy_flows = [], []\n"
        "while not (seen and seen[-1]) and len(seen) < 1000:\n"
        "    seen.append(fk.compiled_for(len(mesh.faces)))\n"
        "    ss.decompose(mesh, method='m1', steps=8)\n"
        "    numpy_flows += [] if seen[-1] else [fk._numpy_seconds[0]]\n"
        "print(seen.index(True), ','.join(f'{s:.4f}' for s in numpy_flows), threading.active_count(), 'numba' in sys.modules)\n"
    )
    from shapespectra import face_kernels as fk

    out = fresh_python(script)
    first_compiled, counted, threads, loaded = out.stdout.split()
    counted = [float(s) for s in counted.split(",")]  # the NumPy flows' time so far, after each
    # the compiled kernels come with the first flow after the NumPy ones' time passed the bar
    assert int(first_compiled) == len(counted) >= 1 and loaded == "True", out.stdout
    assert counted[-1] >= fk.NUMBA_LOAD_SECONDS and (len(counted) == 1 or counted[-2] < fk.NUMBA_LOAD_SECONDS)
    assert threads == "1"  # only the main thread, then and ever


def test_a_loop_numba_can_cache_nowhere_compiles_in_the_process():
    """numba refuses to cache a function it can locate no cache folder for (here one with no
    source file, as for an install whose folders are all read-only): every compiled loop of the
    package is made by ``compile_loop``, which compiles it without a cache then."""
    from shapespectra.face_kernels import compile_loop

    loop: dict = {}
    exec("def double(x):\n    return 2 * x\n", loop)
    assert compile_loop(loop["double"])(21) == 42
