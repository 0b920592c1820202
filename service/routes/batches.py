"""/v1/batches: many meshes, one method and filter, queued together."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response
from fastapi.responses import JSONResponse

from store import NotFound

from .. import access, batches
from ..admission import HeavyDep
from ..auth import ClientDep
from ..deps import Resources, ResourcesDep
from ..output import MESH_FILE_RESPONSE, mesh_file
from ..schemas import MAX_BATCH_ITEMS, BatchCreate, BatchItem, BatchPublic, FilterRequest
from .decompositions import finished, untangled_header

router = APIRouter(prefix="/v1/batches", tags=["batches"])


@router.post(
    "", response_model=BatchPublic, status_code=202, responses={404: {"description": "an unknown mesh"}}
)
def create_batch(body: BatchCreate, resources: ResourcesDep, client: ClientDep):
    record = batches.create(resources, body, client)
    return JSONResponse(
        _public(resources, record).model_dump(mode="json"),
        status_code=202,
        headers={"Location": f"/v1/batches/{record['id']}"},
    )


def _public(resources: Resources, record: dict, offset: int = 0, limit: int = MAX_BATCH_ITEMS) -> BatchPublic:
    """The batch's state: its status and progress over every item (one bulk read of their
    states), and the items ``offset`` to ``offset + limit``."""
    states = resources.jobs.states([item["decomposition_id"] for item in record["items"]])
    statuses = {state["status"] for state in states}
    status = (
        "running"
        if statuses & {"queued", "running"}
        else ("failed" if statuses - {"finished"} else "finished")
    )
    progress = sum(state["progress"] for state in states) / len(states)
    items = [
        BatchItem(
            mesh_id=item["mesh_id"],
            decomposition_id=item["decomposition_id"],
            status=state["status"],
            progress=state["progress"],
            error=state["error"],
            result=f"/v1/batches/{record['id']}/items/{i}/result" if state["status"] == "finished" else None,
        )
        for i, (item, state) in enumerate(zip(record["items"], states, strict=True))
        if offset <= i < offset + limit
    ]
    return BatchPublic(
        id=record["id"], status=status, progress=progress, total=len(states), offset=offset, items=items
    )


@router.get("/{batch_id}", response_model=BatchPublic)
def get_batch(
    batch_id: access.OwnedBatch,
    resources: ResourcesDep,
    _: HeavyDep,
    offset: Annotated[int, Query(ge=0, description="the first item listed")] = 0,
    limit: Annotated[
        int, Query(ge=1, le=MAX_BATCH_ITEMS, description="how many items are listed")
    ] = MAX_BATCH_ITEMS,
):
    """The batch's status and progress over all its items, and the items ``offset`` to
    ``offset + limit`` (all of them by default). A read of a thousand items' states is a heavy
    request, bounded as the re-filters are (MAX_CONCURRENT_REFILTERS)."""
    return _public(resources, resources.store.batch(batch_id), offset, limit)


@router.get(
    "/{batch_id}/items/{index}/result",
    response_class=Response,
    responses={200: MESH_FILE_RESPONSE, 409: {"description": "the item is not finished"}},
)
def batch_result(
    batch_id: access.OwnedBatch, index: int, resources: ResourcesDep, client: ClientDep, _: HeavyDep
):
    record = resources.store.batch(batch_id)
    if not 0 <= index < len(record["items"]):
        raise NotFound("batch item", f"{batch_id}/{index}")
    dec_id = record["items"][index]["decomposition_id"]
    access.check(resources, "decomposition", dec_id, client)  # (a key may have withdrawn it since)
    cached = finished(resources, dec_id)
    spec = FilterRequest(**record["filter"])
    gains = cached.table.gains(batches.item_gains(spec, cached.table), spec.transfer)
    content, filtered = cached.encode(gains, record["format"], untangle=spec.untangle)
    return mesh_file(content, record["format"], headers=untangled_header(filtered))
