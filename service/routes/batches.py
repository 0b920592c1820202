"""/v1/batches: many meshes, one method and filter, queued together."""

from __future__ import annotations

import json
import uuid

from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse

from shapespectra.export import export_mesh

from ..auth import ClientDep
from ..deps import ResourcesDep
from ..errors import mesh_missing, not_found
from ..schemas import BatchCreate, BatchItem, BatchPublic, FilterRequest
from .decompositions import gains_for
from .meshes import MEDIA_TYPES, MESH_FILE_RESPONSE

router = APIRouter(prefix="/v1/batches", tags=["batches"])


def _key(resources, batch_id: str) -> str:
    return f"{resources.settings.key_prefix}batch:{batch_id}"


def _load(resources, batch_id: str) -> dict:
    raw = resources.redis.get(_key(resources, batch_id))
    if raw is None:
        raise not_found("batch", batch_id)
    return json.loads(raw)


@router.post(
    "", response_model=BatchPublic, status_code=202, responses={404: {"description": "an unknown mesh"}}
)
def create_batch(body: BatchCreate, resources: ResourcesDep, client: ClientDep):
    for mesh_id in body.mesh_ids:  # refuse the whole batch before queueing any of it
        if resources.store.mesh_meta(mesh_id) is None:
            raise mesh_missing(resources.store, mesh_id)
    items = []
    for mesh_id in body.mesh_ids:
        state, _ = resources.jobs.submit(mesh_id, body.method, body.params, client)
        items.append({"mesh_id": mesh_id, "decomposition_id": state["request"]["id"]})
    batch_id = uuid.uuid4().hex
    record = {
        "id": batch_id,
        "items": items,
        "filter": body.filter.model_dump(mode="json"),
        "format": body.format,
    }
    resources.redis.set(
        _key(resources, batch_id), json.dumps(record), ex=resources.settings.result_ttl_seconds
    )
    return JSONResponse(
        _public(resources, record).model_dump(mode="json"),
        status_code=202,
        headers={"Location": f"/v1/batches/{batch_id}"},
    )


def _public(resources, record: dict) -> BatchPublic:
    items = []
    for i, item in enumerate(record["items"]):
        state = resources.jobs.state(item["decomposition_id"])
        finished = state["status"] == "finished"
        items.append(
            BatchItem(
                mesh_id=item["mesh_id"],
                decomposition_id=item["decomposition_id"],
                status=state["status"],
                progress=state["progress"],
                error=state["error"],
                result=f"/v1/batches/{record['id']}/items/{i}/result" if finished else None,
            )
        )
    statuses = {item.status for item in items}
    status = (
        "running"
        if statuses & {"queued", "running"}
        else ("failed" if statuses - {"finished"} else "finished")
    )
    progress = sum(item.progress for item in items) / len(items)
    return BatchPublic(id=record["id"], status=status, progress=progress, items=items)


@router.get("/{batch_id}", response_model=BatchPublic)
def get_batch(batch_id: str, resources: ResourcesDep):
    return _public(resources, _load(resources, batch_id))


@router.get(
    "/{batch_id}/items/{index}/result",
    response_class=Response,
    responses={
        200: MESH_FILE_RESPONSE,
        409: {"description": "the item is not finished"},
    },
)
def batch_result(batch_id: str, index: int, resources: ResourcesDep):
    record = _load(resources, batch_id)
    if not 0 <= index < len(record["items"]):
        raise not_found("batch item", f"{batch_id}/{index}")
    dec_id = record["items"][index]["decomposition_id"]
    meta = resources.jobs.finished_meta(dec_id)
    gains = gains_for(FilterRequest(**record["filter"]), meta)
    cached = resources.refilter.get(resources.store, dec_id, meta)
    fmt = record["format"]
    content = cached.glb(gains) if fmt == "glb" else export_mesh(cached.vertices(gains), cached.faces, fmt)
    return Response(content, media_type=MEDIA_TYPES[fmt])
