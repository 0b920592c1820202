"""A batch's policy: many meshes, one method and filter, all checked before any is queued, all
within the client's quota or none, rolled back if a submission fails; the routes only parse and
answer (:mod:`service.routes.batches`)."""

from __future__ import annotations

import uuid

import shapespectra as ss

from . import access
from .deps import Resources
from .schemas import BatchCreate, FilterRequest


def create(resources: Resources, body: BatchCreate, client: str) -> dict:
    """Queue ``body``'s decompositions for ``client`` and store the batch; its record
    ``{id, items: [{mesh_id, decomposition_id}], filter, format}``.

    Every item is checked (its mesh's access, its parameters and limits, the filter's gains
    against the band count) before anything is queued; the whole batch is reserved within the
    client's quota (:meth:`store.Jobs.reserve`), and what was not submitted is released when a
    submission fails.
    """
    for mesh_id in body.mesh_ids:
        access.check(resources, "mesh", mesh_id, client)
    requests = [
        resources.jobs.prepare(mesh_id, body.method, body.params, parts=body.parts, client=client)
        for mesh_id in body.mesh_ids
    ]
    planned = ss.METHODS.lookup(body.method).band_count(requests[0]["params"])
    if body.filter.gains is not None and len(body.filter.gains) != planned:
        raise ss.ParameterError(
            "filter.gains",
            f"needs exactly {planned} values (one per band of {body.method}), got {len(body.filter.gains)}",
        )
    ids = [request["id"] for request in requests]
    resources.jobs.reserve(client, ids)
    items = []
    try:
        for mesh_id in body.mesh_ids:
            state, _ = resources.jobs.submit(mesh_id, body.method, body.params, client, parts=body.parts)
            access.claim(resources, "decomposition", state["request"]["id"], client)
            items.append({"mesh_id": mesh_id, "decomposition_id": state["request"]["id"]})
    except BaseException:
        resources.jobs.release(client, ids[len(items) :])
        raise
    record = {
        "id": uuid.uuid4().hex,
        "items": items,
        "filter": body.filter.model_dump(mode="json"),
        "format": body.format,
    }
    resources.store.put_batch(record["id"], record)
    access.claim(resources, "batch", record["id"], client)
    return record


def item_gains(spec: FilterRequest, table: ss.BandTable) -> list[float] | None:
    """The gains of a batch's filter for one item's bands.

    A batch's explicit gains are checked against the planned band count before anything is
    queued; a flow that stopped early (m2 collapsing) has fewer bands, and its gains are the
    first ones given.
    """
    if spec.gains is not None and table.stop_reason and len(spec.gains) > table.n_bands:
        return spec.gains[: table.n_bands]
    return spec.gains
