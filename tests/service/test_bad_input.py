"""A corpus of hostile and broken inputs, generated here: each gets a 4xx with a message (or is
accepted, where the issue says so), and the service stays healthy and keeps what it stored.
In this process; the cut-off upload needs a real socket and a real server."""

from __future__ import annotations

import json
import struct
import time

import numpy as np
import pytest
import trimesh

from shapespectra.testing import polygon_file, strips_ply
from tests.conftest import COW
from tests.samples import (
    CUBE_QUADS,
    CUBE_STRIPS,
    CUBE_V,
    TETRA_F,
    TETRA_V,
    gltf_with_buffer_uri,
)

RNG = np.random.default_rng(42)
COW_MESH = trimesh.load(COW, process=False)


def export(fmt: str, **kwargs) -> bytes:
    data = COW_MESH.export(file_type=fmt, **kwargs)
    return data.encode() if isinstance(data, str) else data


def nested_gltf(depth: int, cycle: bool = False) -> bytes:
    doc = json.loads(gltf_with_buffer_uri("data:application/octet-stream;base64,"))
    doc["nodes"] = [{"children": [i + 1]} for i in range(depth)] + [{"mesh": 0}]
    if cycle:
        doc["nodes"][depth]["children"] = [0]
    return json.dumps(doc).encode()


def ply_ascii(vertex_lines: str, face_lines: str, n_v: int, n_f: int) -> bytes:
    return (
        f"ply\nformat ascii 1.0\nelement vertex {n_v}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {n_f}\nproperty list uchar int vertex_indices\nend_header\n{vertex_lines}{face_lines}"
    ).encode()


TETRA_PLY_V = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
TETRA_PLY_F = "3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n"

REJECTED = [
    ("empty-body", b"", "obj"),
    *[(f"random-{ext}", RNG.bytes(2000), ext) for ext in ("obj", "ply", "stl", "off", "glb", "gltf")],
    ("truncated-binary-stl", export("stl")[:3000], "stl"),
    ("truncated-binary-ply", export("ply")[:5000], "ply"),
    ("truncated-glb", export("glb")[:4000], "glb"),
    ("truncated-ascii-ply", export("ply", encoding="ascii")[:20000], "ply"),
    (
        "ply-declares-1e12-vertices",
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n"
        b"property float x\nproperty float y\nproperty float z\nend_header\n" + b"\x00" * 64,
        "ply",
    ),
    ("nan-obj", (TETRA_V.replace("v 0 0 1", "v nan 0 1") + TETRA_F).encode(), "obj"),
    ("inf-obj", (TETRA_V.replace("v 0 0 1", "v 0 -inf 1") + TETRA_F).encode(), "obj"),
    ("nan-ply", ply_ascii(TETRA_PLY_V.replace("0 0 1", "nan 0 1"), TETRA_PLY_F, 4, 4), "ply"),
    ("huge-coordinates", (TETRA_V.replace("v 1 0 0", "v 1e300 0 0") + TETRA_F).encode(), "obj"),
    ("negative-index-out-of-range", (TETRA_V + "f -9 1 2\n" + TETRA_F).encode(), "obj"),
    ("index-out-of-range-obj", (TETRA_V + "f 1 2 99\n" + TETRA_F).encode(), "obj"),
    ("index-out-of-range-off", b"OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 7\n", "off"),
    ("index-out-of-range-ply", ply_ascii(TETRA_PLY_V, "3 0 1 9\n" + TETRA_PLY_F[8:], 4, 4), "ply"),
    ("single-triangle", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "obj"),
    ("point-cloud-obj", TETRA_V.encode(), "obj"),
    (
        "point-cloud-ply",
        ply_ascii(TETRA_PLY_V, "", 4, 0).replace(
            b"element face 0\nproperty list uchar int vertex_indices\n", b""
        ),
        "ply",
    ),
    ("only-zero-area-faces", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 1 2 3\nf 2 3 4\nf 1 2 4\n", "obj"),
    ("gltf-relative-path", gltf_with_buffer_uri("../../etc/passwd"), "gltf"),
    ("gltf-absolute-path", gltf_with_buffer_uri("/etc/passwd"), "gltf"),
    ("gltf-file-uri", gltf_with_buffer_uri("file:///etc/passwd"), "gltf"),
    ("gltf-http-uri", gltf_with_buffer_uri("http://127.0.0.1:9/x.bin"), "gltf"),
    ("gltf-invalid-json", b'{"asset": {"version": "2.0"', "gltf"),
    ("gltf-deeply-nested-scene", nested_gltf(5000), "gltf"),
    ("gltf-node-cycle", nested_gltf(3, cycle=True), "gltf"),
    ("gltf-json-nested-5000-deep", b'{"asset": ' + b"[" * 5000 + b"]" * 5000 + b"}", "gltf"),
    ("gltf-json-nested-1000-deep", b'{"asset": ' + b"[" * 1000 + b"]" * 1000 + b"}", "gltf"),
    ("glb-bad-magic", b"glTF" + struct.pack("<II", 99, 12), "glb"),
    ("glb-length-lies", b"glTF" + struct.pack("<II", 2, 10**9) + b"\x00" * 20, "glb"),
    ("stl-ascii-empty-solid", b"solid x\nendsolid x\n", "stl"),
    ("stl-binary-count-lies", b"\x00" * 80 + struct.pack("<I", 10**8) + b"\x00" * 100, "stl"),
    ("off-bad-header", b"OFF\nnot numbers\n", "off"),
    ("obj-text-garbage", b"hello world\nthis is not a mesh\n", "obj"),
    ("unknown-format", b"Kaydara FBX Binary  \x00", "fbx"),
]

ACCEPTED = [
    (
        "quads-and-ngons",
        b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 1\nf 1 2 3 4\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n",
        "obj",
    ),
    (
        "non-manifold-bowtie",
        (TETRA_V + "v 2 2 2\nv 3 2 2\nv 2 3 2\nf 4 5 6\nf 4 6 7\n" + TETRA_F).encode(),
        "obj",
    ),
    ("duplicate-faces", (TETRA_V + TETRA_F + TETRA_F).encode(), "obj"),
    ("latin1-comment", b"# Cr\xe9\xe9\n" + (TETRA_V + TETRA_F).encode(), "obj"),
    ("negative-relative-indices", (TETRA_V + "f -1 -2 -3\n" + TETRA_F).encode(), "obj"),
    ("tabs-and-crlf", (TETRA_V + TETRA_F).replace(" ", "\t").replace("\n", "\r\n").encode(), "obj"),
    ("ply-tristrips", strips_ply(CUBE_V, CUBE_STRIPS), "ply"),
    *[
        (f"all-quads-{fmt}", polygon_file(fmt, CUBE_V, CUBE_QUADS.tolist()), fmt)
        for fmt in ("obj", "off", "ply")
    ],
]


@pytest.fixture
def stored_cow(client):
    response = client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())})
    assert response.status_code in (200, 201), response.text
    return response.json()


def test_corpus_is_large_enough():
    assert len(REJECTED) + len(ACCEPTED) >= 40


@pytest.mark.parametrize("name, data, fmt", REJECTED, ids=[c[0] for c in REJECTED])
def test_rejected_with_a_4xx_and_a_message(client, stored_cow, name, data, fmt):
    response = client.post("/v1/meshes", files={"file": (f"{name}.{fmt}", data)})
    assert 400 <= response.status_code < 500, (response.status_code, response.text[:300])
    detail = response.json()["detail"]
    assert isinstance(detail, str) and len(detail) > 10 and "Traceback" not in detail
    assert client.get("/healthz").status_code == 200
    assert client.get(f"/v1/meshes/{stored_cow['id']}").json() == stored_cow  # nothing stored was damaged


@pytest.mark.parametrize("name, data, fmt", ACCEPTED, ids=[c[0] for c in ACCEPTED])
def test_accepted(client, name, data, fmt):
    response = client.post("/v1/meshes", files={"file": (f"{name}.{fmt}", data)})
    assert response.status_code in (200, 201), response.text
    assert response.json()["faces"] >= 4


def test_bad_params(client, stored_cow):
    for body in (
        {"method": "m9"},
        {"method": "m1", "params": {"steps": 10**9}},
        {"method": "m1", "params": {"eps": 0}},
        {"method": "m2", "params": {"p": 2.5}},
        {"method": "m1", "params": {"schedule": "cubic"}},
        {"method": "lb", "params": {"k": -3}},
        {"method": "m3", "params": {"base_dt": float("inf")}},
    ):
        response = client.post(
            "/v1/decompositions",
            content=json.dumps({"mesh_id": stored_cow["id"], **body}).encode(),
            headers={"content-type": "application/json"},
        )
        assert response.status_code == 422, (body, response.text)
    assert client.get("/healthz").status_code == 200


@pytest.mark.parametrize(
    "content, content_type, said",
    [
        (
            b'{"mesh_id": "x", "method": ',
            "application/json",
            "the body is not valid JSON (Expecting value at character 27)",
        ),
        (b"mesh_id=x&method=m1", "application/x-www-form-urlencoded", "the body is not a JSON object"),
        (b"[1, 2]", "application/json", "the body is not a JSON object"),
    ],
)
def test_a_body_that_is_not_a_json_object_is_told_what_to_send(client, content, content_type, said):
    for route in ("/v1/decompositions", "/v1/batches"):
        response = client.post(route, content=content, headers={"content-type": content_type})
        detail = response.json()["detail"]
        assert response.status_code == 422 and detail.startswith(said), detail
        assert "send a JSON object with content-type: application/json" in detail, detail


@pytest.mark.slow
@pytest.mark.parametrize("multipart", [False, True])
def test_an_upload_cut_off_midway_is_answered_with_a_400(api, base_url, multipart):
    """The client promises a million bytes, sends a thousand and hangs up: the API records a 400
    for it (an unhandled error would record nothing and log a traceback) and keeps serving."""
    import socket
    from urllib.parse import urlsplit

    def answered_400() -> float:
        line = 'shapespectra_request_seconds_count{method="POST",route="/v1/meshes",status="400"} '
        found = [row for row in api.get("/metrics").text.splitlines() if row.startswith(line)]
        return float(found[0].split()[-1]) if found else 0.0

    before = answered_400()
    body = COW.read_bytes()[:1000]
    content_type = "application/octet-stream"
    if multipart:
        content_type = "multipart/form-data; boundary=XyZ"
        body = b'--XyZ\r\nContent-Disposition: form-data; name="file"; filename="cow.obj"\r\n\r\n' + body
    url = urlsplit(base_url)
    with socket.create_connection((url.hostname, url.port)) as sock:
        head = (
            f"POST /v1/meshes?format=obj HTTP/1.1\r\nHost: {url.hostname}\r\n"
            f"Content-Type: {content_type}\r\nContent-Length: 1000000\r\n\r\n"
        )
        sock.sendall(head.encode() + body)
    deadline = time.monotonic() + 10
    while answered_400() == before and time.monotonic() < deadline:
        time.sleep(0.05)
    assert answered_400() == before + 1
    assert api.get("/healthz").status_code == 200
