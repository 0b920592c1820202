"""Untangling (shapespectra/untangle.py): the faces a filter turned over are mended in place, by
moving the vertices around them as little as mends them; everywhere else the filter stays."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.diagnostics import flipped_faces, ring_excess
from shapespectra.untangle import ROUNDS, Untangler
from tests.conftest import DATA

FLOWS = [name for name, method in ss.METHODS.items() if isinstance(method, ss.FlowMethod)]


def rings_from(F: np.ndarray, start: np.ndarray, rings: int, n: int) -> np.ndarray:
    """``(n,)`` bool: the vertices within ``rings`` edges of ``start``."""
    inside = np.zeros(n, bool)
    inside[start] = True
    edges = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    for _ in range(rings):
        reached = inside[edges[:, 0]] | inside[edges[:, 1]]
        inside[edges[reached].ravel()] = True
    return inside


def test_a_vertex_pushed_through_the_surface_is_mended_and_nothing_far_moves():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    V0, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    V = V0.copy()
    V[0] *= -0.5  # through the sphere: every face around it turns over
    untangler = Untangler(V0, F)
    assert untangler.tangled_faces(V).sum() >= 5
    result = untangler.untangle(V)
    assert result.faces_found >= 5 and result.faces_left == 0
    assert flipped_faces(V0, result.vertices, F).sum() == 0
    moved = np.any(result.vertices != V, axis=1)
    assert moved.sum() == result.vertices_moved and moved[0]
    np.testing.assert_array_equal(moved & ~rings_from(F, [0], 1 + ROUNDS, len(V0)), False)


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


def test_tangled_faces_are_the_flipped_faces_in_the_type_they_come_in():
    """What untangling mends is what the diagnostics count: faces turned more than 90 degrees
    from the input's (or without area), float64 and float32, the input's own folds included."""
    mesh = ss.load_mesh(DATA / "cheburashka.obj")
    dec = ss.decompose(mesh, method="naive", steps=16)
    rng = np.random.default_rng(0)
    shapes = [dec.synthesize(dec.table.presets()[p]) for p in ("smooth", "exaggerate")]
    shapes.append(mesh.vertices + 0.01 * rng.standard_normal(mesh.vertices.shape))
    untangler = Untangler(mesh.vertices, mesh.faces)
    for V in shapes:
        for dtype in (np.float64, np.float32):
            W = V.astype(dtype)
            want = flipped_faces(mesh.vertices, W, mesh.faces)
            assert want.any()
            np.testing.assert_array_equal(untangler.tangled_faces(W), want)


@pytest.mark.parametrize(("name", "method"), [("homer.obj", "naive"), ("cheburashka.obj", "m1")])
def test_real_filters_are_mended_where_they_turned_faces_and_kept_everywhere_else(name, method):
    mesh = ss.load_mesh(DATA / name)
    V0, F = mesh.vertices, mesh.faces
    dec = ss.decompose(mesh, method=method, steps=16)
    allpass = dec.filtered(np.ones(dec.table.n_bands))
    assert allpass.faces_found == 0 and np.abs(allpass.vertices - V0).max() < 1e-12 * np.ptp(V0)
    for preset in ("smooth", "exaggerate"):
        gains = dec.table.presets()[preset]
        raw = dec.synthesize(gains)
        result = dec.filtered(gains)
        np.testing.assert_array_equal(dec.filtered(gains, untangle=False).vertices, raw)
        tangled = flipped_faces(V0, raw, F)
        assert result.faces_found == tangled.sum()
        assert result.faces_left == 0 and flipped_faces(V0, result.vertices, F).sum() == 0
        moved = np.any(result.vertices != raw, axis=1)
        assert moved.sum() == result.vertices_moved
        # only around what was tangled, and every vertex there moved less than the filter did
        near = rings_from(F, np.unique(F[tangled]), ROUNDS, len(V0))
        np.testing.assert_array_equal(moved & ~near, False)
        assert (
            np.linalg.norm(result.vertices - raw, axis=1).sum() < 0.1 * np.linalg.norm(raw - V0, axis=1).sum()
        )
    assert dec.filtered(dec.table.presets()["smooth"]).faces_found > 0  # the case is a real one


def test_a_float32_shape_comes_back_in_float32_with_nothing_tangled():
    """The positions are mended and checked in the type they come in: a float32 shape (the GLB
    writer's) comes back float32, untangled as returned, and only what moved is counted."""
    sphere = trimesh.creation.icosphere(subdivisions=3)
    V0, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    V = (V0 + 0.1 * np.random.default_rng(1).standard_normal(V0.shape)).astype(np.float32)
    untangler = Untangler(V0, F)
    result = untangler.untangle(V)
    assert result.vertices.dtype == np.float32 and result.faces_found > 0 and result.faces_left == 0
    assert not untangler.tangled_faces(result.vertices).any()
    assert np.any(result.vertices != V, axis=1).sum() == result.vertices_moved


@functools.cache
def body() -> ss.Mesh:
    return ss.load_mesh(DATA / "michael5.zip")


@pytest.mark.slow
@pytest.mark.parametrize("method", list(ss.METHODS))
def test_a_body_keeps_its_filter_once_untangled(method):
    """The TOSCA body: Smooth collapses its fingers, toes, ears and eye sockets and turns
    hundreds to thousands of their faces over (4 % to 14 % of its vertices hold one). What the
    service returns (float32, untangled) has at most 0.1 % of its faces turned, keeps 90 % of the
    filter's displacement (L1 over the vertices), changes at most three times the vertices of
    the turned faces (and 1 % of the mesh), and grows no spike past 5 mean edge lengths. The
    flows run their defaults, the other methods their quick parameters: lb's 40 pairs turn
    26,819 faces under Smooth (7,676 with its default 200), ntv's 6 components 418."""
    mesh = body()
    V0, F = mesh.vertices, mesh.faces
    params = {} if method in FLOWS else ss.METHODS[method].quick_params
    dec = ss.decompose(mesh, method=method, **params)
    synthesizer = dec.synthesizer()
    for preset in ("smooth", "exaggerate"):
        gains = dec.table.presets()[preset]
        raw = synthesizer.vertices(gains, np.float32).astype(np.float64)
        result = synthesizer.filtered(gains, np.float32)
        out = result.vertices.astype(np.float64)
        turned = flipped_faces(V0, raw, F)
        assert flipped_faces(V0, out, F).sum() <= 1e-3 * len(F), preset
        displacement = np.linalg.norm(raw - V0, axis=1).sum()
        if turned.any():
            assert 1 - np.linalg.norm(out - raw, axis=1).sum() / displacement >= 0.9, preset
        budget = 3 * len(np.unique(F[turned])) + 0.01 * len(V0)
        assert result.vertices_moved <= budget, preset
        assert ring_excess(V0, out, F).max() <= 5, preset
