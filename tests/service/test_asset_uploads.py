"""Assets through the service: a textured GLB uploaded, filtered and answered as itself."""

from __future__ import annotations

import numpy as np
import pytest

import shapespectra as ss
from tests import gltf_decode
from tests.conftest import COW
from tests.gltf_decode import chunks
from tests.gltf_validator import validate_glb
from tests.samples import textured_glb
from tests.service.conftest import ALLPASS, decomposed


def accessor_bytes(gltf: dict, binary: bytes, index: int) -> bytes:
    view = gltf["bufferViews"][gltf["accessors"][index]["bufferView"]]
    return binary[view["byteOffset"] : view["byteOffset"] + view["byteLength"]]


@pytest.mark.meshopt
def test_a_textured_glb_comes_back_whole_with_the_filtered_shape(client, run_jobs, tmp_path):
    source = textured_glb()
    response = client.post(
        "/v1/meshes?format=glb", content=source, headers={"content-type": "application/octet-stream"}
    )
    assert response.status_code in (200, 201), response.text
    mesh = response.json()
    assert mesh["report"]["asset"] == {"format": "glb", "kept": True, "notes": []}
    # the mesh's file is the upload itself
    original = client.get(f"/v1/meshes/{mesh['id']}/file?format=glb")
    assert original.content == source and original.headers["x-asset"] == "kept"
    bare = client.get(f"/v1/meshes/{mesh['id']}/file?format=glb&asset=false")
    assert "x-asset" not in bare.headers and "images" not in chunks(bare.content)[0]

    mapped = client.get(f"/v1/meshes/{mesh['id']}/asset-map").json()["primitives"]
    assert [(p["mesh"], p["primitive"]) for p in mapped] == [(0, 0), (0, 1)]
    assert all(0 <= v < mesh["vertices"] for p in mapped for v in p["vertices"])
    counts = [
        chunks(source)[0]["accessors"][p["attributes"]["POSITION"]]["count"]
        for p in chunks(source)[0]["meshes"][0]["primitives"]
    ]
    assert [len(p["vertices"]) for p in mapped] == counts
    assert client.get(f"/v1/meshes/{ss_cow_id(client)}/asset-map").status_code == 404

    body = decomposed(client, run_jobs, mesh["id"], "m3", steps=6)
    gains = list(np.linspace(0, 2.5, len(body["bands"])))
    filtered = client.post(f"/v1/decompositions/{body['id']}/filter", json={"gains": gains})
    assert filtered.status_code == 200 and filtered.headers["x-asset"] == "kept"
    before, bin_before = chunks(source)
    after, bin_after = chunks(filtered.content)
    assert [m["name"] for m in after["materials"]] == ["painted"] and after["images"] == before["images"]
    assert after["nodes"] == before["nodes"] and after["samplers"] == before["samplers"]
    assert len(after["meshes"][0]["primitives"]) == 2
    for old, new in zip(before["meshes"][0]["primitives"], after["meshes"][0]["primitives"], strict=True):
        assert old == new
        for name in ("TEXCOORD_0", "COLOR_0"):
            if name in old["attributes"]:
                index = old["attributes"][name]
                assert accessor_bytes(after, bin_after, index) == accessor_bytes(before, bin_before, index)
        index = old["attributes"]["POSITION"]
        assert accessor_bytes(after, bin_after, index) != accessor_bytes(before, bin_before, index)
    image = before["bufferViews"][before["images"][0]["bufferView"]]
    assert (
        bin_after[image["byteOffset"] : image["byteOffset"] + image["byteLength"]][:8] == b"\x89PNG\r\n\x1a\n"
    )
    # read as one shape, the answer is the service's bare result
    bare_result = client.post(
        f"/v1/decompositions/{body['id']}/filter?format=json&asset=false", json={"gains": gains}
    )
    want = np.asarray(bare_result.json()["vertices"])
    got = ss.load_mesh(filtered.content, format="glb").vertices
    assert np.abs(got - want).max() < 1e-5 * np.ptp(want)
    path = tmp_path / "filtered.glb"
    path.write_bytes(filtered.content)
    report = validate_glb([path])[0]
    assert report["errors"] == 0 and report["warnings"] == 0, report
    # every gain at 1: the input's positions to float32
    allpass = chunks(client.post(f"/v1/decompositions/{body['id']}/filter", json=ALLPASS).content)
    for primitive in before["meshes"][0]["primitives"]:
        index = primitive["attributes"]["POSITION"]
        a = np.frombuffer(accessor_bytes(*allpass, index), "<f4")
        b = np.frombuffer(accessor_bytes(before, bin_before, index), "<f4")
        assert np.abs(a - b).max() < 1e-6 * np.ptp(b)
    # compressed bare geometry, as asked (the kept file compressed: the next test)
    for compress in ("meshopt", "quantize"):
        bare = client.post(
            f"/v1/decompositions/{body['id']}/filter?compress={compress}&asset=false", json={"gains": gains}
        )
        assert bare.status_code == 200 and "x-asset" not in bare.headers
        assert chunks(bare.content)[0]["extensionsUsed"][0] == "KHR_mesh_quantization"
        assert "images" not in chunks(bare.content)[0]
    assert (
        "x-asset"
        not in client.post(f"/v1/decompositions/{body['id']}/filter?format=obj", json=ALLPASS).headers
    )


@pytest.mark.parametrize("compress", ["quantize", "meshopt"])
def test_a_textured_glb_is_answered_compressed_with_its_materials_and_textures(
    client, run_jobs, compress, tmp_path
):
    """?compress= on a kept GLB: its geometry quantised (and meshopt-encoded), its materials,
    textures and image bytes as uploaded; read back (the tests' own decoder), each file vertex
    is the service's bare result at the cleaned vertex the asset map names, within the grid."""
    source = textured_glb()
    mesh, body, gains = upload_and_filter(client, run_jobs, "ball.glb", source)
    url = f"/v1/decompositions/{body['id']}/filter"
    answer = client.post(f"{url}?compress={compress}", json={"gains": gains})
    assert answer.status_code == 200, answer.text
    assert answer.headers["x-asset"] == "kept" and answer.headers["x-format"] == "glb"
    assert "x-compression-notes" not in answer.headers
    plain = client.post(url, json={"gains": gains})
    assert len(answer.content) < 0.7 * len(plain.content)
    before, bin_before = chunks(source)
    after, bin_after = chunks(answer.content)
    assert "KHR_mesh_quantization" in after["extensionsRequired"]
    assert ("EXT_meshopt_compression" in after["extensionsRequired"]) == (compress == "meshopt")
    for key in ("materials", "textures", "samplers"):
        assert after[key] == before[key], key
    images = [gltf_decode.view_bytes(after, bin_after, image["bufferView"]) for image in after["images"]]
    assert images == [
        gltf_decode.view_bytes(before, bin_before, image["bufferView"]) for image in before["images"]
    ]
    want = np.asarray(client.post(f"{url}?format=json&asset=false", json={"gains": gains}).json()["vertices"])
    side = np.ptp(want, axis=0).max()
    mapped = client.get(f"/v1/meshes/{mesh['id']}/asset-map").json()["primitives"]
    for p, entry in enumerate(mapped):
        world = gltf_decode.world_positions(after, bin_after, entry["mesh"], entry["primitive"])
        assert np.abs(world - want[entry["vertices"]]).max() <= side / 65535
        uv = before["meshes"][0]["primitives"][p]["attributes"]["TEXCOORD_0"]
        assert after["accessors"][uv]["componentType"] == 5123  # uint16
        read, was = gltf_decode.accessor(after, bin_after, uv), gltf_decode.accessor(before, bin_before, uv)
        assert np.abs(read - was).max() <= 1 / 65535
    gltf_decode.assert_valid(tmp_path, answer.content, f"filtered-{compress}")
    # the download: the upload itself, compressed
    download = client.get(f"/v1/meshes/{mesh['id']}/file?compress={compress}")
    assert download.status_code == 200 and download.headers["x-asset"] == "kept"
    doc, binary = chunks(download.content)
    assert doc["materials"] == before["materials"] and len(download.content) < 0.7 * len(source)
    for p in range(len(before["meshes"][0]["primitives"])):
        was = gltf_decode.world_positions(before, bin_before, 0, p)
        assert (
            np.abs(gltf_decode.world_positions(doc, binary, 0, p) - was).max()
            <= np.ptp(was, axis=0).max() / 65535
        )
    gltf_decode.assert_valid(tmp_path, download.content, f"download-{compress}")


@pytest.mark.meshopt
def test_a_skinned_glb_is_compressed_but_its_float_positions_and_says_so(client, run_jobs, tmp_path):
    """glTF ignores a skinned mesh's node transform, where quantised positions keep their
    dequantisation: they stay float32 (the filtered bind pose, as uncompressed), the header
    says so, and the rest is compressed."""
    from tests.samples import skinned_morphed_glb

    mesh, body, gains = upload_and_filter(client, run_jobs, "rig.glb", skinned_morphed_glb())
    url = f"/v1/decompositions/{body['id']}/filter"
    uncompressed = client.post(url, json={"gains": gains}).content
    plain = chunks(uncompressed)
    for compress in ("quantize", "meshopt"):
        answer = client.post(f"{url}?compress={compress}", json={"gains": gains})
        assert answer.status_code == 200 and answer.headers["x-asset"] == "kept", answer.text
        assert answer.headers["x-compression-notes"].startswith(
            "mesh 0: positions kept float32 (it is skinned"
        )
        doc, binary = chunks(answer.content)
        assert doc["skins"] == plain[0]["skins"] and doc["nodes"] == plain[0]["nodes"]
        position = doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        assert np.array_equal(
            gltf_decode.raw_accessor(doc, binary, position), gltf_decode.raw_accessor(*plain, position)
        )
        assert len(answer.content) < 0.9 * len(uncompressed)  # the indices, skin weights, targets
        gltf_decode.assert_valid(tmp_path, answer.content, f"rig-{compress}")


def test_the_same_geometry_uploaded_with_another_texture_is_answered_with_it(client, run_jobs):
    """The re-filter cache of a process that already wrote the first upload's asset writes the
    second's: the kept file is told by its digest in the mesh's record."""

    def image_of(glb: bytes) -> bytes:
        gltf, binary = chunks(glb)
        view = gltf["bufferViews"][gltf["images"][0]["bufferView"]]
        return binary[view["byteOffset"] : view["byteOffset"] + view["byteLength"]]

    first, second = textured_glb(), textured_glb(np.full((8, 8, 3), 200, np.uint8))
    assert image_of(first) != image_of(second)
    upload = client.post(
        "/v1/meshes?format=glb", content=first, headers={"content-type": "model/gltf-binary"}
    )
    body = decomposed(client, run_jobs, upload.json()["id"], "m3", steps=4)
    gains = {"gains": [0.5] * len(body["bands"])}
    answer = client.post(f"/v1/decompositions/{body['id']}/filter", json=gains)
    assert answer.headers["x-asset"] == "kept" and image_of(answer.content) == image_of(first)
    shape = ss.load_mesh(answer.content, format="glb").vertices
    again = client.post(
        "/v1/meshes?format=glb", content=second, headers={"content-type": "model/gltf-binary"}
    )
    assert again.status_code == 200 and again.json()["id"] == upload.json()["id"]
    answer = client.post(f"/v1/decompositions/{body['id']}/filter", json=gains)
    assert answer.headers["x-asset"] == "kept" and image_of(answer.content) == image_of(second)
    # the same filtered shape: only the texture changed
    assert np.abs(ss.load_mesh(answer.content, format="glb").vertices - shape).max() == 0
    assert client.get(f"/v1/meshes/{upload.json()['id']}/file").content == second


def ss_cow_id(client) -> str:
    return client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]


def test_a_file_of_bare_geometry_keeps_nothing_and_says_so(client):
    obj = client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()
    assert obj["report"]["asset"] == {
        "format": "obj",
        "kept": False,
        "reason": "the file holds only geometry",
    }


def upload_and_filter(client, run_jobs, name: str, content: bytes) -> tuple[dict, dict, list[float]]:
    response = client.post("/v1/meshes", files={"file": (name, content)})
    assert response.status_code in (200, 201), response.text
    mesh = response.json()
    body = decomposed(client, run_jobs, mesh["id"], "m3", steps=6)
    return mesh, body, list(np.linspace(0, 2.5, len(body["bands"])))


def test_an_obj_with_uvs_and_materials_comes_back_as_itself(client, run_jobs):
    from tests.samples import textured_obj

    source, _, _ = textured_obj()
    mesh, body, gains = upload_and_filter(client, run_jobs, "ball.obj", source)
    assert mesh["report"]["asset"] == {"format": "obj", "kept": True, "notes": []}
    out = client.post(f"/v1/decompositions/{body['id']}/filter", json={"gains": gains})
    assert out.headers["x-asset"] == "kept" and out.headers["x-format"] == "obj" == mesh["answer_format"]
    kept = [line for line in source.splitlines() if not line.startswith((b"v ", b"vn "))]
    assert [line for line in out.content.splitlines() if not line.startswith((b"v ", b"vn "))] == kept
    want = np.asarray(
        client.post(f"/v1/decompositions/{body['id']}/filter?format=json", json={"gains": gains}).json()[
            "vertices"
        ]
    )
    assert np.abs(ss.load_mesh(out.content, format="obj").vertices - want).max() < 1e-6 * np.ptp(want)
    assert client.get(f"/v1/meshes/{mesh['id']}/asset-map").status_code == 404  # a map is a GLB's
    converted = client.post(f"/v1/decompositions/{body['id']}/filter?format=glb", json={"gains": gains})
    assert converted.content[:4] == b"glTF" and "x-asset" not in converted.headers
    assert_compression_refused(client, mesh["id"], body["id"], "OBJ")


def assert_compression_refused(client, mesh_id: str, dec_id: str, own: str) -> None:
    """A kept OBJ, PLY or zip is written uncompressed: ?compress= on it is a 422 that says how to
    get compressed bare geometry, for a re-filter and a download; and that way works."""
    for compress in ("quantize", "meshopt"):
        for answer in (
            client.post(f"/v1/decompositions/{dec_id}/filter?compress={compress}", json=ALLPASS),
            client.get(f"/v1/meshes/{mesh_id}/file?compress={compress}"),
        ):
            assert answer.status_code == 422, answer.text
            detail = answer.json()["detail"]
            assert f"kept as {own}" in detail and "format=glb&asset=false" in detail, detail
        bare = client.post(
            f"/v1/decompositions/{dec_id}/filter?compress={compress}&format=glb&asset=false", json=ALLPASS
        )
        assert bare.status_code == 200 and "x-asset" not in bare.headers
        assert "KHR_mesh_quantization" in chunks(bare.content)[0]["extensionsUsed"]


def test_an_obj_zip_with_its_mtl_and_texture_is_answered_as_a_zip(client, run_jobs):
    import io
    import zipfile

    from tests.samples import textured_obj

    obj, mtl, png = textured_obj()
    packed = io.BytesIO()
    with zipfile.ZipFile(packed, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("ball/ball.obj", obj)
        archive.writestr("ball/ball.mtl", mtl)
        archive.writestr("ball/ball.png", png)
    mesh, body, gains = upload_and_filter(client, run_jobs, "ball.zip", packed.getvalue())
    assert mesh["report"]["asset"] == {"format": "zip", "kept": True, "notes": []}
    out = client.post(f"/v1/decompositions/{body['id']}/filter", json={"gains": gains})
    assert out.headers["content-type"] == "application/zip" and out.headers["x-asset"] == "kept"
    with zipfile.ZipFile(io.BytesIO(out.content)) as archive:
        assert archive.namelist() == ["ball/ball.obj", "ball/ball.mtl", "ball/ball.png"]
        assert archive.read("ball/ball.mtl") == mtl and archive.read("ball/ball.png") == png
        written = archive.read("ball/ball.obj")
    assert_compression_refused(client, mesh["id"], body["id"], "ZIP")
    assert written != obj and ss.load_mesh(written, format="obj").vertices.shape == (mesh["vertices"], 3)
    as_obj = client.post(f"/v1/decompositions/{body['id']}/filter?format=obj", json={"gains": gains})
    assert as_obj.headers["x-format"] == "obj" and "x-asset" not in as_obj.headers
    # a zip without a mesh file, or with two, is refused clearly
    for members in ([], ["a.obj", "b.obj"]):
        bad = io.BytesIO()
        with zipfile.ZipFile(bad, "w") as archive:
            archive.writestr("readme.txt", b"hello")
            for name in members:
                archive.writestr(name, obj)
        answer = client.post("/v1/meshes", files={"file": ("bad.zip", bad.getvalue())})
        assert answer.status_code == 422 and "exactly one mesh file" in answer.json()["detail"], answer.text


@pytest.mark.parametrize("binary", [True, False])
def test_a_coloured_ply_keeps_its_colours(client, run_jobs, binary):
    from tests.samples import coloured_ply

    source = coloured_ply(binary)
    mesh, body, gains = upload_and_filter(client, run_jobs, "ball.ply", source)
    assert mesh["report"]["asset"]["kept"] is True
    out = client.post(f"/v1/decompositions/{body['id']}/filter", json={"gains": gains})
    assert out.headers["x-format"] == "ply" == mesh["answer_format"] and out.headers["x-asset"] == "kept"
    end = source.index(b"end_header\n") + len(b"end_header\n")
    assert out.content[:end] == source[:end]
    if binary:  # the same bytes but for x y z
        assert len(out.content) == len(source)
        assert_compression_refused(client, mesh["id"], body["id"], "PLY")
    want = np.asarray(
        client.post(f"/v1/decompositions/{body['id']}/filter?format=json", json={"gains": gains}).json()[
            "vertices"
        ]
    )
    assert np.abs(ss.load_mesh(out.content, format="ply").vertices - want).max() < 1e-6 * np.ptp(want)
