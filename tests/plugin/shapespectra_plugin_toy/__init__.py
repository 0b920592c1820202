"""A toy method of another package: linear heat flow, declared as the registry asks, registered
by ShapeSpectra through the ``shapespectra.methods`` entry point group."""

from __future__ import annotations

import numpy as np
from pydantic import Field

import shapespectra as ss
from shapespectra.params import FlowParams


class PlugToyParams(FlowParams):
    stiffness: float = Field(1.0, gt=0, le=10, description="how strongly the plug-in's flow smooths")


class PlugToy(ss.FlowMethod):
    """Linear heat flow: the same weight on every face."""

    name = "plugtoy"
    summary = "a method from another installed package (a plug-in test): uniform Laplacian smoothing"
    reference = "none (a plug-in test)"
    Params = PlugToyParams
    bytes_per_vertex = 1500
    seconds_per_vertex_step = 1e-6
    form = ("steps", "stiffness")
    rank = 60

    def weights(self, geom, u, params):
        return np.full(len(geom.F), params["stiffness"])
