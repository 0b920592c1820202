"""The band table: its derived fields, gains, JSON round trip, and synthesis from its bands."""

import json

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.bands import BandTable, Synthesizer


def table(**fields) -> BandTable:
    """Four steps at t = 1, 2, 4, 8 in two bands; centre (1, 2, 3), scale 2."""
    base = {
        "method": "m1",
        "params": {"schedule": "geometric"},
        "band_steps": [[0, 1], [2, 3]],
        "spectrum_times": [1.0, 2.0, 4.0, 8.0],
        "spectrum": [0.5, 1.5, 2.0, 1.0],
        "center": [1.0, 2.0, 3.0],
        "scale": 2.0,
        "channels": 3,
        "has_base": False,
    }
    return BandTable(**{**base, **fields})


def test_derived_fields_by_hand():
    t = table()
    assert t.n_bands == 2
    np.testing.assert_array_equal(t.band_times, [[1, 2], [4, 8]])
    np.testing.assert_array_equal(t.energies, [2.0, 3.0])
    assert t.log_time_axis
    assert not table(params={"schedule": "uniform"}).log_time_axis
    assert table(method="lb", params={}).log_time_axis
    np.testing.assert_array_equal(t.gains(), [1, 1])
    np.testing.assert_array_equal(t.gains(transfer={"kind": "lowpass", "cutoff": 3}), [0, 1])
    with pytest.raises(ss.ParameterError, match="not both"):
        t.gains([1, 1], {"kind": "lowpass", "cutoff": 3})
    assert {name: g.tolist() for name, g in t.presets().items()} == {
        "smooth": [0, 1],
        "enhance": [2, 1],
        "exaggerate": [1, 1],
    }


def test_json_round_trip():
    t = table(stop_reason="stopped before step 4", steps_run=3)
    back = BandTable.from_json(json.loads(json.dumps(t.to_json())))
    for name in ("band_steps", "spectrum_times", "spectrum", "center"):
        np.testing.assert_array_equal(getattr(back, name), getattr(t, name))
    assert (back.method, back.params, back.scale, back.stop_reason, back.steps_run) == (
        "m1",
        {"schedule": "geometric"},
        2.0,
        "stopped before step 4",
        3,
    )


def test_to_vertices_and_displacement_by_hand():
    f = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(table().to_vertices(f), [[3, 2, 3], [1, 4, 3]])
    np.testing.assert_array_equal(table().displacement(f), 2 * f)
    offsets = table(channels=1, has_base=True)
    base = np.array([[0.0, 0, 0], [1, 1, 1]])
    direction = np.array([[0.0, 0, 1], [1, 0, 0]])
    f1 = np.array([[0.5], [-1.0]])
    np.testing.assert_array_equal(offsets.to_vertices(f1, base, direction), [[1, 2, 4], [1, 4, 5]])
    np.testing.assert_array_equal(offsets.displacement(f1, direction), [[0, 0, 1], [-2, 0, 0]])


@pytest.mark.parametrize("method", ["m1", "m3"])
def test_synthesizer_matches_synthesize_and_reads_only_changed_bands(cow, method):
    dec = ss.decompose(cow, method=method, steps=7)
    read = []

    def band(b):
        read.append(b)
        return dec.bands[b].astype(np.float32)

    synth = Synthesizer(dec.table, dec.f0, band, dec.base, dec.direction)
    size = np.ptp(cow.vertices)
    assert np.abs(synth.allpass - cow.vertices).max() < 1e-12 * size
    gains = np.ones(dec.n_bands)
    gains[[1, 4]] = [0.0, 2.5]
    assert np.abs(synth.vertices(gains) - dec.synthesize(gains)).max() < 1e-6 * size
    assert np.abs(synth.vertices(gains, np.float32) - dec.synthesize(gains)).max() < 1e-6 * size
    synth.vertices(gains)
    assert read == [1, 4]  # each band read once, and only those whose gain is not 1
    # the displacement is the change per unit of gain, for every method
    b = 4
    one = np.ones(dec.n_bands)
    two = one.copy()
    two[b] = 2.0
    assert np.abs(synth.displacement(b) - (dec.synthesize(two) - dec.synthesize(one))).max() < 1e-6 * size
