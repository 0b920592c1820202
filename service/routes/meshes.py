"""/v1/meshes: upload, read, download, delete."""

from __future__ import annotations

import functools
from pathlib import PurePath

from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse

import shapespectra as ss
from shapespectra.formats import HEAD_BYTES, KEEPERS, READERS, sniff_format
from shapespectra.intake import cleaned_counts
from store import Store
from store.errors import NotFound

from .. import access
from ..admission import HeavyDep
from ..auth import ClientDep
from ..deps import ResourcesDep
from ..errors import UnsupportedFormat
from ..output import (
    ASSET_QUERY,
    COMPRESS_QUERY,
    MESH_FILE_RESPONSE,
    OUTPUT_FORMAT_QUERY,
    bare_format,
    choose_output,
    kept_headers,
    mesh_file,
)
from ..schemas import MeshPublic
from ..upload import Upload, read_upload

router = APIRouter(prefix="/v1/meshes", tags=["meshes"])


def _format_of(explicit: str | None, upload: Upload) -> str:
    fmt = explicit or (PurePath(upload.name).suffix.lstrip(".").lower() if upload.name else None)
    if not fmt:
        upload.file.seek(0)
        fmt = sniff_format(upload.file.read(HEAD_BYTES), upload.size)
        upload.file.seek(0)
    if not fmt:
        raise UnsupportedFormat(
            f"cannot tell the mesh format; name it with ?format= (one of {', '.join(READERS)})"
        )
    fmt = fmt.lower()
    if fmt not in READERS:
        raise UnsupportedFormat(f"unsupported mesh format {fmt!r}; use one of {', '.join(READERS)}")
    return fmt


def public(view: dict) -> MeshPublic:
    """A client's view of a mesh (:meth:`store.Store.mesh_view`) as the API shows it."""
    fields = {k: view[k] for k in MeshPublic.model_fields if k in view}
    return MeshPublic(
        **fields,
        cleaned=cleaned_counts(view["report"]),
        scene_meshes=Store.scene_meshes(view),
        answer_format=choose_output(None, Store.kept_format(view), True, "none")[0],
    )


@router.post(
    "",
    response_model=MeshPublic,
    status_code=201,
    summary="Upload a mesh (multipart field `file`, or the raw body with ?format=)",
    responses={
        200: {"description": "the same geometry was already stored", "model": MeshPublic},
        413: {"description": "larger than the byte limit"},
        415: {"description": "unknown format"},
        422: {"description": "unusable mesh"},
    },
    openapi_extra={
        "requestBody": {
            "content": {
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "properties": {"file": {"type": "string", "format": "binary"}},
                        "required": ["file"],
                    }
                },
                "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
            }
        }
    },
)
async def upload_mesh(
    request: Request,
    resources: ResourcesDep,
    client: ClientDep,
    format: str | None = Query(
        None, description=f"one of {', '.join(READERS)}; default from the file name or content"
    ),
):
    """Read the upload in a reader process (:mod:`service.intake`), keep the file when its layout
    can be written back, and store the mesh as this client's. 201 when the client had no upload
    of this geometry, 200 when it replaces the client's own: whether anyone else uploaded it
    changes nothing of the answer."""
    s = resources.settings
    with await read_upload(request, s.max_upload_bytes) as upload:
        if not upload.size:
            raise ss.MeshError("the upload is empty")
        fmt = _format_of(format, upload)
        tenant = client if s.api_keys else None  # with keys, no one key may hold every reader
        result = await resources.intake.read(upload, fmt, s.read_limits(), request.is_disconnected, tenant)
        kept = bool(result.asset and result.asset.get("kept"))

        def store() -> tuple[dict, bool]:
            put = functools.partial(resources.store.put_mesh, parts=result.parts, summary=result.summary)
            if not kept:
                return put(result.mesh, upload.name, client, result.asset)
            with upload.mapped() as source:  # the file as uploaded, mapped, not copied into this process
                return put(result.mesh, upload.name, client, result.asset, source, result.plan)

        view, created = await run_in_threadpool(store)
    access.claim(resources, "mesh", result.mesh.hash, client)
    return JSONResponse(
        public(view).model_dump(),
        status_code=201 if created else 200,
        headers={"Location": f"/v1/meshes/{result.mesh.hash}"},
    )


@router.get("/{mesh_id}", response_model=MeshPublic)
def get_mesh(mesh_id: access.OwnedMesh, resources: ResourcesDep, client: ClientDep):
    return public(resources.store.require_mesh_view(mesh_id, client))


@router.get("/{mesh_id}/file", response_class=Response, responses={200: MESH_FILE_RESPONSE})
def get_mesh_file(
    mesh_id: access.OwnedMesh,
    resources: ResourcesDep,
    client: ClientDep,
    _: HeavyDep,
    format: str | None = OUTPUT_FORMAT_QUERY,
    compress: str = COMPRESS_QUERY,
    asset: bool = ASSET_QUERY,
):
    own = resources.store.kept_format(resources.store.require_mesh_view(mesh_id, client))
    wanted, as_kept = choose_output(format, own, asset, compress)
    if as_kept:
        source, _ = resources.store.mesh_asset(mesh_id, client)
        if source is not None:
            notes = []
            if compress != "none":  # choose_output let only a format that compresses kept files through
                source, notes = KEEPERS[own].compress(source, compress)
            return mesh_file(source, own, filename=f"{mesh_id[:12]}.{own}", headers=kept_headers(notes))
    chosen = ss.EXPORT_FORMATS.lookup(bare_format(wanted))
    chosen.check_compress(compress)
    mesh = resources.store.require_mesh(mesh_id)
    content = ss.export_mesh(mesh.vertices, mesh.faces, chosen.name, compress)
    return mesh_file(content, chosen.name, filename=f"{mesh_id[:12]}.{chosen.name}")


@router.get(
    "/{mesh_id}/asset-map",
    responses={404: {"description": "unknown mesh, or none of its asset is kept"}},
)
def get_asset_map(mesh_id: access.OwnedMesh, resources: ResourcesDep, client: ClientDep, _: HeavyDep) -> dict:
    """For a mesh whose uploaded GLB this client keeps: per primitive of it (mesh and primitive
    index), the cleaned vertex each of its vertices takes its position from (-1: none, kept as it
    was). A client that recombines the bands itself moves a textured copy of the asset with it."""
    mesh = resources.store.require_mesh(mesh_id)
    source, plan = resources.store.mesh_asset(mesh_id, client)
    if source is None or resources.store.kept_asset(mesh_id, client)[0] != "glb":
        raise NotFound("kept GLB of mesh", mesh_id)
    return {"primitives": ss.formats.asset_from_plan(source, plan, mesh.faces).vertex_map}


@router.delete("/{mesh_id}", status_code=204, response_class=Response)
def delete_mesh(mesh_id: access.OwnedMesh, resources: ResourcesDep, client: ClientDep):
    """Delete this client's upload of a mesh (its record and kept file); the geometry goes with
    the last client that claims it."""
    if access.release(resources, "mesh", mesh_id, client):
        resources.store.delete_upload(mesh_id, client)
    else:
        resources.store.delete_mesh(mesh_id, client)
    return Response(status_code=204)
