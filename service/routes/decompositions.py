"""/v1/decompositions: submit, poll, re-filter, plot."""

from __future__ import annotations

import json

import numpy as np
from fastapi import APIRouter, Query, Response
from fastapi.responses import JSONResponse

from shapespectra.export import export_mesh
from shapespectra.filters import check_gains, gains_from_transfer
from shapespectra.plot import figure_png, log_time_axis, plot_spectrum

from ..auth import ClientDep
from ..deps import ResourcesDep
from ..errors import ApiError
from ..schemas import DecompositionCreate, DecompositionPublic, FilterRequest
from .meshes import MEDIA_TYPES

router = APIRouter(prefix="/v1/decompositions", tags=["decompositions"])


def public(state: dict) -> DecompositionPublic:
    request, meta = state["request"], state["meta"]
    dec_id = request["id"]
    body = {
        "id": dec_id,
        "status": state["status"],
        "progress": state["progress"],
        "mesh_id": request["mesh_id"],
        "method": request["method"],
        "params": request["params"],
        "band_dtype": request.get("band_dtype", "float32"),
        "error": state["error"],
        "links": {"self": f"/v1/decompositions/{dec_id}", "mesh": f"/v1/meshes/{request['mesh_id']}"},
    }
    if meta is not None:
        body.update(
            bands=meta["bands"],
            spectrum=meta["spectrum"],
            bytes=meta["bytes"],
            stop_reason=meta["stop_reason"],
            layout={
                "vertices": meta["vertices"],
                "faces": meta["faces"],
                "channels": meta["channels"],
                "bands": len(meta["bands"]),
                "has_base": meta["has_base"],
                "center": meta["normalization"]["center"],
                "scale": meta["normalization"]["scale"],
            },
        )
        body["links"].update(
            filter=f"/v1/decompositions/{dec_id}/filter",
            spectrum=f"/v1/decompositions/{dec_id}/spectrum.png",
            bands=f"/v1/decompositions/{dec_id}/bands",
        )
    return DecompositionPublic(**body)


@router.post(
    "",
    response_model=DecompositionPublic,
    status_code=202,
    responses={
        200: {"description": "already finished", "model": DecompositionPublic},
        404: {"description": "unknown mesh"},
        422: {"description": "bad method or parameters"},
    },
)
def create_decomposition(body: DecompositionCreate, resources: ResourcesDep, client: ClientDep):
    state, finished = resources.jobs.submit(body.mesh_id, body.method, body.params, client, body.band_dtype)
    resources.metrics.cache.labels("decomposition", "hit" if finished else "miss").inc()
    dec = public(state)
    return JSONResponse(
        dec.model_dump(mode="json"),
        status_code=202 if dec.status in ("queued", "running") else 200,
        headers={"Location": f"/v1/decompositions/{dec.id}"},
    )


@router.get("/{dec_id}", response_model=DecompositionPublic)
def get_decomposition(dec_id: str, resources: ResourcesDep):
    return public(resources.jobs.state(dec_id))


def gains_for(body: FilterRequest, meta: dict) -> np.ndarray:
    B = len(meta["bands"])
    if body.transfer is not None:
        return gains_from_transfer(
            body.transfer, np.asarray(meta["spectrum"]["t"]), np.asarray(meta["band_steps"])
        )
    return check_gains(body.gains if body.gains is not None else np.ones(B), B)


@router.post(
    "/{dec_id}/filter",
    response_class=Response,
    responses={
        200: {
            "description": "the filtered mesh (binary glTF by default)",
            "content": {
                "model/gltf-binary": {"schema": {"type": "string", "format": "binary"}},
                "model/obj": {"schema": {"type": "string", "format": "binary"}},
                "application/x-ply": {"schema": {"type": "string", "format": "binary"}},
                "model/stl": {"schema": {"type": "string", "format": "binary"}},
                "application/json": {"schema": {"type": "object"}},
            },
        },
        409: {"description": "not finished (the message says its status)"},
        422: {"description": "wrong number of gains, or a bad transfer function"},
    },
)
def filter_decomposition(
    dec_id: str,
    body: FilterRequest,
    resources: ResourcesDep,
    format: str = Query("glb", pattern="^(glb|obj|ply|stl|json)$"),
):
    meta = resources.jobs.finished_meta(dec_id)
    gains = gains_for(body, meta)
    before = resources.refilter.hits
    cached = resources.refilter.get(resources.store, dec_id, meta)
    resources.metrics.cache.labels("refilter", "hit" if resources.refilter.hits > before else "miss").inc()
    headers = {"X-Gains": ",".join(f"{g:.6g}" for g in gains)}
    if format == "glb":
        return Response(cached.glb(gains), media_type=MEDIA_TYPES["glb"], headers=headers)
    V = cached.vertices(gains)
    if format == "json":
        content = json.dumps(
            {"vertices": V.tolist(), "faces": cached.faces.tolist(), "gains": gains.tolist()}
        )
        return Response(content, media_type="application/json", headers=headers)
    return Response(export_mesh(V, cached.faces, format), media_type=MEDIA_TYPES[format], headers=headers)


@router.get(
    "/{dec_id}/bands",
    response_class=Response,
    responses={
        200: {
            "description": "every band as raw float32, for recombining on the client (see BandsLayout)",
            "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}},
        },
        409: {"description": "not finished"},
    },
)
def get_bands(dec_id: str, resources: ResourcesDep):
    meta = resources.jobs.finished_meta(dec_id)
    parts = resources.store.field_parts(meta) + ["faces"]
    blobs = resources.store.result_bytes(dec_id, parts)
    if any(blob is None for blob in blobs):
        raise ApiError(409, f"decomposition {dec_id} has expired; POST it again to recompute")
    if meta.get("band_dtype") == "float16":  # the layout is float32 whatever the storage
        blobs = [
            np.frombuffer(b, "<f2").astype("<f4").tobytes() if p.startswith("band:") else b
            for p, b in zip(parts, blobs, strict=True)
        ]
    return Response(
        b"".join(blobs),
        media_type="application/octet-stream",
        headers={"Cache-Control": "private, max-age=3600"},
    )


@router.get(
    "/{dec_id}/spectrum.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}}}},
)
def spectrum_plot(dec_id: str, resources: ResourcesDep):
    meta = resources.jobs.finished_meta(dec_id)
    fig = plot_spectrum(
        meta["spectrum"]["t"],
        meta["spectrum"]["S"],
        meta["band_steps"],
        method=meta["method"],
        log_scale=log_time_axis(meta["method"], meta["params"]),
        stopped=bool(meta["stop_reason"]),
    )
    return Response(figure_png(fig), media_type="image/png")
