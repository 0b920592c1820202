"""The output rule: the format a result is answered in (the one asked for, else the upload's own
when it is kept, else glb), the response that carries it and the query parameters that choose
it, which every route answering a mesh file shares."""

from __future__ import annotations

from fastapi import Query, Response

import shapespectra as ss
from shapespectra.formats import KEEPERS

from .schemas import DEFAULT_FORMAT

MESH_FILE_RESPONSE = {
    "description": "the mesh file",
    "content": {
        f.media_type: {"schema": {"type": "string", "format": "binary"}} for f in ss.EXPORT_FORMATS.values()
    },
}
"""The 200 response of every route that answers a mesh file, one content type per export format."""

ASSET_QUERY = Query(
    True,
    description="for a mesh whose upload is kept (mesh.report.asset.kept: an upload of "
    f"{', '.join(KEEPERS)} with more than geometry): the uploaded file in its own layout, materials, textures, "
    "UVs, colours, nodes and other properties kept, with the positions (and normals) of the result; a kept "
    f"{', '.join(n for n, k in KEEPERS.items() if k.compress)} is compressed as compress asks, the others only "
    "uncompressed (another compress is a 422); false: bare geometry. Applies when the format is the upload's "
    "own (the X-Asset header says when it did)",
)
OUTPUT_FORMAT_QUERY = Query(
    None,
    description=f"the file format: {', '.join(ss.EXPORT_FORMATS)} (or "
    f"{', '.join(n for n, k in KEEPERS.items() if n not in ss.EXPORT_FORMATS)}, for a kept upload of it, such "
    "as an OBJ uploaded in a zip with its MTL and textures); default the upload's own when it is kept (see "
    "asset), else glb",
)
COMPRESS_QUERY = Query(
    "none",
    description="the encoding, for GLB: none (float32, every reader), quantize (KHR_mesh_quantization, "
    "half the bytes) or meshopt (EXT_meshopt_compression over quantize, a quarter; needs a meshopt decoder, "
    "as three.js's MeshoptDecoder). A kept GLB keeps its materials, textures and nodes and has its "
    "geometry compressed: positions on a uint16 grid of each mesh's box (the dequantisation in a child "
    "node added under each node of the mesh), normals and tangents int8, UVs in [0, 1] uint16, indices "
    "uint16 where they fit, images byte for byte; a skinned or morphed mesh keeps float32 positions, "
    "which the X-Compression-Notes header says",
)


def mesh_file(
    content: bytes, format: str, filename: str | None = None, headers: dict | None = None
) -> Response:
    """A response carrying a mesh file of ``format`` (its media type from the export registry)."""
    headers = {"X-Format": format, **(headers or {})}
    if filename:
        headers["Content-Disposition"] = f'attachment; filename="{filename}"'
    media = (
        ss.EXPORT_FORMATS[format].media_type if format in ss.EXPORT_FORMATS else KEEPERS[format].media_type
    )
    return Response(content, media_type=media, headers=headers)


def choose_output(format: str | None, own: str | None, asset: bool, compress: str) -> tuple[str, bool]:
    """The format of a result and whether it is the kept upload itself: the format asked for,
    else the upload's own ``own`` (when it is kept), else glb; the kept upload when that is its
    own format and ``asset`` is on (the caller falls back to bare geometry if the kept file is
    gone). A kept file whose format compresses kept files (its keeper's ``compress``: GLB) is
    compressed as asked; for a kept file of another format a ``compress`` other than none is
    refused."""
    wanted = (format or own or DEFAULT_FORMAT).lower()
    kept = bool(asset and own is not None and wanted == own)
    if kept and compress != "none" and KEEPERS[own].compress is None:
        raise ss.ParameterError(
            "compress",
            f"this mesh's upload is kept as {own.upper()} (its materials, textures and layout), which is "
            "written uncompressed: only a kept GLB is compressed; ask for format=glb&asset=false for bare "
            "geometry compressed as asked",
        )
    return wanted, kept


def kept_headers(notes: list[str]) -> dict[str, str]:
    """The headers of an answer that is the kept upload: ``X-Asset: kept`` and, where a
    compression left part of it as it was, ``X-Compression-Notes`` (the notes, ``; `` apart)."""
    return {"X-Asset": "kept", **({"X-Compression-Notes": "; ".join(notes)} if notes else {})}


def bare_format(wanted: str) -> str:
    """The export format of a bare result for a wanted format (its keeper's ``bare``: a zip's OBJ
    is an OBJ)."""
    return (KEEPERS[wanted].bare or wanted) if wanted in KEEPERS else wanted
