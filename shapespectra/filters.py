"""Filters: per-band gains, and transfer functions ``H(t)`` turned into gains (method.md section 5).

Small ``t`` is fine detail, large ``t`` coarse shape. The residual always keeps gain 1.

========== =================================================== ==========================
kind       ``H(t)``                                            typical use
========== =================================================== ==========================
lowpass    ``stop`` for ``t < cutoff``, ``gain`` from there on  smoothing (stop = 0)
highpass   ``gain`` for ``t < cutoff``, ``stop`` from there on  keeping only detail
bandpass   ``gain`` on ``[t1, t2]``, ``stop`` elsewhere          exaggeration (gain > 1, stop = 1)
bandstop   ``stop`` on ``[t1, t2]``, ``gain`` elsewhere
piecewise  linear through ``points`` ``[(t, H), ...]`` (in log t with ``log_t``), constant outside
========== =================================================== ==========================

A band's gain is the mean of ``H`` over the times of its steps.

Presets (:data:`PRESETS`) are gains by a band's position in the spectrum, 0 for the finest band
and 1 for the coarsest: ``smooth`` drops the finer half, ``enhance`` doubles the finest third,
``exaggerate`` doubles the middle bands (a caricature).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .errors import ParameterError

MAX_GAIN = 1e3
"""Largest allowed absolute gain: beyond it a filter only produces numerical noise."""


PRESETS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "smooth": lambda x: np.where(x < 0.5, 0.0, 1.0),
    "enhance": lambda x: np.where(x < 0.34, 2.0, 1.0),
    "exaggerate": lambda x: np.where((x >= 0.34) & (x < 0.8), 2.0, 1.0),
}
"""Gain presets: ``rule(position)`` with ``position`` ``(B,)`` from 0 (finest band) to 1 (coarsest)."""


class Transfer(BaseModel):
    """A transfer function ``H(t)``; see the module docstring for each kind."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["lowpass", "highpass", "bandpass", "bandstop", "piecewise"]
    cutoff: float | None = Field(None, ge=0, description="lowpass, highpass: cut-off time")
    t1: float | None = Field(None, ge=0, description="bandpass, bandstop: start time")
    t2: float | None = Field(None, ge=0, description="bandpass, bandstop: end time")
    points: list[tuple[float, float]] | None = Field(
        None, description="piecewise: (t, H) pairs, t increasing"
    )
    log_t: bool = Field(
        False, description="piecewise: interpolate linearly in log t (a straight line on a log time axis)"
    )
    gain: float = Field(1.0, ge=-MAX_GAIN, le=MAX_GAIN, description="H in the pass region")
    stop: float = Field(0.0, ge=-MAX_GAIN, le=MAX_GAIN, description="H in the stop region")

    @model_validator(mode="after")
    def _fields_of_kind(self) -> Transfer:
        needs = {
            "lowpass": ("cutoff",),
            "highpass": ("cutoff",),
            "bandpass": ("t1", "t2"),
            "bandstop": ("t1", "t2"),
            "piecewise": ("points",),
        }[self.kind]
        missing = [name for name in needs if getattr(self, name) is None]
        if missing:
            raise ValueError(f"a {self.kind} transfer needs {' and '.join(missing)}")
        if self.t1 is not None and self.t2 is not None and self.t2 < self.t1:
            raise ValueError(f"t2 must not be below t1 (got t1={self.t1}, t2={self.t2})")
        if self.points is not None:
            t = np.array([p[0] for p in self.points], dtype=float)
            h = np.array([p[1] for p in self.points], dtype=float)
            if len(t) == 0 or not np.all(np.isfinite(t)) or not np.all(np.isfinite(h)):
                raise ValueError("points must be a non-empty list of finite (t, H) pairs")
            if np.any(np.diff(t) <= 0):
                raise ValueError("points must have strictly increasing t")
            if self.log_t and t[0] <= 0:
                raise ValueError("with log_t, every point's t must be positive")
            if np.abs(h).max() > MAX_GAIN:
                raise ValueError(f"H must lie within +-{MAX_GAIN:g}")
        return self

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """``H`` at times ``t`` ``(K,)``."""
        t = np.asarray(t, dtype=float)
        if self.kind == "piecewise":
            pts = np.asarray(self.points, dtype=float)
            if self.log_t:
                return np.interp(np.log(t), np.log(pts[:, 0]), pts[:, 1])
            return np.interp(t, pts[:, 0], pts[:, 1])
        if self.kind == "lowpass":
            inside = t >= self.cutoff
        elif self.kind == "highpass":
            inside = t < self.cutoff
        elif self.kind == "bandpass":
            inside = (t >= self.t1) & (t <= self.t2)
        else:
            inside = (t < self.t1) | (t > self.t2)
        return np.where(inside, self.gain, self.stop)


def as_transfer(transfer: Transfer | dict) -> Transfer:
    """A :class:`Transfer` from a dict (raises :class:`ParameterError`)."""
    if isinstance(transfer, Transfer):
        return transfer
    try:
        return Transfer(**transfer)
    except ValidationError as exc:
        error = exc.errors()[0]
        name = "transfer." + ".".join(str(p) for p in error["loc"]) if error["loc"] else "transfer"
        raise ParameterError(name, error["msg"]) from None
    except TypeError as exc:
        raise ParameterError("transfer", f"must be an object of the fields of Transfer ({exc})") from None


def gains_from_transfer(
    transfer: Transfer | dict, spectrum_times: np.ndarray, band_steps: np.ndarray
) -> np.ndarray:
    """Per-band gains ``(B,)``: the mean of ``H`` over each band's step times."""
    H = as_transfer(transfer)(spectrum_times)
    return np.array([H[first : last + 1].mean() for first, last in band_steps])


def check_gains(gains, bands: int) -> np.ndarray:
    """Gains as a ``(B,)`` float array; raises :class:`ParameterError` on a wrong count or value."""
    try:
        g = np.asarray(gains, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError("gains", "must be a list of numbers") from None
    if len(g) != bands:
        raise ParameterError("gains", f"needs exactly {bands} values (one per band), got {len(g)}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("gains", "must be finite numbers (no NaN or infinity)")
    if np.abs(g).max(initial=0) > MAX_GAIN:
        raise ParameterError("gains", f"must lie within +-{MAX_GAIN:g}, got {np.abs(g).max():g}")
    return g
