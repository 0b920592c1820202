"""The service end to end: upload -> decompose on a real worker -> poll -> re-filter -> parse."""

from __future__ import annotations

import concurrent.futures
import io

import httpx
import numpy as np
import pytest
import redis
import trimesh
from rq import Worker

import shapespectra as ss
from service.config import Settings
from service.main import create_app
from tests.conftest import COW
from tests.service.conftest import LiveServer, wait_finished
from worker.store import Store

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cow_id(api_module):
    response = api_module.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())})
    assert response.status_code in (200, 201), response.text
    return response.json()["id"]


@pytest.fixture(scope="module")
def api_module(base_url):
    with httpx.Client(base_url=base_url, timeout=60) as client:
        yield client


def test_upload_answers_201_then_200_with_the_same_id(api, cow):
    first = api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())})
    assert first.status_code in (200, 201)
    body = first.json()
    assert body["id"] == cow.hash
    assert body["vertices"] == 2903 and body["faces"] == 5804 and body["components"] == 1
    assert body["area"] == pytest.approx(cow.area)
    assert first.headers["location"] == f"/v1/meshes/{cow.hash}"
    again = api.post("/v1/meshes?format=obj", content=COW.read_bytes())
    assert again.status_code == 200 and again.json()["id"] == cow.hash
    ply = trimesh.Trimesh(cow.vertices, cow.faces, process=False).export(file_type="ply")
    assert api.post("/v1/meshes", files={"file": ("cow.ply", ply)}).json()["id"] == cow.hash
    assert api.get(f"/v1/meshes/{cow.hash}").json() == body


def test_mesh_download_in_every_format(api, cow_id, cow):
    for fmt in ("glb", "obj", "ply", "stl"):
        response = api.get(f"/v1/meshes/{cow_id}/file", params={"format": fmt})
        assert response.status_code == 200, response.text
        mesh = trimesh.load(io.BytesIO(response.content), file_type=fmt, force="mesh", process=False)
        assert len(mesh.faces) == len(cow.faces)


def test_decompose_poll_and_filter_matches_the_library(api, cow_id, cow):
    params = {"steps": 8, "bands": 7}
    response = api.post("/v1/decompositions", json={"mesh_id": cow_id, "method": "m3", "params": params})
    assert response.status_code in (200, 202), response.text
    dec_id = response.json()["id"]
    assert response.headers["location"] == f"/v1/decompositions/{dec_id}"
    body, seen = wait_finished(api, dec_id)
    assert body["status"] == "finished", body
    assert body["progress"] == 1.0 and all(0 <= p <= 1 for p in seen)
    assert [b["index"] for b in body["bands"]] == list(range(7))
    assert len(body["spectrum"]["t"]) == len(body["spectrum"]["S"]) == 7
    assert body["params"]["base_steps"] == 3  # defaults filled in

    local = ss.decompose(cow, method="m3", **params)
    gains = [0.0, 0.5, 1.0, 1.0, 2.0, 1.0, 3.0]
    response = api.post(f"/v1/decompositions/{dec_id}/filter", json={"gains": gains})
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "model/gltf-binary"
    glb = trimesh.load(io.BytesIO(response.content), file_type="glb", force="mesh", process=False)
    expected = local.synthesize(gains)
    size = np.ptp(cow.vertices)
    assert np.asarray(glb.vertices).shape == expected.shape
    assert np.abs(np.asarray(glb.vertices) - expected).max() < 1e-5 * size
    np.testing.assert_array_equal(np.asarray(glb.faces), local.faces)
    assert "vertex_normals" in glb._cache or glb.vertex_normals.shape == expected.shape

    # all-pass returns the upload (float32 storage)
    allpass = api.post(f"/v1/decompositions/{dec_id}/filter?format=json", json={}).json()
    assert np.abs(np.asarray(allpass["vertices"]) - cow.vertices).max() < 1e-5 * size

    transfer = {"kind": "lowpass", "cutoff": body["bands"][3]["t_start"]}
    low = api.post(f"/v1/decompositions/{dec_id}/filter?format=json", json={"transfer": transfer}).json()
    assert low["gains"] == [0, 0, 0, 1, 1, 1, 1]
    assert np.abs(np.asarray(low["vertices"]) - local.synthesize(transfer=transfer)).max() < 1e-5 * size

    for fmt in ("obj", "ply", "stl"):
        response = api.post(
            f"/v1/decompositions/{dec_id}/filter", params={"format": fmt}, json={"gains": gains}
        )
        assert response.status_code == 200
        assert len(
            trimesh.load(io.BytesIO(response.content), file_type=fmt, force="mesh", process=False).faces
        ) == len(cow.faces)

    png = api.get(f"/v1/decompositions/{dec_id}/spectrum.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"

    again = api.post("/v1/decompositions", json={"mesh_id": cow_id, "method": "m3", "params": params})
    assert again.status_code == 200 and again.json()["status"] == "finished"


def test_twenty_concurrent_identical_requests_make_one_job(base_url, api, cow_id, settings):
    connection = redis.Redis.from_url(settings.redis_url)

    def done_jobs() -> int:
        return sum(
            w.successful_job_count
            for w in Worker.all(connection=connection)
            if settings.queue_name in w.queue_names()
        )

    before = done_jobs()
    request = {"mesh_id": cow_id, "method": "m1", "params": {"steps": 40, "dt": 2e-5}}
    with concurrent.futures.ThreadPoolExecutor(20) as pool:

        def post(_):
            with httpx.Client(base_url=base_url, timeout=60) as client:
                return client.post("/v1/decompositions", json=request)

        responses = list(pool.map(post, range(20)))
    assert {r.status_code for r in responses} <= {200, 202}
    ids = {r.json()["id"] for r in responses}
    assert len(ids) == 1
    body, _ = wait_finished(api, ids.pop())
    assert body["status"] == "finished"
    import time

    time.sleep(0.5)  # the worker updates its counters right after the job
    assert done_jobs() - before == 1


def test_evicted_bands_report_expired_and_are_recomputed(api, cow_id, settings):
    request = {"mesh_id": cow_id, "method": "m1", "params": {"steps": 5}}
    dec_id = api.post("/v1/decompositions", json=request).json()["id"]
    assert wait_finished(api, dec_id)[0]["status"] == "finished"
    store = Store(redis.Redis.from_url(settings.redis_url), settings)
    store.redis.delete(store.dec_key(dec_id, "band:2"))  # as an LRU eviction would
    assert api.get(f"/v1/decompositions/{dec_id}").json()["status"] == "expired"
    response = api.post(f"/v1/decompositions/{dec_id}/filter", json={})
    assert response.status_code == 409 and "expired" in response.json()["detail"]
    again = api.post("/v1/decompositions", json=request)
    assert again.status_code == 202 and again.json()["id"] == dec_id
    assert wait_finished(api, dec_id)[0]["status"] == "finished"
    assert api.post(f"/v1/decompositions/{dec_id}/filter", json={}).status_code == 200


def test_failed_job_keeps_a_readable_message_and_is_not_rerun(api, settings):
    # A mesh whose flow cannot run: m2 with a dt so large the first step collapses it.
    response = api.post(
        "/v1/meshes",
        files={
            "file": ("tetra.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n")
        },
    )
    mesh_id = response.json()["id"]
    body = api.post(
        "/v1/decompositions",
        json={"mesh_id": mesh_id, "method": "m2", "params": {"schedule": "uniform", "dt": 5, "steps": 3}},
    ).json()
    body, _ = wait_finished(api, body["id"])
    assert body["status"] == "failed"
    assert "the flow stopped after" in body["error"]
    # the same input would fail the same way: asking again answers at once, without a new job
    again = api.post(
        "/v1/decompositions",
        json={"mesh_id": mesh_id, "method": "m2", "params": {"schedule": "uniform", "dt": 5, "steps": 3}},
    )
    assert again.status_code == 200 and again.json()["status"] == "failed"
    from rq.job import Job
    from rq.serializers import JSONSerializer

    job = Job.fetch(
        f"{settings.queue_name}-{body['id']}",
        connection=redis.Redis.from_url(settings.redis_url),
        serializer=JSONSerializer,
    )
    assert job.retries_left in (0, None) and job.get_status() == "failed"


def test_lb_with_too_many_eigenvectors_is_refused_at_once(api, cow_id):
    response = api.post("/v1/decompositions", json={"mesh_id": cow_id, "method": "lb", "params": {"k": 3000}})
    assert (
        response.status_code == 422
        and "k: must be below the mesh's vertex count" in response.json()["detail"]
    )


@pytest.mark.parametrize(
    "kwargs, status, message",
    [
        ({"files": {"file": ("cloud.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n")}}, 422, "no faces"),
        ({"files": {"file": ("x.fbx", b"Kaydara FBX Binary")}}, 415, "unsupported mesh format 'fbx'"),
        ({"content": b"\x00\x01\x02 random"}, 415, "cannot tell the mesh format"),
        ({"content": b""}, 422, "empty"),
        ({"files": {"other": ("cow.obj", b"v 0 0 0")}}, 422, "no field named 'file'"),
        (
            {
                "content": b"ply\nformat ascii 1.0\nelement vertex 1000000000000\nend_header\n",
                "params": {"format": "ply"},
            },
            422,
            "declares",
        ),
    ],
)
def test_upload_errors(api, kwargs, status, message):
    response = api.post("/v1/meshes", **kwargs)
    assert response.status_code == status, response.text
    assert message in response.json()["detail"]


def test_upload_past_the_byte_limit_is_413(settings, workers):
    small = Settings(**{**settings.model_dump(), "max_upload_bytes": 10_000})
    with LiveServer(create_app(small)) as url, httpx.Client(base_url=url) as client:
        response = client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())})
        assert response.status_code == 413 and "10,000 bytes" in response.json()["detail"]

        def chunks():  # no Content-Length: the limit is checked while the body streams in
            for _ in range(100):
                yield b"v 0 0 0\n" * 1000

        response = client.post("/v1/meshes?format=obj", content=chunks())
        assert response.status_code == 413


def test_decomposition_errors(api, cow_id):
    cases = [
        ({"mesh_id": "nope", "method": "m1"}, 404, "no mesh with id 'nope'"),
        ({"mesh_id": cow_id, "method": "m4"}, 422, "method"),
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
    ]
    for body, status, message in cases:
        response = api.post("/v1/decompositions", json=body)
        assert response.status_code == status, (body, response.text)
        assert message in response.json()["detail"], response.json()
    assert api.get("/v1/decompositions/0123").status_code == 404
    assert api.get("/v1/meshes/0123").status_code == 404


def test_filter_errors(api, cow_id):
    dec_id = api.post(
        "/v1/decompositions", json={"mesh_id": cow_id, "method": "m1", "params": {"steps": 4}}
    ).json()["id"]
    assert wait_finished(api, dec_id)[0]["status"] == "finished"
    for body, message in [
        ({"gains": [1, 2]}, "gains: needs exactly 3 values"),
        ({"gains": [1, 2, 1e9]}, "within"),
        ({"gains": [1], "transfer": {"kind": "lowpass", "cutoff": 1}}, "not both"),
        ({"transfer": {"kind": "lowpass"}}, "needs cutoff"),
    ]:
        response = api.post(f"/v1/decompositions/{dec_id}/filter", json=body)
        assert response.status_code == 422, response.text
        assert message in response.json()["detail"]
    response = api.post(
        f"/v1/decompositions/{dec_id}/filter",
        content=b'{"gains": [NaN, 1, 1]}',
        headers={"content-type": "application/json"},
    )
    assert response.status_code == 422


def test_filter_before_finished_is_409(api, cow_id):
    body = api.post(
        "/v1/decompositions", json={"mesh_id": cow_id, "method": "naive", "params": {"steps": 600}}
    ).json()
    response = api.post(f"/v1/decompositions/{body['id']}/filter", json={})
    assert response.status_code == 409
    assert "queued" in response.json()["detail"] or "running" in response.json()["detail"]
    wait_finished(api, body["id"])


def test_delete_mesh(api):
    text = b"v 0 0 0\nv 2 0 0\nv 0 2 0\nv 0 0 2\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n"
    mesh_id = api.post("/v1/meshes", files={"file": ("t.obj", text)}).json()["id"]
    assert api.delete(f"/v1/meshes/{mesh_id}").status_code == 204
    assert api.get(f"/v1/meshes/{mesh_id}").status_code == 404
    assert api.delete(f"/v1/meshes/{mesh_id}").status_code == 404


def test_health_ready_metrics(api):
    assert api.get("/healthz").json() == {"status": "ok"}
    ready = api.get("/readyz")
    assert ready.status_code == 200 and ready.json()["workers"] >= 1
    metrics = api.get("/metrics").text
    assert "shapespectra_request_seconds_bucket" in metrics
    assert 'shapespectra_jobs{state="finished"}' in metrics


def test_float16_bands_halve_the_cache_and_stay_close(api, cow_id, cow):
    params = {"steps": 9, "bands": 8}
    ids = {}
    for dtype in ("float32", "float16"):
        body = api.post(
            "/v1/decompositions",
            json={"mesh_id": cow_id, "method": "m1", "params": params, "band_dtype": dtype},
        ).json()
        finished, _ = wait_finished(api, body["id"])
        assert finished["status"] == "finished" and finished["band_dtype"] == dtype
        ids[dtype] = finished
    assert ids["float16"]["id"] != ids["float32"]["id"]
    n = len(cow.vertices)
    assert ids["float32"]["bytes"] - ids["float16"]["bytes"] == 8 * n * 3 * 2  # 8 bands, 2 bytes saved each
    gains = [0, 2, 1, 3, 1, 0.5, 1, 2]
    out = {
        d: np.asarray(
            api.post(f"/v1/decompositions/{ids[d]['id']}/filter?format=json", json={"gains": gains}).json()[
                "vertices"
            ]
        )
        for d in ids
    }
    error = np.abs(out["float16"] - out["float32"]).max() / np.ptp(cow.vertices)
    assert 0 < error < 2e-3
    allpass = np.asarray(
        api.post(f"/v1/decompositions/{ids['float16']['id']}/filter?format=json", json={}).json()["vertices"]
    )
    assert np.abs(allpass - cow.vertices).max() < 1e-5 * np.ptp(cow.vertices)  # f0 stays float32
    raw = api.get(f"/v1/decompositions/{ids['float16']['id']}/bands").content
    layout = ids["float16"]["layout"]
    assert len(raw) == 4 * layout["vertices"] * 3 * (1 + layout["bands"]) + 4 * 3 * layout["faces"]
