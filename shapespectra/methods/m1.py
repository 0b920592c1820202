"""``m1``: shape spectral TV, Eq. (9) of Brokman & Gilboa (SSVM 2021).

One total-variation weight per face shared by x, y and z,
``w = 1 / sqrt(sum_c |grad u_c|^2 + eps^2)``, on the fixed metric of the input: the coordinates
move together, so the flow smooths the shape as a whole and commutes with rotations. A sphere of
radius r is an eigenfunction with ``lambda = sqrt(2) / r^2``: a unit-area sphere vanishes at
``t = 0.0563`` (method.md section 6).
"""

from __future__ import annotations

from ..flows import summed_channels, tv_weights
from ..params import TVParams
from . import FlowMethod, register


class M1Params(TVParams):
    pass


@register
class M1(FlowMethod):
    name = "m1"
    summary = "shape spectral TV: x, y, z share one TV weight; robust smoothing and enhancement"
    reference = "Eq. (9)"
    Params = M1Params
    # fitted so that an ordinary mesh (two faces a vertex, bench.scaling up to 2M vertices) costs
    # what it measured, and a face-heavy soup (eight, bench.costs) what it does
    bytes_per_vertex, bytes_per_face = 1100, 450
    seconds_per_vertex_step, seconds_per_face_step = 1.7e-6, 4e-7
    form = ("steps", "bands", "t_end", "eps")
    rank = 1

    def weights(self, geom, u, params):
        """``(m,)``: the TV weight of ``sum_c |grad u_c|^2`` (:func:`~shapespectra.flows.tv_weights`)."""
        return tv_weights(
            summed_channels(geom.face_gradient_norms2(u)), params["eps"], params["regularization"]
        )
