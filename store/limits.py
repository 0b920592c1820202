"""A deployment's limits on a decomposition request, checked before anything is queued.

One table (:data:`LIMITED_PARAMS`) says which method parameters a deployment bounds and by which
setting: submission checks it, and ``/v1/methods`` advertises the bounded ranges from it.
"""

from __future__ import annotations

import shapespectra as ss
from shapespectra.memory import peak_bytes, stored_bytes

from .config import Settings

LIMITED_PARAMS = {"steps": "max_steps", "base_steps": "max_steps", "bands": "max_bands", "k": "max_k"}
"""Method parameter -> the setting that bounds it on this deployment."""


def parameter_limits(settings: Settings) -> dict[str, int]:
    """The largest value of each bounded parameter on this deployment."""
    return {name: getattr(settings, setting) for name, setting in LIMITED_PARAMS.items()}


def check_request(
    settings: Settings, mesh: dict, method: str, params: dict, band_dtype: str = "float32"
) -> None:
    """Refuse a request past the deployment's limits (:class:`ParameterError` naming the limit).

    Parameters
    ----------
    mesh : the stored mesh's record (``vertices``)
    params : the resolved parameters
    """
    n = mesh["vertices"]
    chosen = ss.METHODS.lookup(method)
    chosen.check_mesh(params, n, mesh["components"])
    for name, limit in parameter_limits(settings).items():
        if name in params and params[name] > limit:
            raise ss.ParameterError(name, f"must be at most {limit} on this service, got {params[name]}")
    size = stored_bytes(method, n, params, band_dtype)
    if size > settings.max_result_bytes:
        raise ss.ParameterError(
            "bands",
            f"{params['bands']} bands of {n:,} vertices would take {size / 1e9:.1f} GB, more than "
            f"this service's {settings.max_result_bytes / 1e9:.1f} GB per decomposition; ask for fewer bands",
        )
    seconds = chosen.estimated_seconds(params, n)
    if seconds > settings.max_job_seconds:
        knob = "k" if "k" in params else "steps"
        raise ss.ParameterError(
            knob,
            f"{method} on {n:,} vertices with {knob} = {params[knob]} would take about {seconds / 60:.0f} min of "
            f"worker time, more than this service's {settings.max_job_seconds / 60:.0f} min (MAX_JOB_SECONDS); "
            f"decimate the mesh or ask for a smaller {knob}",
        )
    working = peak_bytes(method, n, params)
    if working > settings.max_job_memory_bytes:
        knob = "k" if "k" in params else "bands"
        raise ss.ParameterError(
            knob,
            f"{method} on {n:,} vertices with {knob} = {params[knob]} would need about "
            f"{working / 1e9:.1f} GB of worker memory, more than this service's "
            f"{settings.max_job_memory_bytes / 1e9:.1f} GB; decimate the mesh or ask for a smaller {knob}",
        )
