"""``m2``: the conformalised P-Laplacian, Eqs. (10)-(11) of Brokman & Gilboa (SSVM 2021).

Weight ``(sum_c |grad u_c|^2 + eps^2)^((P - 2) / 2)`` on the fixed metric, and the mass matrix
of the current shape (the ``sqrt(|g0| / |g_t|)`` factor of Eq. 10). P = 3 is zero-homogeneous;
P = 1 and 2 are the paper's Fig. 3 comparisons. A sphere of radius r is an eigenfunction with
``lambda = 2 sqrt(2) / r^2``: a unit-area sphere vanishes at ``t = 0.0281`` (about 0.031 with
semi-implicit steps). Of all unit-area shapes the sphere lasts longest, so the default ``t_end``,
0.035, puts its collapse in the last band; a shape that collapses sooner ends the flow a step or
two early on the area guard below, which is information, not a failure.

The mass of the evolving shape vanishes as it collapses to a point, and ``M_k + dt K(w_k)`` turns
singular. The flow takes no step whose system would be built on a shape of area below
``min_area_ratio`` of the initial area (the last state, reached from a definite system, is kept:
it holds the collapse), nor a step whose factorisation fails or whose solution is not finite.
Thin parts that pinch earlier keep the system definite: their rows become harmonic averages of
their neighbours.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field

from ..errors import ParameterError
from ..flows import summed_channels
from ..operators import lumped_mass
from ..params import FlowParams, finish_schedule, t_end_field
from . import FlowMethod, register

SPHERE_EIGENVALUE = 2 * math.sqrt(2) * 4 * math.pi
"""``lambda`` of the unit-area sphere under m2 with P = 3 (method.md section 6): the slowest shape."""


class M2Params(FlowParams):
    t_end: float | None = t_end_field(0.035)
    p: Literal[1, 2, 3] = Field(
        3,
        description="the exponent of the P-Laplacian: 3 is zero-homogeneous, 1 and 2 as in the paper's Fig. 3 (P)",
    )
    min_area_ratio: float = Field(
        1e-3,
        gt=0,
        lt=1,
        description="stop when the shrinking shape's area falls below this fraction of the initial area",
    )


@register
class M2(FlowMethod):
    name = "m2"
    summary = "conformalised 3-Laplace: edits extremities (limbs, heads) as a whole"
    reference = "Eqs. (10)-(11)"
    Params = M2Params
    # fitted so that an ordinary mesh (two faces a vertex, bench.scaling up to 2M vertices) costs
    # what it measured, and a face-heavy soup (eight, bench.costs) what it does
    bytes_per_vertex, bytes_per_face = 1100, 450
    seconds_per_vertex_step, seconds_per_face_step = 2.2e-6, 4e-7
    form = ("steps", "bands", "t_end", "p")
    rank = 2

    def finish_params(self, values, given):
        values = finish_schedule(values, given)
        # The first semi-implicit step shrinks the unit-area sphere by 1 / (1 + dt lambda); a first
        # step that leaves it below min_area_ratio leaves every shape there: the flow would stop
        # before its second step, with no spectrum.
        largest = (1 / math.sqrt(values["min_area_ratio"]) - 1) / SPHERE_EIGENVALUE
        if values["p"] == 3 and values["dt"] > largest:
            name = "min_area_ratio" if "dt" not in given and given.get("min_area_ratio") is not None else "dt"
            raise ParameterError(
                name,
                f"the first step at t = dt = {values['dt']:g} shrinks any unit-area shape below min_area_ratio = "
                f"{values['min_area_ratio']:g} of its area, so m2 stops before a second step; use a dt below "
                f"{largest:.3g} or a smaller min_area_ratio",
            )
        return values

    def weights(self, geom, u, params):
        """``(m,)``: ``(sum_c |grad u_c|^2 + eps^2)^((P - 2) / 2)``."""
        grad2 = summed_channels(geom.face_gradient_norms2(u))
        return (grad2 + params["eps"] ** 2) ** ((params["p"] - 2) / 2.0)

    def mass(self, geom, u, params):
        """The lumped mass ``(n,)`` of the current shape ``u``: the conformal factor of Eq. (10)."""
        return lumped_mass(u, geom.F)

    def min_area_ratio(self, params):
        return params["min_area_ratio"]
