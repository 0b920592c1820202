"""/v1/methods: the methods, their parameters, defaults and ranges (for forms and clients)."""

from __future__ import annotations

from fastapi import APIRouter

from shapespectra.params import PARAM_MODELS

router = APIRouter(prefix="/v1", tags=["methods"])

DESCRIPTIONS = {
    "m3": "Directional shape TV (Sec. 3.4): TV flow of the offset from a smoothed base; edge-preserving detail.",
    "m1": "Shape spectral TV (Eq. 9): x, y, z share one TV weight; robust smoothing and enhancement.",
    "m2": "Conformalised 3-Laplace (Eq. 11): edits extremities (limbs, heads) as a whole.",
    "naive": "Per-coordinate TV (Sec. 3.1): each coordinate alone; squares shapes toward the axes.",
    "lb": "Linear baseline: Laplace-Beltrami eigenvectors (manifold harmonics), grouped by eigenvalue.",
}


@router.get("/methods")
def list_methods() -> dict:
    """Every method with a one-line description and the JSON schema of its parameters."""
    out = {}
    for method in ("m3", "m1", "m2", "naive", "lb"):
        schema = PARAM_MODELS[method].model_json_schema()
        out[method] = {"description": DESCRIPTIONS[method], "params": schema["properties"]}
    return out
