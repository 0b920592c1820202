"""Compact bands (shapespectra.compact): the bound holds for every gain, bands that would break it stay float32."""

from __future__ import annotations

import numpy as np
import pytest

import shapespectra as ss


def payload_parts(n: int, bands: list[np.ndarray], tolerance: float):
    rng = np.random.default_rng(0)
    allpass = rng.normal(size=(n, 3))
    faces = rng.integers(0, n, size=(7, 3))
    payload = ss.compact.encode(allpass, bands, faces, tolerance)
    return allpass, faces, payload, ss.compact.decode(payload, n, len(faces), len(bands))


@pytest.mark.parametrize("n", [5, 6])  # an odd count of int16 values needs padding
def test_a_round_trip_keeps_faces_and_allpass_and_bounds_every_band(n):
    rng = np.random.default_rng(1)
    bands = [rng.normal(scale=s, size=(n, 3)) for s in (1e-4, 1e-2, 10.0)]
    tolerance = 1e-3
    allpass, faces, payload, (A, D, F) = payload_parts(n, bands, tolerance)
    np.testing.assert_array_equal(A, allpass.astype(np.float32))
    np.testing.assert_array_equal(F, faces)
    scales = np.frombuffer(payload, "<f4", 3, 4 * 3 * n)
    assert scales[0] > 0 and scales[1] > 0 and scales[2] == 0  # the large band cannot keep the bound
    np.testing.assert_array_equal(D[2], bands[2].astype(np.float32))
    span = 2.0  # the largest |g - 1| over GAIN_RANGE
    error = sum(span * np.abs(d - b).max() for d, b in zip(D, bands, strict=True))
    assert error <= tolerance


def test_the_bound_is_tight_enough_to_matter():
    """A band just under its share of the tolerance is int16, just over it float32."""
    share = 2 * 1e-3 / (1 * 2.0)  # 2 tol / (B span) for one band
    under, over = (np.full((4, 3), f * share * ss.compact.INT16_MAX) for f in (0.99, 1.01))
    assert ss.compact.band_scales([np.abs(under).max()], 1e-3)[0] > 0
    assert ss.compact.band_scales([np.abs(over).max()], 1e-3)[0] == 0


def test_a_truncated_payload_is_refused():
    _, _, payload, _ = payload_parts(5, [np.ones((5, 3))], 1.0)
    with pytest.raises(ValueError):
        ss.compact.decode(payload + b"\0\0\0\0", 5, 7, 1)
