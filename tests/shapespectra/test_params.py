"""Parameter resolution: defaults, schedules and every refusal naming its parameter and range."""

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.params import flow_times


def test_every_default_is_filled():
    assert ss.resolve_params("m3", steps=6) == {
        "steps": 6,
        "dt": 1e-5,
        "t_end": 1e-2,
        "schedule": "geometric",
        "eps": 5e-2,
        "bands": 5,
        "base_steps": 3,
        "base_dt": 1e-3,
        "direction": "normal",
        "regularization": "smooth",
    }
    assert ss.resolve_params("m1")["bands"] == 31  # one per component, at most 32
    assert ss.resolve_params("m1", steps=40)["bands"] == 32
    assert ss.resolve_params("lb") == {"k": 200, "bands": 16}
    assert (
        ss.resolve_params("lb", k=10)["bands"] == 9
    )  # the k - 1 modes of a one-part mesh, and the remainder
    assert ss.resolve_params("m2", steps=5, bands=None)["bands"] == 4  # None counts as not given


def test_schedules():
    np.testing.assert_allclose(
        flow_times(ss.resolve_params("m1", steps=5, dt=1e-4, t_end=1e-2)), [0, *np.geomspace(1e-4, 1e-2, 5)]
    )
    uniform = ss.resolve_params("m1", steps=5, dt=1e-3, schedule="uniform")
    assert uniform["t_end"] == pytest.approx(5e-3)
    np.testing.assert_allclose(flow_times(uniform), [0, 1e-3, 2e-3, 3e-3, 4e-3, 5e-3])
    # a t_end that agrees with steps * dt is no contradiction
    assert ss.resolve_params("m1", steps=5, dt=1e-3, t_end=5e-3, schedule="uniform")[
        "t_end"
    ] == pytest.approx(5e-3)


@pytest.mark.parametrize(
    "params, name, message",
    [
        ({"method": "m4"}, "method", f"must be one of {', '.join(ss.METHODS)}, got 'm4'"),
        ({"dt": -1.0}, "dt", "greater than 0"),
        ({"steps": 1}, "steps", "greater than or equal to 2"),
        ({"schedule": "log"}, "schedule", "'uniform' or 'geometric'"),
        ({"bands": 40, "steps": 10}, "bands", "at most steps - 1 = 9"),
        ({"dt": 0.1, "t_end": 0.01}, "t_end", "greater than dt"),
        ({"method": "m2", "p": 4}, "p", "1, 2 or 3"),
        (
            {"method": "m1", "k": 10},
            "k",
            "not a parameter of m1; allowed: steps, dt, t_end, schedule, eps, bands",
        ),
        ({"method": "lb", "k": 1}, "k", "greater than or equal to 2"),
        ({"method": "lb", "k": 5, "bands": 6}, "bands", "at most k = 5"),
        ({"method": "m3", "base_steps": -1}, "base_steps", "greater than or equal to 0"),
        ({"schedule": "uniform", "dt": 1e-3, "t_end": 1.0}, "t_end", "not both"),
    ],
)
def test_refusals_name_the_parameter_and_range(params, name, message):
    params = {"method": "m1", **params}
    with pytest.raises(ss.ParameterError, match=message) as info:
        ss.resolve_params(params.pop("method"), **params)
    assert info.value.name == name
    assert str(info.value).startswith(f"{name}:")


def test_decompose_refuses_before_any_work(cow):
    with pytest.raises(ss.ParameterError, match="k: must be below the mesh's vertex count minus one"):
        ss.decompose(cow.vertices[:40], cow.faces[np.all(cow.faces < 40, axis=1)], method="lb", k=50)
