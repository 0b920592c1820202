"""Untangling (shapespectra/untangle.py): a filter faded out where it turns faces over, nowhere else."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.diagnostics import face_pairs, flipped_faces, normals_apart, sharp_edges
from shapespectra.face_kernels import face_normals
from shapespectra.untangle import SPREAD, Untangler
from tests.conftest import DATA


def self_folded_faces(V: np.ndarray, F: np.ndarray) -> int:
    """Faces of the input turned over against their neighbourhood (which untangling leaves)."""
    return int((~Untangler(V, F)._may_turn).sum())


def rings_from(F: np.ndarray, start: np.ndarray, rings: int, n: int) -> np.ndarray:
    inside = np.zeros(n, bool)
    inside[start] = True
    edges = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    for _ in range(rings):
        reached = inside[edges[:, 0]] | inside[edges[:, 1]]
        inside[edges[reached].ravel()] = True
    return inside


def test_a_vertex_pushed_through_the_surface_is_pulled_back_and_nothing_far_moves():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    V0, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    V = V0.copy()
    V[0] *= -0.5  # through the sphere: every face around it turns over
    untangler = Untangler(V0, F)
    assert untangler.tangled_faces(V).sum() >= 5
    result = untangler.untangle(V)
    assert result.faces_found >= 5 and result.faces_left == 0
    assert not untangler.tangled_faces(result.vertices).any()
    assert flipped_faces(V0, result.vertices, F).sum() == 0
    # the vertex went back along its own displacement, part of the way
    t = (result.vertices[0] - V0[0]) @ (V[0] - V0[0]) / np.sum((V[0] - V0[0]) ** 2)
    assert 0 < t < 1 and np.allclose(result.vertices[0], V0[0] + t * (V[0] - V0[0]))
    # the other vertices only moved where the fade reaches, and there not at all before: they
    # had no displacement to fade
    np.testing.assert_array_equal(result.vertices[1:], V[1:])


def test_a_shape_with_nothing_tangled_comes_back_as_it_came():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    V0, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    scaled = 1.3 * V0
    result = Untangler(V0, F).untangle(scaled)
    assert result.vertices is scaled and result.summary() == {
        "faces_found": 0,
        "faces_left": 0,
        "vertices_moved": 0,
    }


@pytest.mark.parametrize(("name", "method"), [("homer.obj", "naive"), ("cheburashka.obj", "m1")])
def test_real_filters_come_back_untangled_and_all_pass_is_the_input(name, method):
    mesh = ss.load_mesh(DATA / name)
    V0, F = mesh.vertices, mesh.faces
    dec = ss.decompose(mesh, method=method, steps=16)
    ones = np.ones(dec.table.n_bands)
    allpass = dec.filtered(ones)
    assert allpass.faces_found == 0 and np.abs(allpass.vertices - V0).max() < 1e-12 * np.ptp(V0)
    pairs = face_pairs(F)
    sharp_input = sharp_edges(V0, F, pairs)
    for preset in ("smooth", "exaggerate"):
        gains = dec.table.presets()[preset]
        raw = dec.synthesize(gains)
        result = dec.filtered(gains)
        np.testing.assert_array_equal(dec.filtered(gains, untangle=False).vertices, raw)
        untangler = Untangler(dec.synthesize(), F)
        assert result.faces_found == untangler.tangled_faces(raw).sum()
        assert result.faces_left == 0 and not untangler.tangled_faces(result.vertices).any()
        # faces turned over from the input's: only those the input had turned against their
        # neighbourhood (a filter that smooths them straightens them); no new sharp fold
        assert flipped_faces(V0, result.vertices, F).sum() <= self_folded_faces(V0, F)
        assert np.sum(sharp_edges(result.vertices, F, pairs) & ~sharp_input) == 0
        # the vertices that moved are those near faces the filter tangled
        moved = np.any(result.vertices != raw, axis=1)
        assert moved.sum() == result.vertices_moved
        if result.faces_found:
            near = rings_from(F, np.unique(F[untangler.tangled_faces(raw)]), 4 * (SPREAD + 1), len(V0))
            assert moved[~near].sum() < 0.05 * moved.sum()
    assert dec.filtered(dec.table.presets()["smooth"]).faces_found > 0  # the case is a real one


def reference_tangled(V0: np.ndarray, F: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The tangled faces of ``V`` by the module docstring's rule, every pair measured (NumPy)."""
    n0, n1 = face_normals(V0, F), face_normals(V, F)
    flipped = Untangler(V0, F)._may_turn & (np.einsum("ij,ij->i", n0, n1) <= 0)
    pairs = face_pairs(F)
    new_folds = pairs[normals_apart(n1, pairs) & ~normals_apart(n0, pairs)]
    flipped[new_folds.ravel()] = True
    return flipped


def test_the_pass_that_finds_tangled_faces_misses_no_pair():
    """Only faces turned past their margin have their neighbours measured: that finds what
    measuring every pair finds, on a scan's filters and on a noisy sphere, float64 and float32."""
    mesh = ss.load_mesh(DATA / "cheburashka.obj")
    dec = ss.decompose(mesh, method="naive", steps=16)
    shapes = [
        (dec.synthesize(), mesh.faces, dec.synthesize(dec.table.presets()[p]))
        for p in ("smooth", "exaggerate")
    ]
    sphere = trimesh.creation.icosphere(subdivisions=3)
    V0, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    rng = np.random.default_rng(0)
    shapes += [(V0, F, V0 + s * rng.standard_normal(V0.shape)) for s in (0.05, 0.1, 0.2)]
    for V0, F, V in shapes:
        untangler = Untangler(V0, F)
        for dtype in (np.float64, np.float32):
            W = V.astype(dtype)
            want = reference_tangled(V0, F, W.astype(np.float64))
            assert want.any()
            np.testing.assert_array_equal(untangler.tangled_faces(W), want)


def test_a_float32_shape_comes_back_in_float32_with_nothing_tangled():
    """The positions are faded and checked in the type they come in: a float32 shape (the GLB
    writer's) comes back float32, untangled as returned, and only what moved is counted."""
    sphere = trimesh.creation.icosphere(subdivisions=3)
    V0, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    V = (V0 + 0.1 * np.random.default_rng(1).standard_normal(V0.shape)).astype(np.float32)
    untangler = Untangler(V0, F)
    result = untangler.untangle(V)
    assert result.vertices.dtype == np.float32 and result.faces_found > 0 and result.faces_left == 0
    assert not untangler.tangled_faces(result.vertices).any()
    assert np.any(result.vertices != V, axis=1).sum() == result.vertices_moved
