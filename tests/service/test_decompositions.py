"""/v1/decompositions in this process (jobs run by rq's SimpleWorker): submit, poll, re-filter,
the gains of a filter, the bands for a client, the spectrum plot, and their errors."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import shapespectra as ss
from tests.conftest import COW, HAS_MESHOPTIMIZER
from tests.gltf_validator import assert_clean, validate_glb
from tests.samples import NEEDLE_FAILING_M2, needle_obj
from tests.service.conftest import ALLPASS, decomposed


def vertices_of(response) -> np.ndarray:
    return np.asarray(response.json()["vertices"])


def test_submit_poll_and_filter_match_the_library(client, run_jobs, cow_id, cow, tmp_path):
    params = {"steps": 8, "bands": 7}
    response = client.post("/v1/decompositions", json={"mesh_id": cow_id, "method": "m3", "params": params})
    assert response.status_code == 202, response.text
    dec_id = response.json()["id"]
    assert response.json()["status"] == "queued"
    assert response.headers["location"] == f"/v1/decompositions/{dec_id}"
    run_jobs()
    body = client.get(f"/v1/decompositions/{dec_id}").json()
    assert body["status"] == "finished" and body["progress"] == 1.0
    local = ss.decompose(cow, method="m3", **params)
    assert [b["index"] for b in body["bands"]] == list(range(7))
    np.testing.assert_allclose([b["energy"] for b in body["bands"]], local.band_energies, rtol=1e-9)
    assert body["spectrum"]["time_axis"] == "log" and len(body["spectrum"]["t"]) == 7
    assert body["presets"] == {name: g.tolist() for name, g in local.table.presets().items()}
    assert body["params"]["base_steps"] == 3  # defaults filled in
    assert body["checks"] == pytest.approx(local.table.checks, rel=1e-6, abs=1e-15)
    assert body["checks"]["allpass_error"] < ss.guards.ALLPASS_TOLERANCE and body["part_stops"] == []
    assert body["layout"] == {
        "vertices": 2903,
        "faces": 5804,
        "bands": 7,
        "recombine": "client",
        "gain_range": list(ss.compact.GAIN_RANGE),
    }

    gains = [0.0, 0.5, 1.0, 1.0, 2.0, 1.0, 3.0]
    size = np.ptp(cow.vertices)
    glb = client.post(f"/v1/decompositions/{dec_id}/filter", json={"gains": gains})
    assert glb.status_code == 200 and glb.headers["content-type"] == "model/gltf-binary"
    assert glb.headers["x-gains"] == "0,0.5,1,1,2,1,3"
    filtered = ss.load_mesh(glb.content, format="glb")
    np.testing.assert_array_equal(filtered.faces, local.faces)
    assert np.abs(filtered.vertices - local.filtered(gains).vertices).max() < 1e-5 * size
    (tmp_path / "f.glb").write_bytes(glb.content)
    assert_clean(validate_glb([tmp_path / "f.glb"]))

    allpass = client.post(f"/v1/decompositions/{dec_id}/filter?format=json", json=ALLPASS)
    assert np.abs(vertices_of(allpass) - cow.vertices).max() < 1e-5 * size  # float32 storage
    transfer = {"kind": "lowpass", "cutoff": body["bands"][3]["t_start"]}
    low = client.post(f"/v1/decompositions/{dec_id}/filter?format=json", json={"transfer": transfer})
    assert low.headers["x-gains"] == "0,0,0,1,1,1,1"
    assert np.abs(vertices_of(low) - local.filtered(transfer=transfer).vertices).max() < 1e-5 * size
    for fmt in ("obj", "ply", "stl"):
        response = client.post(
            f"/v1/decompositions/{dec_id}/filter", params={"format": fmt}, json={"gains": gains}
        )
        assert (
            response.status_code == 200
            and response.headers["content-type"] == ss.EXPORT_FORMATS[fmt].media_type
        )
        assert len(ss.load_mesh(response.content, format=fmt).faces) == 5804

    png = client.get(f"/v1/decompositions/{dec_id}/spectrum.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    again = client.post("/v1/decompositions", json={"mesh_id": cow_id, "method": "m3", "params": params})
    assert again.status_code == 200 and again.json()["status"] == "finished"


def test_the_gains_of_a_filter_are_the_librarys(client, run_jobs, cow_id, cow):
    body = decomposed(client, run_jobs, cow_id, "m1", steps=9, bands=4)
    local = ss.decompose(cow, method="m1", steps=9, bands=4)
    curve = {"kind": "piecewise", "points": [[1e-5, 0.0], [1e-2, 2.0]]}
    response = client.post(f"/v1/decompositions/{body['id']}/gains", json={"transfer": curve})
    assert response.status_code == 200
    np.testing.assert_allclose(response.json()["gains"], local.gains(transfer=curve), rtol=1e-12)
    assert client.post(f"/v1/decompositions/{body['id']}/gains", json=ALLPASS).json() == {
        "gains": [1, 1, 1, 1]
    }


@pytest.mark.parametrize("method", ["m1", "m3"])
def test_bands_recombine_on_a_client_with_no_knowledge_of_the_method(client, run_jobs, cow_id, cow, method):
    """GET .../bands: V = allpass + sum_b (g_b - 1) D_b gives the server's (and the library's) result."""
    body = decomposed(client, run_jobs, cow_id, method, steps=6)
    layout = body["layout"]
    n, B = layout["vertices"], layout["bands"]
    raw = client.get(f"/v1/decompositions/{body['id']}/bands").content
    assert len(raw) == 4 * (n * 3 * (1 + B) + layout["faces"] * 3)
    floats = np.frombuffer(raw, "<f4", n * 3 * (1 + B)).reshape(1 + B, n, 3)
    faces = np.frombuffer(raw, "<u4", offset=floats.nbytes).reshape(-1, 3)
    gains = np.linspace(0, 2.5, B)
    V = floats[0] + np.tensordot(gains - 1, floats[1:], axes=1)
    local = ss.decompose(cow, method=method, steps=6)
    np.testing.assert_array_equal(faces, local.faces)
    assert np.abs(V - local.synthesize(gains)).max() < 1e-5 * np.ptp(cow.vertices)


@pytest.mark.parametrize("method", ["m1", "m3", "lb"])
def test_int16_bands_are_smaller_and_within_a_thousandth_of_an_edge_for_every_gain(
    client, run_jobs, cow_id, cow, method
):
    """GET .../bands?encoding=int16 against the float32 payload, decoded by its documented layout:
    at every corner gain (all 0, all 3) and at random gains the recombined mesh stays within
    1e-3 of the mean edge length, and it is smaller."""
    params = {"k": 60, "bands": 12} if method == "lb" else {"steps": 13, "bands": 12}
    body = decomposed(client, run_jobs, cow_id, method, **params)
    layout = body["layout"]
    n, m, B = layout["vertices"], layout["faces"], layout["bands"]
    plain = client.get(f"/v1/decompositions/{body['id']}/bands").content
    compact = client.get(f"/v1/decompositions/{body['id']}/bands?encoding=int16").content
    floats = np.frombuffer(plain, "<f4", n * 3 * (1 + B)).reshape(1 + B, n, 3)
    allpass, displacements, faces = ss.compact.decode(compact, n, m, B)
    np.testing.assert_array_equal(allpass, floats[0])
    np.testing.assert_array_equal(faces, cow.faces)
    scales = np.frombuffer(compact, "<f4", B, 4 * n * 3)
    assert np.count_nonzero(scales) >= B // 2 and len(compact) < 0.8 * len(plain)
    edge = ss.compact.mean_edge_length(cow.vertices, cow.faces)
    rng = np.random.default_rng(3)
    for gains in [np.zeros(B), np.full(B, 3.0), *rng.uniform(0, 3, (10, B))]:
        want = floats[0] + np.tensordot((gains - 1).astype(np.float32), floats[1:], axes=1)
        got = allpass + sum(np.float32(g - 1) * D for g, D in zip(gains, displacements, strict=True))
        assert np.abs(got - want).max() < 1e-3 * edge
    assert client.get(f"/v1/decompositions/{body['id']}/bands?encoding=int8").status_code == 422


def test_float16_bands_halve_the_cache_and_stay_close(client, run_jobs, cow_id, cow):
    params = {"steps": 9, "bands": 8}
    bodies = {}
    for dtype in ("float32", "float16"):
        response = client.post(
            "/v1/decompositions",
            json={"mesh_id": cow_id, "method": "m1", "params": params, "band_dtype": dtype},
        )
        run_jobs()
        bodies[dtype] = client.get(f"/v1/decompositions/{response.json()['id']}").json()
        assert bodies[dtype]["status"] == "finished" and bodies[dtype]["band_dtype"] == dtype
    assert bodies["float16"]["id"] != bodies["float32"]["id"]
    assert (
        bodies["float32"]["bytes"] - bodies["float16"]["bytes"] == 8 * 2903 * 3 * 2
    )  # 2 bytes saved per value
    gains = [0, 2, 1, 3, 1, 0.5, 1, 2]
    out = {
        d: vertices_of(client.post(f"/v1/decompositions/{b['id']}/filter?format=json", json={"gains": gains}))
        for d, b in bodies.items()
    }
    error = np.abs(out["float16"] - out["float32"]).max() / np.ptp(cow.vertices)
    assert 0 < error < 2e-3
    allpass = client.post(f"/v1/decompositions/{bodies['float16']['id']}/filter?format=json", json=ALLPASS)
    assert np.abs(vertices_of(allpass) - cow.vertices).max() < 1e-5 * np.ptp(cow.vertices)  # f0 stays float32


def test_evicted_bands_report_expired_and_are_recomputed(client, run_jobs, cow_id, store):
    body = decomposed(client, run_jobs, cow_id, "m1", steps=5)
    dec_id = body["id"]
    store.redis.delete(store.keys.band(dec_id, 2))  # as an LRU eviction would
    assert client.get(f"/v1/decompositions/{dec_id}").json()["status"] == "expired"
    response = client.post(f"/v1/decompositions/{dec_id}/filter", json=ALLPASS)
    assert response.status_code == 409 and "expired" in response.json()["detail"]
    again = client.post(
        "/v1/decompositions", json={"mesh_id": cow_id, "method": "m1", "params": {"steps": 5}}
    )
    assert again.status_code == 202 and again.json()["id"] == dec_id
    run_jobs()
    assert client.post(f"/v1/decompositions/{dec_id}/filter", json=ALLPASS).status_code == 200


def test_a_failed_job_keeps_a_readable_message_and_is_not_rerun(client, run_jobs, jobs):
    mesh_id = client.post("/v1/meshes", files={"file": ("needle.obj", needle_obj())}).json()["id"]
    request = {"mesh_id": mesh_id, **NEEDLE_FAILING_M2}
    dec_id = client.post("/v1/decompositions", json=request).json()["id"]
    run_jobs()
    body = client.get(f"/v1/decompositions/{dec_id}").json()
    assert body["status"] == "failed" and "the flow stopped after" in body["error"]
    again = client.post("/v1/decompositions", json=request)  # it would fail the same way
    assert again.status_code == 200 and again.json()["status"] == "failed" and jobs.queue.count == 0


def test_a_decomposition_says_which_tiny_parts_it_held_and_what_it_checked(client, run_jobs, cow):
    """A cow with three specks of 0.03 % of its area: under m2 each is held where it collapsed;
    the service shows which, and the all-pass and largest band its check measured."""
    from shapespectra.testing import with_specks

    specked = with_specks(cow.vertices, cow.faces)
    upload = client.post("/v1/meshes", files={"file": ("specked.obj", ss.export_mesh(*specked, "obj"))})
    dec_id = client.post("/v1/decompositions", json={"mesh_id": upload.json()["id"], "method": "m2"}).json()[
        "id"
    ]
    run_jobs()
    body = client.get(f"/v1/decompositions/{dec_id}").json()
    assert body["status"] == "finished", body["error"]
    assert len(body["part_stops"]) == 3 and {s["vertices"] for s in body["part_stops"]} == {162, 642}
    assert all(s["area_share"] == pytest.approx(3e-4, rel=0.01) for s in body["part_stops"])
    assert body["checks"]["allpass_error"] < ss.guards.ALLPASS_TOLERANCE
    assert body["checks"]["largest_band"] < 1.0


def test_filter_before_finished_is_409(client, cow_id):
    body = client.post(
        "/v1/decompositions", json={"mesh_id": cow_id, "method": "naive", "params": {"steps": 6}}
    ).json()
    for response in (
        client.post(f"/v1/decompositions/{body['id']}/filter", json=ALLPASS),
        client.post(f"/v1/decompositions/{body['id']}/gains", json=ALLPASS),
        client.get(f"/v1/decompositions/{body['id']}/bands"),
        client.get(f"/v1/decompositions/{body['id']}/spectrum.png"),
    ):
        assert response.status_code == 409
        assert response.json()["detail"] == f"decomposition {body['id']} is queued, not finished."


def test_submission_errors(client, cow_id):
    cases = [
        ({"mesh_id": "nope", "method": "m1"}, 404, "no mesh with id 'nope'"),
        (
            {"mesh_id": cow_id, "method": "m4"},
            422,
            f"method: must be one of {', '.join(ss.METHODS)}, got 'm4'",
        ),
        (
            {"mesh_id": cow_id, "method": "m1", "params": {"dt": -1}},
            422,
            "dt: Input should be greater than 0",
        ),
        ({"mesh_id": cow_id, "method": "m1", "params": {"k": 3}}, 422, "k: is not a parameter of m1"),
        (
            {"mesh_id": cow_id, "method": "m1", "params": {"bands": 99, "steps": 10}},
            422,
            "bands: must be at most",
        ),
        (  # this service's limit comes first: a request hears of one bound, the one it can reach
            {"mesh_id": cow_id, "method": "lb", "params": {"k": 2902}},
            422,
            "k: must be at most 2000 on this service, got 2902",
        ),
        (  # past the library's own range (5000) too
            {"mesh_id": cow_id, "method": "m1", "params": {"steps": 6000}},
            422,
            "steps: must be at most 2000 on this service, got 6000",
        ),
        ({"mesh_id": cow_id, "method": "m1", "extra": 1}, 422, "extra: Extra inputs are not permitted"),
        (
            {"mesh_id": cow_id, "method": "m2", "params": {"schedule": "uniform", "dt": 3}},
            422,
            "dt: the first step",
        ),
        (  # a derived limit: 32 uniform steps of 5 end at 160, past the latest time a flow may reach
            {"mesh_id": cow_id, "method": "m1", "params": {"schedule": "uniform", "dt": 5}},
            422,
            "steps * dt = 160, past the latest time 100",
        ),
        (
            {"mesh_id": cow_id, "method": "lb", "params": {"k": 20, "bands": 20}},
            422,
            "at most the 19 non-constant modes",
        ),
        ({"mesh_id": cow_id, "method": "naive", "params": {"steps": 2000}}, 200, None),
    ]
    for body, status, message in cases:
        response = client.post("/v1/decompositions", json=body)
        if message is None:  # accepted
            assert response.status_code == 202, response.text
            continue
        assert response.status_code == status, (body, response.text)
        assert message in response.json()["detail"], response.json()
    assert client.get("/v1/decompositions/0123").status_code == 404


def test_filter_errors(client, run_jobs, cow_id):
    dec_id = decomposed(client, run_jobs, cow_id, "m1", steps=4)["id"]
    for body, message in [
        ({"gains": [1, 2]}, "gains: needs exactly 3 values"),
        ({"gains": [1, 2, 1e9]}, "within"),
        ({"gains": [1], "transfer": {"kind": "lowpass", "cutoff": 1}}, "not both"),
        ({"transfer": {"kind": "lowpass"}}, "needs cutoff"),
    ]:
        response = client.post(f"/v1/decompositions/{dec_id}/filter", json=body)
        assert response.status_code == 422, response.text
        assert message in response.json()["detail"]
    for raw in (
        b'{"gains": [NaN, 1, 1]}',
        b'{"gains": [Infinity, 1, 1]}',
        b'{"gains": [1e308, 1, 1]}',
        b'{"gains": "loud"}',
        b'{"gains": [1, 1, 1], "volume": 11}',
        b"not json",
    ):
        response = client.post(
            f"/v1/decompositions/{dec_id}/filter", content=raw, headers={"content-type": "application/json"}
        )
        assert response.status_code == 422, (raw, response.text)
    response = client.post(f"/v1/decompositions/{dec_id}/filter?format=fbx", json=ALLPASS)
    assert response.status_code == 422 and "format: must be one of glb" in response.json()["detail"]
    for query, message in [
        ("compress=zip", "compress: glb is written as none or quantize or meshopt, not 'zip'"),
        ("format=obj&compress=meshopt", "compress: obj is written as none, not 'meshopt'"),
    ]:
        response = client.post(f"/v1/decompositions/{dec_id}/filter?{query}", json=ALLPASS)
        assert response.status_code == 422 and message in response.json()["detail"], response.text
    for compress in ("quantize", "meshopt") if HAS_MESHOPTIMIZER else ("quantize",):  # the real ones answer
        response = client.post(f"/v1/decompositions/{dec_id}/filter?compress={compress}", json=ALLPASS)
        assert response.status_code == 200 and response.content[:4] == b"glTF"


def test_meshopt_without_meshoptimizer_is_a_422_naming_the_extra(client, run_jobs, cow_id, monkeypatch):
    """meshoptimizer is an optional extra (it ships no wheels): without it compress=meshopt is a
    422 that says what to install, and the other encodings answer as before."""
    dec_id = decomposed(client, run_jobs, cow_id, "m1", steps=4)["id"]
    monkeypatch.setitem(sys.modules, "meshoptimizer", None)  # `import meshoptimizer` raises ImportError
    response = client.post(f"/v1/decompositions/{dec_id}/filter?compress=meshopt", json=ALLPASS)
    assert response.status_code == 422, response.text
    assert "pip install 'shapespectra[meshopt]'" in response.json()["detail"]
    assert response.json()["detail"].startswith("compress: meshopt needs the meshoptimizer package")
    response = client.post(f"/v1/decompositions/{dec_id}/filter?compress=quantize", json=ALLPASS)
    assert response.status_code == 200 and response.content[:4] == b"glTF"


def test_delete_cancels_a_queued_decomposition(client, run_jobs, cow_id, jobs):
    dec_id = client.post(
        "/v1/decompositions", json={"mesh_id": cow_id, "method": "m1", "params": {"steps": 5}}
    ).json()["id"]
    canceled = client.delete(f"/v1/decompositions/{dec_id}")
    assert canceled.status_code == 200 and canceled.json()["status"] == "canceled"
    run_jobs()
    assert client.get(f"/v1/decompositions/{dec_id}").json()["status"] == "canceled"
    again = client.post(
        "/v1/decompositions", json={"mesh_id": cow_id, "method": "m1", "params": {"steps": 5}}
    )
    assert again.status_code == 202 and again.json()["status"] == "queued"
    run_jobs()
    assert client.delete(f"/v1/decompositions/{dec_id}").json()["status"] == "finished"
    assert client.delete("/v1/decompositions/nope").status_code == 404


def test_the_refilter_cache_is_bounded_in_bytes(settings, run_jobs, cow):
    from tests.service.conftest import client_for

    with client_for(
        settings, refilter_cache_bytes=200_000
    ) as client:  # less than one cow's all-pass shape and faces
        mesh_id = client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]
        ids = [decomposed(client, run_jobs, mesh_id, "m1", steps=steps)["id"] for steps in (4, 5, 6)]
        for dec_id in ids:
            assert client.post(
                f"/v1/decompositions/{dec_id}/filter", json={"gains": [0, 2, 1]}
            ).status_code in (200, 422)
        cache = client.app.state.resources.refilter
        assert len(cache._items) == 1 and cache.nbytes > 200_000  # the most recent stays, alone


def test_filters_are_untangled_and_say_so(client, run_jobs, cow_id, cow):
    """naive TV's Smooth on the cow turns faces over: /filter mends them and says how
    much in X-Untangled, `untangle: false` returns the raw recombination, all-pass is untouched,
    and /untangle names exactly the vertices /filter moved."""
    body = decomposed(client, run_jobs, cow_id, "naive", steps=16)
    dec_id, presets = body["id"], body["presets"]
    local = ss.decompose(cow, method="naive", steps=16)
    gains = presets["smooth"]
    size = np.ptp(cow.vertices)
    untangled = client.post(f"/v1/decompositions/{dec_id}/filter?format=json", json={"gains": gains})
    want = local.filtered(gains)
    assert want.faces_found > 0
    assert untangled.headers["x-untangled"] == (
        f"faces={want.faces_found}; left={want.faces_left}; vertices={want.vertices_moved}"
    )
    assert np.abs(vertices_of(untangled) - want.vertices).max() < 1e-5 * size
    raw = client.post(
        f"/v1/decompositions/{dec_id}/filter?format=json", json={"gains": gains, "untangle": False}
    )
    assert raw.headers["x-untangled"] == "faces=0; left=0; vertices=0"
    assert np.abs(vertices_of(raw) - local.synthesize(gains)).max() < 1e-5 * size
    allpass = client.post(f"/v1/decompositions/{dec_id}/filter?format=json", json=ALLPASS)
    assert allpass.headers["x-untangled"] == "faces=0; left=0; vertices=0"

    moves = client.post(f"/v1/decompositions/{dec_id}/untangle", json={"gains": gains}).json()
    assert moves["faces_found"] == want.faces_found and moves["faces_left"] == want.faces_left
    patched = vertices_of(raw).copy()
    patched[moves["vertices"]] = moves["positions"]
    assert np.abs(patched - vertices_of(untangled)).max() < 1e-5 * size
    moved = np.flatnonzero(np.any(np.abs(vertices_of(untangled) - vertices_of(raw)) > 0, axis=1))
    assert set(moved) <= set(moves["vertices"])
    none = client.post(f"/v1/decompositions/{dec_id}/untangle", json={"gains": gains, "untangle": False})
    assert none.json()["vertices"] == [] and none.json()["faces_found"] == 0


def test_an_empty_filter_is_refused_and_a_negative_gain_is_said(client, run_jobs, cow_id):
    """A filter of neither gains nor a transfer function answered the unfiltered mesh as if it
    were one; it is a 422 saying what to send. A negative gain is taken (it turns its band's
    detail inside out) and said so in X-Filter-Notes."""
    body = decomposed(client, run_jobs, cow_id, "m1", steps=6)
    B = len(body["bands"])
    for route in ("filter", "untangle", "gains"):
        empty = client.post(f"/v1/decompositions/{body['id']}/{route}", json={})
        assert empty.status_code == 422 and empty.json()["detail"].startswith(
            "gains: give the gains, one per band"
        )
    gains = [1.0] * B
    gains[1] = -0.5
    answer = client.post(f"/v1/decompositions/{body['id']}/filter", json={"gains": gains})
    assert answer.status_code == 200
    assert answer.headers["x-filter-notes"] == "band 1 has the gain -0.5: its detail is turned inside out"
    assert (
        "x-filter-notes" not in client.post(f"/v1/decompositions/{body['id']}/filter", json=ALLPASS).headers
    )
