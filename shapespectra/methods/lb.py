"""``lb``: the linear baseline, manifold harmonics (the Laplace-Beltrami filtering of the paper's Fig. 6).

The ``k`` smallest generalised eigenpairs of ``K(1) phi = lambda M phi``
(:func:`~shapespectra.harmonics.manifold_harmonics`), ordered by time ``t = 1 / lambda`` (fine
detail first, as the flows' bands) and grouped into ``bands`` contiguous bands, after band 0:
what the ``k`` eigenvectors do not span, every frequency above them (so a Smooth, which turns the
finest bands down, removes it); see :func:`~shapespectra.harmonics.lb_bands`.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from ..errors import ParameterError
from ..harmonics import lb_bands, shift_invert_backend
from ..params import MAX_BANDS, limited
from . import Method, register

MAX_EIGENVECTORS = 5000
"""The library's largest ``k``."""

DEFAULT_BANDS = 16


class LBParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    k: int = Field(
        200,
        ge=2,
        le=MAX_EIGENVECTORS,
        description="how many Laplace-Beltrami eigenvectors are computed (k)",
        json_schema_extra=limited("eigenvectors"),
    )
    bands: int | None = Field(
        None,
        ge=1,
        le=MAX_BANDS,
        description=f"how many contiguous bands the eigenvectors are grouped into (default: {DEFAULT_BANDS}); "
        "what they do not span is one band more, the finest",
        json_schema_extra=limited("bands"),
    )


@register
class LB(Method):
    name = "lb"
    summary = "linear baseline: Laplace-Beltrami eigenvectors (manifold harmonics), grouped by eigenvalue"
    reference = "Fig. 6 (the linear comparison)"
    Params = LBParams
    bytes_per_vertex = 9000
    seconds_per_vertex_step = 2.5e-6  # per vertex and eigenpair (its faces matter only in one assembly)
    time_knob = "k"
    memory_knob = "k"
    form = ("k", "bands")
    rank = 4

    quick_params = {"k": 40}
    cost_params = {"k": 100}

    def finish_params(self, values, given):
        # (k eigenvectors hold at least k - 1 modes that are not constant: a mesh of one part)
        values["bands"] = values["bands"] or min(DEFAULT_BANDS, values["k"] - 1)
        if values["bands"] > values["k"]:
            raise ParameterError("bands", f"must be at most k = {values['k']}, got {values['bands']}")
        return values

    def check_mesh(self, params, vertices, components):
        if params["k"] >= vertices - 1:
            raise ParameterError(
                "k", f"must be below the mesh's vertex count minus one ({vertices - 1}), got {params['k']}"
            )
        modes = params["k"] - components  # each component's constant is one of the k smallest
        if modes < 1:
            raise ParameterError(
                "k",
                f"must be above the mesh's {components:,} components (each has a constant eigenvector among the "
                f"smallest): at least {components + params['bands']:,} for {params['bands']} bands, got {params['k']}",
            )
        if params["bands"] > modes:
            raise ParameterError(
                "bands",
                f"must be at most the {modes} non-constant modes among k = {params['k']} eigenvectors of a mesh "
                f"of {components} component(s), got {params['bands']}",
            )

    def band_count(self, params):
        return params["bands"] + 1  # the remainder the eigenvectors do not span

    def cost_steps(self, params):
        return params["k"]  # Lanczos work grows with the pairs found (spectrum slicing beyond 200)

    def working_bytes(self, params, vertices, faces):
        # the eigenvectors and the Lanczos basis: 16 bytes per vertex and eigenvector. The
        # shift-invert LU factor grows faster than n; bytes_per_row covers it to about 2M vertices
        return vertices * (self.bytes_per_vertex + 16 * params["k"])

    def decompose(self, geom, params, progress=None, solver=None):
        result = lb_bands(geom, params["k"], params["bands"], progress)
        result.solver = f"ARPACK shift-invert ({shift_invert_backend(params['k'])})"
        return result
