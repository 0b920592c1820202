"""Parameters of every method, their defaults and allowed ranges.

All times, step sizes and epsilons are in normalised units (unit total area, method.md section 2),
so one set of defaults serves every mesh. A unit-area sphere vanishes under ``m1`` at
``t = 0.0563`` and under ``m2`` at ``t = 0.0281`` (the semi-implicit steps about 9 % later). The
last spectral component sits at ``t_{steps-1}``, one geometric step before ``t_end``, so the
default ``t_end`` (0.1 and 0.05) puts it past those times: a shape's coarsest scale is in a band,
not only in the residual.

Schedules
---------
``uniform``
    ``t_k = k * dt``, ``k = 1..steps``; ``t_end`` is ``steps * dt``.
``geometric``
    ``t_1 = dt`` and ``t_steps = t_end``, log-spaced in between: fine details live at times
    orders of magnitude below the coarse shape's, and each gets its share of steps.
"""

from __future__ import annotations

from typing import Literal, get_args, get_origin

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .errors import ParameterError

METHODS = ("naive", "m1", "m2", "m3", "lb")

MAX_STEPS = 5000
MAX_BANDS = 256
MAX_EIGENVECTORS = 5000


class FlowParams(BaseModel):
    """Parameters shared by the four flows."""

    model_config = ConfigDict(extra="forbid")

    steps: int = Field(32, ge=2, le=MAX_STEPS, description="number of flow steps")
    dt: float = Field(1e-5, gt=0, le=10, description="uniform: step size; geometric: first time t_1")
    t_end: float | None = Field(0.1, gt=0, le=100, description="geometric: last time; uniform: steps * dt")
    schedule: Literal["uniform", "geometric"] = "geometric"
    eps: float = Field(1e-3, gt=0, le=10, description="regularisation of |grad u|")
    bands: int | None = Field(
        None,
        ge=1,
        le=MAX_BANDS,
        description="bands the steps are grouped into (default: one per step, at most 32)",
    )


class NaiveParams(FlowParams):
    pass


class M1Params(FlowParams):
    pass


class M2Params(FlowParams):
    t_end: float | None = Field(0.05, gt=0, le=100, description="geometric: last time; uniform: steps * dt")
    p: Literal[1, 2, 3] = Field(3, description="P of the conformalised P-Laplacian; 3 is zero-homogeneous")
    min_area_ratio: float = Field(
        1e-3,
        gt=0,
        lt=1,
        description="take no step from a shape whose area fell below this fraction of the initial area",
    )


class M3Params(FlowParams):
    steps: int = Field(10, ge=2, le=MAX_STEPS, description="number of TV flow steps")
    dt: float = Field(1e-5, gt=0, le=10, description="uniform: step size; geometric: first time t_1")
    t_end: float | None = Field(1e-2, gt=0, le=100, description="geometric: last time; uniform: steps * dt")
    eps: float = Field(5e-2, gt=0, le=10, description="regularisation of |grad f|")
    base_steps: int = Field(3, ge=0, le=1000, description="cMCF steps of the base shape")
    base_dt: float = Field(1e-3, gt=0, le=100, description="cMCF step size (normalised area units)")


class LBParams(BaseModel):
    """The linear baseline: manifold harmonics."""

    model_config = ConfigDict(extra="forbid")

    k: int = Field(200, ge=2, le=MAX_EIGENVECTORS, description="eigenvectors")
    bands: int | None = Field(None, ge=1, le=MAX_BANDS, description="bands (default 16)")


PARAM_MODELS: dict[str, type[BaseModel]] = {
    "naive": NaiveParams,
    "m1": M1Params,
    "m2": M2Params,
    "m3": M3Params,
    "lb": LBParams,
}


def param_types() -> dict[str, type]:
    """Every parameter name of every method with its scalar type (for command-line flags)."""
    types: dict[str, type] = {}
    for model in PARAM_MODELS.values():
        for name, field in model.model_fields.items():
            args = [a for a in get_args(field.annotation) if a is not type(None)] or [field.annotation]
            types[name] = type(args[0]) if get_origin(field.annotation) is Literal else args[0]
    return types


def check_method(method: str) -> str:
    if method not in PARAM_MODELS:
        raise ParameterError("method", f"must be one of {', '.join(METHODS)}, got {method!r}")
    return method


def resolve_params(method: str, **params) -> dict:
    """Validate ``params`` for ``method`` and fill every default.

    Raises
    ------
    ParameterError
        naming the first offending parameter and its allowed range.
    """
    model = PARAM_MODELS[check_method(method)]
    params = {k: v for k, v in params.items() if v is not None}
    try:
        values = model(**params).model_dump()
    except ValidationError as exc:
        error = exc.errors()[0]
        name = ".".join(str(part) for part in error["loc"]) or "params"
        if error["type"] == "extra_forbidden":
            allowed = ", ".join(model.model_fields)
            raise ParameterError(name, f"is not a parameter of {method}; allowed: {allowed}") from None
        raise ParameterError(name, f"{error['msg']} (got {error.get('input')!r})") from None
    if method == "lb":
        values["bands"] = values["bands"] or min(16, values["k"])
        if values["bands"] > values["k"]:
            raise ParameterError("bands", f"must be at most k = {values['k']}, got {values['bands']}")
        return values
    steps = values["steps"]
    if values["schedule"] == "uniform":
        if "t_end" in params and not np.isclose(params["t_end"], steps * values["dt"]):
            raise ParameterError("t_end", "with schedule 'uniform' give dt (t_end is steps * dt), not both")
        values["t_end"] = steps * values["dt"]
    elif values["t_end"] <= values["dt"]:
        raise ParameterError("t_end", f"must be greater than dt = {values['dt']}, got {values['t_end']}")
    values["bands"] = values["bands"] or min(steps - 1, 32)
    if values["bands"] > steps - 1:
        raise ParameterError(
            "bands",
            f"must be at most steps - 1 = {steps - 1} (one band per spectral component), got {values['bands']}",
        )
    return values


def flow_times(params: dict) -> np.ndarray:
    """Times ``t_0 = 0 < t_1 < ... < t_steps``, ``(steps + 1,)``, of a resolved flow schedule."""
    steps = params["steps"]
    if params["schedule"] == "uniform":
        return params["dt"] * np.arange(steps + 1, dtype=np.float64)
    return np.concatenate([[0.0], np.geomspace(params["dt"], params["t_end"], steps)])
