"""``m3``: directional shape TV, Sec. 3.4 of Brokman & Gilboa (SSVM 2021).

1. A base shape ``S_hat``: ``base_steps`` steps of unscaled conformalised mean curvature flow,
   ``(M(V_k) + tau L0) V_{k+1} = M(V_k) V_k`` with ``L0 = K(1)`` fixed and ``tau = base_dt``.
2. The offset ``d = V0 - S_hat``, its sign ``alpha = sign(d . n)`` against the area-weighted
   vertex normal ``n`` (``+1`` at 0), the scalar ``f0 = alpha |d|`` and the unit direction
   ``d_hat = alpha d / |d|`` (``n`` where ``|d|`` is negligible: never NaN).
3. The scalar TV flow of ``f0`` on the fixed metric, ``w = 1 / sqrt(|grad f|^2 + eps^2)``.
4. Synthesis ``V = S_hat + d_hat f``: a filter moves each vertex along its own direction, which
   keeps edges sharp.

On a sphere ``S_hat`` is a concentric sphere and ``f0`` is constant: every band is zero and
everything stays in the residual.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from ..flows import tv_weights
from ..operators import face_gradient_norms2, lumped_mass, vertex_normals
from ..params import MAX_STEPS, FlowParams, t_end_field
from . import FlowMethod, FlowStart, register


class M3Params(FlowParams):
    steps: int = Field(10, ge=2, le=MAX_STEPS, description="how many TV flow steps follow the base shape")
    t_end: float | None = t_end_field(1e-2)
    eps: float = Field(
        5e-2,
        gt=0,
        le=10,
        description="how much small gradients are rounded off (eps in 1 / sqrt(|grad f|^2 + eps^2))",
    )
    base_steps: int = Field(
        3, ge=0, le=1000, description="how many smoothing steps make the base shape (cMCF iterations)"
    )
    base_dt: float = Field(
        1e-3, gt=0, le=100, description="how far each base smoothing step goes (cMCF step tau)"
    )


@register
class M3(FlowMethod):
    name = "m3"
    summary = "directional shape TV: TV flow of the offset from a smoothed base; edge-preserving detail"
    reference = "Sec. 3.4"
    Params = M3Params
    channels = 1
    has_base = True
    bytes_per_vertex = 1900
    seconds_per_vertex_step = 3e-6
    form = ("steps", "bands", "t_end", "eps", "base_steps", "base_dt")
    rank = 0

    def weights(self, geom, u, params):
        """``(m,)``: ``1 / sqrt(|grad f|^2 + eps^2)`` of the scalar ``f`` ``(n, 1)``."""
        return tv_weights(face_gradient_norms2(geom.G, u)[:, 0], params["eps"])

    def cost_steps(self, params):
        return params["steps"] + params["base_steps"]

    def start(self, geom, params, solver):
        base, direction, f0 = m3_base(geom, params["base_steps"], params["base_dt"], solver)
        return FlowStart(f0, base, direction)


def m3_base(geom, base_steps: int, base_dt: float, solver) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base shape, directions and signed offsets of directional shape TV (steps 1 and 2 above).

    Parameters
    ----------
    geom : :class:`~shapespectra.operators.Geometry`
    base_steps, base_dt : cMCF iterations and step
    solver : a :class:`~shapespectra.solver.SPDSolver` of ``geom``'s pattern (not closed here)

    Returns
    -------
    S_hat : (n, 3), d_hat : (n, 3), f0 : (n, 1), all normalised
    """
    asm = geom.assembler
    ones = np.ones(len(geom.F))
    S = geom.V.copy()
    for _ in range(base_steps):
        mass = lumped_mass(S, geom.F)
        solver.factor(asm.system_data(mass, base_dt, ones))
        S = solver.solve(mass[:, None] * S)
    d = geom.V - S
    normals = vertex_normals(geom.V, geom.F)
    alpha = np.where(np.einsum("ij,ij->i", d, normals) < 0, -1.0, 1.0)
    length = np.linalg.norm(d, axis=1)
    tiny = length <= 1e-12
    d_hat = np.where(tiny[:, None], normals, alpha[:, None] * d / np.where(tiny, 1.0, length)[:, None])
    return S, d_hat, (alpha * length)[:, None]
