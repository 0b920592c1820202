"""Each part on its own (shapespectra.parts): a scene of a large and a small shape, each
decomposed as if it were alone, against the two decomposed apart."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.intake import Mesh


def bumpy_sphere(radius: float, offset, seed: int) -> Mesh:
    sphere = trimesh.creation.icosphere(subdivisions=3)
    rng = np.random.default_rng(seed)
    V = sphere.vertices * (1 + 0.05 * rng.standard_normal((len(sphere.vertices), 1)))
    return ss.clean_mesh(radius * V + offset, sphere.faces)


@pytest.fixture(scope="module")
def scene():
    big, small = bumpy_sphere(1.0, [0, 0, 0], 0), bumpy_sphere(0.1, [3.0, 0.5, 0], 1)
    n = len(big.vertices)
    whole = Mesh(
        vertices=np.vstack([big.vertices, small.vertices]),
        faces=np.vstack([big.faces, small.faces + n]),
        report={"components": 2},
        hash="scene",
    )
    labels = np.r_[np.zeros(n, int), np.ones(len(small.vertices), int)]
    return big, small, whole, labels


@pytest.mark.parametrize("method", ["m3", "m1", "m2", "naive"])
def test_each_part_is_filtered_as_if_it_were_alone(scene, method):
    big, small, whole, labels = scene
    params = {"steps": 12, "bands": 4}
    each = ss.decompose_parts(whole, labels, method=method, **params)
    assert each.info["parts"] == 2 and each.n_bands == 4
    gains = np.array([0.0, 2.0, 1.5, 0.5])
    got = each.synthesize(gains)
    n = len(big.vertices)
    for rows, alone in ((slice(0, n), big), (slice(n, None), small)):
        want = ss.decompose(alone, method=method, **params).synthesize(gains)
        assert np.abs(got[rows] - want).max() < 1e-9 * np.ptp(alone.vertices, axis=0).max()
    # the all-pass is the input, and decomposed together the small part filters otherwise
    assert np.abs(each.synthesize() - whole.vertices).max() < 1e-9 * np.ptp(whole.vertices, axis=0).max()
    together = ss.decompose(whole, method=method, **params).synthesize(gains)
    assert np.abs(together[n:] - got[n:]).max() > 1e-3 * np.ptp(small.vertices, axis=0).max()
    # the spectrum is the parts' in the whole's units: the big part's, and a little more
    big_alone = ss.decompose(big, method=method, **params)
    ratio = (big_alone.table.scale / each.table.scale) ** 3
    assert np.all(each.spectrum >= ratio * big_alone.spectrum * (1 - 1e-9))


def test_parts_come_from_components_joined_by_groups(scene):
    big, small, whole, labels = scene
    np.testing.assert_array_equal(ss.part_labels(whole.faces, len(whole.vertices)), labels)
    one_group = np.zeros(len(whole.vertices), int)
    assert ss.part_labels(whole.faces, len(whole.vertices), one_group).max() == 0
    ungrouped = np.full(len(whole.vertices), -1)
    np.testing.assert_array_equal(ss.part_labels(whole.faces, len(whole.vertices), ungrouped), labels)


def test_lb_and_faces_across_parts_are_refused(scene):
    big, small, whole, labels = scene
    with pytest.raises(ss.ParameterError, match="eigenvalue ranges"):
        ss.decompose_parts(whole, labels, method="lb")
    wrong = labels.copy()
    wrong[0] = 1
    with pytest.raises(ss.ParameterError, match="three corners of a face in one part"):
        ss.decompose_parts(whole, wrong, method="m1")
