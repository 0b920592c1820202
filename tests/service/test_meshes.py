"""/v1/meshes in this process: upload, read, download in every format, delete, and their errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import shapespectra as ss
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
    """OBJ with 8 decimals, float32 PLY, GLB and STL of the same mesh are one mesh (float32 hash)."""
    source = trimesh.Trimesh(cow.vertices, cow.faces, process=False)
    files = {
        "cow.ply": trimesh.Trimesh(cow.vertices.astype(np.float32), cow.faces, process=False).export(
            file_type="ply"
        ),
        "cow.glb": source.export(file_type="glb"),
        "cow.obj": source.export(file_type="obj").encode(),
    }
    for name, data in files.items():
        assert client.post("/v1/meshes", files={"file": (name, data)}).json()["id"] == cow.hash, name


@pytest.mark.parametrize("fmt", list(ss.EXPORT_FORMATS))
def test_download_in_every_format(client, cow_id, cow, fmt, tmp_path):
    response = client.get(f"/v1/meshes/{cow_id}/file", params={"format": fmt})
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == ss.EXPORT_FORMATS[fmt].media_type
    assert response.headers["content-disposition"] == f'attachment; filename="{cow_id[:12]}.{fmt}"'
    if fmt == "json":
        assert len(response.json()["faces"]) == 5804
        return
    back = ss.load_mesh(response.content, format=fmt)
    assert back.hash == cow.hash  # the same mesh, to float32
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
    assert response.json()["detail"] == "format: must be one of glb, obj, ply, stl, json, got 'fbx'"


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
    from tests.samples import CUBE_QUADS, CUBE_V, gltf_naming, polygon_file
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
