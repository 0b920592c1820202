"""/v1/meshes in this process: upload, read, download in every format, delete, and their errors."""

from __future__ import annotations

import httpx
import numpy as np
import pytest
import trimesh

import shapespectra as ss
from service.main import create_app
from shapespectra.testing import with_t_junctions
from tests.conftest import COW
from tests.gltf_validator import assert_clean, validate_glb
from tests.service.conftest import client_for


def test_upload_answers_201_then_200_with_the_same_id(client, cow):
    first = client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())})
    assert first.status_code == 201
    body = first.json()
    assert body["id"] == cow.hash
    assert body["vertices"] == 2903 and body["faces"] == 5804 and body["components"] == 1
    assert body["area"] == pytest.approx(cow.area)
    # a plain OBJ is not kept: its answers are GLB, as /file says
    assert body["answer_format"] == "glb" == client.get(f"/v1/meshes/{cow.hash}/file").headers["x-format"]
    assert first.headers["location"] == f"/v1/meshes/{cow.hash}"
    again = client.post("/v1/meshes?format=obj", content=COW.read_bytes())
    assert again.status_code == 200 and again.json()["id"] == cow.hash
    assert client.get(f"/v1/meshes/{cow.hash}").json() == body


def test_a_closed_scan_with_zero_area_faces_stays_closed(client, icosphere):
    """A T-junction closed by a zero-area face (as a scan or CAD export leaves it) is flipped into
    its neighbour, not dropped: the upload says so and the stored mesh has no boundary."""
    V, F = with_t_junctions(*icosphere, count=20)
    data = trimesh.Trimesh(V, F, process=False).export(file_type="obj").encode()
    body = client.post("/v1/meshes", files={"file": ("scan.obj", data)}).json()
    assert body["cleaned"] == {"degenerate_faces_flipped": 20}
    assert body["faces"] == len(F) and body["area"] == pytest.approx(trimesh.Trimesh(*icosphere).area)
    stored = client.get(f"/v1/meshes/{body['id']}/file", params={"format": "ply"})
    back = ss.load_mesh(stored.content, format="ply")
    assert trimesh.Trimesh(back.vertices, back.faces, process=False).is_watertight


def test_one_geometry_one_id_whatever_the_file(client, cow):
    """The same positions are one mesh in any file that holds them: the OBJ, and float32 PLY and
    GLB of the float32 positions; the float32 copy of float64 positions is other data and
    another mesh."""
    single = cow.vertices.astype(np.float32)
    assert not np.array_equal(single, cow.vertices)
    exact = trimesh.Trimesh(cow.vertices, cow.faces, process=False)
    rounded = trimesh.Trimesh(single, cow.faces, process=False)
    ids = {
        name: client.post("/v1/meshes", files={"file": (name, data)}).json()["id"]
        for name, data in {
            "cow.obj": ss.export_mesh(cow.vertices, cow.faces, "obj"),
            "cow32.ply": rounded.export(file_type="ply"),
            "cow32.glb": rounded.export(file_type="glb"),
            "cow.glb": exact.export(file_type="glb"),  # float32 in the file: the float32 copy
        }.items()
    }
    assert ids["cow.obj"] == cow.hash
    assert ids["cow32.ply"] == ids["cow32.glb"] == ids["cow.glb"] != cow.hash


@pytest.mark.parametrize("fmt", list(ss.EXPORT_FORMATS))
def test_download_in_every_format(client, cow_id, cow, fmt, tmp_path):
    response = client.get(f"/v1/meshes/{cow_id}/file", params={"format": fmt})
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == ss.EXPORT_FORMATS[fmt].media_type
    assert response.headers["content-disposition"] == f'attachment; filename="{cow_id[:12]}.{fmt}"'
    if fmt == "json":
        assert len(response.json()["faces"]) == 5804
        return
    if fmt not in ss.READERS:
        return
    back = ss.load_mesh(response.content, format=fmt)
    np.testing.assert_allclose(back.vertices, cow.vertices, rtol=0, atol=1e-6)  # float32 files: to float32
    # a format that keeps float64 keeps every digit, and so the id
    assert (back.hash == cow.hash) == (ss.EXPORT_FORMATS[fmt].vertex_dtype == "float64")
    if fmt == "glb":
        (tmp_path / "m.glb").write_bytes(response.content)
        assert_clean(validate_glb([tmp_path / "m.glb"]))


def test_delete(client, cow_id):
    assert client.delete(f"/v1/meshes/{cow_id}").status_code == 204
    assert client.get(f"/v1/meshes/{cow_id}").status_code == 404
    assert client.delete(f"/v1/meshes/{cow_id}").status_code == 404


def test_an_evicted_mesh_is_410_with_a_hint(client, cow_id, store):
    store.redis.delete(store.keys.mesh(cow_id, "meta"), store.keys.mesh(cow_id, "vertices"))
    for response in (
        client.get(f"/v1/meshes/{cow_id}"),
        client.get(f"/v1/meshes/{cow_id}/file"),
        client.post("/v1/decompositions", json={"mesh_id": cow_id, "method": "m1"}),
    ):
        assert response.status_code == 410, response.text
        assert "upload it again" in response.json()["detail"]
    assert client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).status_code == 201
    assert client.get(f"/v1/meshes/{cow_id}").status_code == 200
    assert client.get("/v1/meshes/" + "0" * 64).status_code == 404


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
                "content": b"--XyZ\r\nContent-Disposition: form",
                "headers": {"content-type": "multipart/form-data"},
            },
            400,
            "multipart body could not be parsed",
        ),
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
def test_upload_errors(client, kwargs, status, message):
    response = client.post("/v1/meshes", **kwargs)
    assert response.status_code == status, response.text
    assert message in response.json()["detail"]


def test_download_format_errors(client, cow_id):
    response = client.get(f"/v1/meshes/{cow_id}/file", params={"format": "fbx"})
    assert response.status_code == 422
    assert response.json()["detail"] == f"format: must be one of {', '.join(ss.EXPORT_FORMATS)}, got 'fbx'"


def test_upload_past_the_byte_limit_is_413(settings):
    with client_for(settings, max_upload_bytes=10_000) as small:
        response = small.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())})
        assert response.status_code == 413 and "10,000 bytes" in response.json()["detail"]

        def chunks():  # no Content-Length: the limit is checked while the body streams in
            for _ in range(100):
                yield b"v 0 0 0\n" * 1000

        response = small.post("/v1/meshes?format=obj", content=chunks())
        assert response.status_code == 413


def test_uploads_read_in_the_api_threads_answer_as_in_readers(settings, client):
    """INTAKE_PROCESSES=0 (tests, embedding): the same reading, the same answers as the readers'."""
    from shapespectra.testing import polygon_file
    from tests.samples import CUBE_QUADS, CUBE_V, gltf_naming
    from tests.service.conftest import client_for

    cube = polygon_file("ply", CUBE_V, CUBE_QUADS.tolist(), binary=True)
    with client_for(settings, intake_processes=0) as threads:
        for data, name in (
            (cube, "cube.ply"),
            (COW.read_bytes(), "cow.obj"),
            (gltf_naming("secret.bin"), "x.gltf"),
        ):
            here = threads.post("/v1/meshes", files={"file": (name, data)})
            there = client.post("/v1/meshes", files={"file": (name, data)})
            assert here.status_code in (201, 422) and here.json() == there.json(), name


def test_head_answers_as_get_without_the_body(settings, cow_id):
    from tests.service.conftest import LiveServer

    with LiveServer(create_app(settings)) as url, httpx.Client(base_url=url) as http:  # uvicorn's own HEAD
        for path in (
            f"/v1/meshes/{cow_id}",
            f"/v1/meshes/{cow_id}/file?format=ply",
            "/v1/methods",
            "/healthz",
            "/",
        ):
            got, head = http.get(path), http.head(path)
            assert head.status_code == got.status_code == 200, path
            assert head.content == b"" and head.headers["content-length"] == str(len(got.content)), path
            assert head.headers["content-type"] == got.headers["content-type"], path
        assert http.head("/v1/meshes/nope").status_code == 404
        assert http.head("/v1/decompositions").status_code == http.get("/v1/decompositions").status_code
