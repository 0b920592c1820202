"""A probe method, registered by tests to prove that a method is one module: it appears in the
library, the command line, the API and the page without any other change."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from pydantic import Field

import shapespectra as ss
from shapespectra.params import FlowParams


class ProbeParams(FlowParams):
    stiffness: float = Field(
        1.0, gt=0, le=10, description="how strongly the probe flow smooths (a test parameter)"
    )


class Probe(ss.FlowMethod):
    """Linear heat flow: the same weight on every face."""

    name = "probe"
    summary = "a probe flow for tests: uniform Laplacian smoothing"
    reference = "none (a test)"
    Params = ProbeParams
    bytes_per_vertex = 1500
    seconds_per_vertex_step = 1e-6
    form = ("steps", "stiffness")
    rank = 90

    def weights(self, geom, u, params):
        return np.full(len(geom.F), params["stiffness"])


@contextmanager
def probe_registered() -> Iterator[ss.Method]:
    """The probe method in :data:`shapespectra.METHODS` for the duration of the block."""
    ss.register(Probe)
    try:
        yield ss.METHODS["probe"]
    finally:
        ss.METHODS.unregister("probe")
