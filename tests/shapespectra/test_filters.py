"""Filters: gains and their checks, transfer functions turned into band gains, presets."""

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.filters import Transfer, check_gains, gains_from_transfer

# ten steps at t = 1..10 in four bands: steps {0, 1}, {2, 3, 4}, {5, 6}, {7, 8, 9}
T = np.arange(1.0, 11.0)
BAND_STEPS = np.array([[0, 1], [2, 4], [5, 6], [7, 9]])


@pytest.mark.parametrize(
    "gains, message",
    [
        ([1.0] * 3, "exactly 4 values"),
        ([np.nan] * 4, "finite"),
        ([np.inf] + [1.0] * 3, "finite"),
        ([1e9] * 4, "within"),
        ("abc", "numbers"),
    ],
)
def test_wrong_gains_are_refused(gains, message):
    with pytest.raises(ss.ParameterError, match=message):
        check_gains(gains, 4)


def test_each_kind_by_hand():
    def gains(**transfer):
        return gains_from_transfer(transfer, T, BAND_STEPS).tolist()

    assert gains(kind="lowpass", cutoff=3) == [0, 1, 1, 1]  # t >= 3 passes: band 1 is steps 3, 4, 5
    assert gains(kind="lowpass", cutoff=4) == [0, 2 / 3, 1, 1]
    assert gains(kind="highpass", cutoff=4) == [1, 1 / 3, 0, 0]
    assert gains(kind="bandpass", t1=3, t2=7, gain=2, stop=1) == [1, 2, 2, 1]
    assert gains(kind="bandstop", t1=3, t2=7) == [1, 0, 0, 1]
    # piecewise linear: H = t / 10, a band's gain is its mean time / 10
    assert gains(kind="piecewise", points=[(0, 0), (10, 1)]) == pytest.approx([0.15, 0.4, 0.65, 0.9])
    # constant outside the points
    assert gains(kind="piecewise", points=[(4, 2), (5, 2)]) == [2, 2, 2, 2]
    # linear in log t: H = log2(t) / log2(8) from t = 1 to 8, then 1
    expected = [np.mean(np.minimum(np.log2(T[a : b + 1]) / 3, 1)) for a, b in BAND_STEPS]
    assert gains(kind="piecewise", points=[(1, 0), (8, 1)], log_t=True) == pytest.approx(expected)


@pytest.mark.parametrize(
    "transfer, message",
    [
        ({"kind": "lowpass"}, "needs cutoff"),
        ({"kind": "bandpass", "t1": 2.0, "t2": 1.0}, "t2 must not be below t1"),
        ({"kind": "piecewise", "points": [(1.0, 0.0), (0.5, 1.0)]}, "strictly increasing"),
        ({"kind": "notch", "cutoff": 1.0}, "transfer.kind"),
        ({"kind": "lowpass", "cutoff": 1.0, "gain": 1e6}, "transfer.gain"),
        ({"kind": "lowpass", "cutoff": 1.0, "volume": 11}, "transfer.volume"),
        ({"kind": "piecewise", "points": [(0.0, 1.0), (1.0, 2.0)], "log_t": True}, "must be positive"),
    ],
)
def test_bad_transfer_functions_are_refused(transfer, message):
    with pytest.raises(ss.ParameterError, match=message):
        gains_from_transfer(transfer, T, BAND_STEPS)


def test_a_transfer_is_callable():
    H = Transfer(kind="bandpass", t1=2, t2=4, gain=3)
    np.testing.assert_array_equal(H(np.array([1, 2, 3, 4, 5])), [0, 3, 3, 3, 0])


def test_presets_by_position():
    x = np.linspace(0, 1, 10)  # ten bands, finest first
    np.testing.assert_array_equal(ss.PRESETS["smooth"](x), [0] * 5 + [1] * 5)
    np.testing.assert_array_equal(ss.PRESETS["enhance"](x), [2] * 4 + [1] * 6)
    np.testing.assert_array_equal(ss.PRESETS["exaggerate"](x), [1] * 4 + [2] * 4 + [1] * 2)
