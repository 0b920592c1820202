"""/v1/decompositions: submit, poll, re-filter, the gains of a filter, the bands, the spectrum plot."""

from __future__ import annotations

from typing import Literal

import numpy as np
from fastapi import APIRouter, Query, Response
from fastapi.responses import JSONResponse

import shapespectra as ss
from shapespectra.plot import figure_png, spectrum_figure
from store import Store

from .. import access
from ..admission import HeavyDep
from ..auth import ClientDep
from ..deps import Resources, ResourcesDep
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
from ..schemas import DecompositionCreate, DecompositionPublic, FilterRequest, Gains, UntangleResult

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
        "parts": request.get("parts", "together"),
        "error": state["error"],
        "links": {"self": f"/v1/decompositions/{dec_id}", "mesh": f"/v1/meshes/{request['mesh_id']}"},
    }
    if meta is not None:
        table = Store.table(meta)
        body.update(
            bands=[
                {"index": b, "t_start": t0, "t_end": t1, "energy": e}
                for b, ((t0, t1), e) in enumerate(
                    zip(table.band_times.tolist(), table.energies.tolist(), strict=True)
                )
            ],
            spectrum={
                "t": table.spectrum_times.tolist(),
                "S": table.spectrum.tolist(),
                "time_axis": "log" if table.log_time_axis else "linear",
            },
            presets={name: gains.tolist() for name, gains in table.presets().items()},
            bytes=meta["bytes"],
            stop_reason=table.stop_reason,
            steps_run=table.steps_run,
            solver=table.solver or None,
            checks=table.checks,
            part_stops=table.part_stops,
            layout={
                "vertices": meta["vertices"],
                "faces": meta["faces"],
                "bands": table.n_bands,
                "recombine": "service" if table.own_synthesis else "client",
                "gain_range": list(ss.compact.GAIN_RANGE),
            },
        )
        body["links"].update(
            filter=f"/v1/decompositions/{dec_id}/filter",
            gains=f"/v1/decompositions/{dec_id}/gains",
            spectrum=f"/v1/decompositions/{dec_id}/spectrum.png",
            bands=f"/v1/decompositions/{dec_id}/bands",
        )
    return DecompositionPublic(**body)


def finished(resources: Resources, dec_id: str):
    """The finished decomposition ``dec_id`` ready to re-filter (raises while it is not finished);
    the caller has checked its access."""
    meta = resources.jobs.finished_meta(dec_id)
    cached, hit = resources.refilter.get(dec_id, meta)
    resources.metrics.cache.labels("refilter", "hit" if hit else "miss").inc()
    return cached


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
    access.check(resources, "mesh", body.mesh_id, client)
    state, done = resources.jobs.submit(
        body.mesh_id, body.method, body.params, client, body.band_dtype, body.parts
    )
    access.claim(resources, "decomposition", state["request"]["id"], client)
    resources.metrics.cache.labels("decomposition", "hit" if done else "miss").inc()
    dec = public(state)
    return JSONResponse(
        dec.model_dump(mode="json"),
        status_code=202 if dec.status in ("queued", "running") else 200,
        headers={"Location": f"/v1/decompositions/{dec.id}"},
    )


@router.get("/{dec_id}", response_model=DecompositionPublic)
def get_decomposition(dec_id: access.OwnedDecomposition, resources: ResourcesDep):
    return public(resources.jobs.state(dec_id))


@router.delete("/{dec_id}", response_model=DecompositionPublic, responses={404: {"description": "unknown"}})
def cancel_decomposition(dec_id: access.OwnedDecomposition, resources: ResourcesDep, client: ClientDep):
    """Cancel a queued or running decomposition (its state after: canceled; finished stays finished).
    POST it again to run it. With API keys, a decomposition other keys asked for too goes on for
    them; for this key it is withdrawn."""
    if access.release(resources, "decomposition", dec_id, client):
        state = resources.jobs.state(dec_id)
        if state["status"] in ("queued", "running"):  # answered as a cancel is, whoever else waits for it
            return public({**state, "status": "canceled", "error": "canceled; POST it again to run it"})
        return public(state)
    return public(resources.jobs.cancel(dec_id))


@router.post(
    "/{dec_id}/filter",
    response_class=Response,
    responses={
        200: {**MESH_FILE_RESPONSE, "description": "the filtered mesh (binary glTF by default)"},
        409: {"description": "not finished (the message says its status)"},
        422: {"description": "wrong number of gains, or a bad transfer function"},
    },
)
def filter_decomposition(
    dec_id: access.OwnedDecomposition,
    body: FilterRequest,
    resources: ResourcesDep,
    client: ClientDep,
    _: HeavyDep,
    format: str | None = OUTPUT_FORMAT_QUERY,
    compress: str = COMPRESS_QUERY,
    asset: bool = ASSET_QUERY,
):
    cached = finished(resources, dec_id)
    own = cached.asset_format(client)
    wanted, as_kept = choose_output(format, own, asset, compress)
    chosen = ss.EXPORT_FORMATS.lookup(bare_format(wanted))
    chosen.check_compress(compress)
    gains, notes = requested_gains(cached.table, body)
    headers = {"X-Gains": ",".join(f"{g:.6g}" for g in gains), **notes}
    if as_kept:
        kept = cached.encode_asset(gains, client, body.untangle, compress)
        if kept is not None:  # in its own format (read again: another upload may have replaced it)
            content, own, filtered, notes = kept
            headers |= {**untangled_header(filtered), **kept_headers(notes)}
            return mesh_file(content, own, headers=headers)
    content, filtered = cached.encode(gains, chosen.name, compress, body.untangle)
    return mesh_file(content, chosen.name, headers={**headers, **untangled_header(filtered)})


def requested_gains(table: ss.BandTable, body: FilterRequest) -> tuple[np.ndarray, dict[str, str]]:
    """The gains ``(B,)`` of a filter request for ``table``'s bands, and the header of what a
    user may not have meant (``X-Filter-Notes``: a negative gain inverts its band); raises
    :class:`~shapespectra.ParameterError` for a request with neither gains nor a transfer
    function (it used to answer the unfiltered mesh, as if it were one)."""
    if body.gains is None and body.transfer is None:
        raise ss.ParameterError(
            "gains",
            f"give the gains, one per band ({table.n_bands}; 1 keeps a band, all 1 is the input), or a transfer "
            "function ('transfer')",
        )
    gains = table.gains(body.gains, body.transfer)
    inverted = np.flatnonzero(gains < 0)
    notes = [f"band {b} has the gain {gains[b]:.6g}: its detail is turned inside out" for b in inverted]
    return gains, ({"X-Filter-Notes": "; ".join(notes)} if notes else {})


def untangled_header(filtered: ss.Untangled) -> dict[str, str]:
    """``X-Untangled``: what untangling did to a filtered mesh (``faces=398; left=0; vertices=3991``:
    tangled faces found, still tangled afterwards, vertices moved)."""
    return {
        "X-Untangled": f"faces={filtered.faces_found}; left={filtered.faces_left}; vertices={filtered.vertices_moved}"
    }


@router.post(
    "/{dec_id}/untangle",
    response_model=UntangleResult,
    responses={409: {"description": "not finished"}, 422: {"description": "a bad filter"}},
)
def untangle_filter(
    dec_id: access.OwnedDecomposition, body: FilterRequest, resources: ResourcesDep, _: HeavyDep
) -> UntangleResult:
    """What untangling moves in the filtered mesh: the vertices it moved and where to (input
    units), for a client that recombines the bands itself (the page) to show what
    ``/filter`` returns."""
    cached = finished(resources, dec_id)
    gains, _ = requested_gains(cached.table, body)
    raw = cached.synthesizer.vertices(gains, np.float32)
    filtered = ss.untangle.untangled(raw, gains, cached.synthesizer.untangler, body.untangle)
    moved = np.flatnonzero(np.any(filtered.vertices != raw, axis=1))
    return UntangleResult(
        faces_found=filtered.faces_found,
        faces_left=filtered.faces_left,
        vertices=moved.tolist(),
        positions=np.round(filtered.vertices[moved].astype(np.float64), 6).tolist(),
    )


@router.post(
    "/{dec_id}/gains",
    response_model=Gains,
    responses={409: {"description": "not finished"}, 422: {"description": "a bad transfer function"}},
)
def filter_gains(dec_id: access.OwnedDecomposition, body: FilterRequest, resources: ResourcesDep) -> Gains:
    """The per-band gains a filter implies: a transfer function's gain for a band is the mean of H
    over the band's steps (the rule the re-filter applies)."""
    table = Store.table(resources.jobs.finished_meta(dec_id))
    return Gains(gains=requested_gains(table, body)[0].tolist())


BandEncoding = Literal["float32", "int16"]
ENCODING_QUERY = Query(
    "float32",
    description="float32: raw; int16: each band as int16 with a scale of its own where that keeps the "
    "recombined mesh within 1e-3 of the mean edge length for every gain in [0, 3] (float32 where it "
    "would not); see BandsLayout",
)


@router.get(
    "/{dec_id}/bands",
    response_class=Response,
    responses={
        200: {
            "description": "the all-pass vertices and every band's displacement (see BandsLayout)",
            "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}},
        },
        409: {"description": "not finished"},
    },
)
def get_bands(
    dec_id: access.OwnedDecomposition,
    resources: ResourcesDep,
    _: HeavyDep,
    encoding: BandEncoding = ENCODING_QUERY,
):
    cached = finished(resources, dec_id)
    synth = cached.synthesizer
    displacements = [synth.displacement(b) for b in range(cached.table.n_bands)]
    if encoding == "int16":
        tolerance = ss.compact.TOLERANCE_EDGES * ss.compact.mean_edge_length(synth.allpass, cached.faces)
        payload = ss.compact.encode(synth.allpass, displacements, cached.faces, tolerance)
    else:
        parts = [synth.allpass.astype("<f4"), *(d.astype("<f4", copy=False) for d in displacements)]
        parts.append(cached.faces.astype("<u4"))
        payload = b"".join(memoryview(np.ascontiguousarray(p)).cast("B") for p in parts)
    return Response(
        payload, media_type="application/octet-stream", headers={"Cache-Control": "private, max-age=3600"}
    )


@router.get(
    "/{dec_id}/spectrum.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}}}},
)
def spectrum_plot(dec_id: access.OwnedDecomposition, resources: ResourcesDep, _: HeavyDep):
    table = Store.table(resources.jobs.finished_meta(dec_id))
    return Response(figure_png(spectrum_figure(table)), media_type="image/png")
