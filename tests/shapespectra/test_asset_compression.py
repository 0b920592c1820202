"""Kept GLBs compressed (shapespectra.formats.gltf.compression): the geometry quantised (and meshopt
encoded), everything else as the upload had it, read back by the tests' own decoder."""

from __future__ import annotations

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.formats.gltf.compression import GlbCompression, compress_glb
from shapespectra.formats.gltf.keeping import GlbAsset
from tests.gltf_decode import (
    accessor,
    assert_valid,
    canonical_triangles,
    chunks,
    mesh_placements,
    raw_accessor,
    view_bytes,
    world_positions,
)
from tests.samples import GlbBuffers, skinned_morphed_glb, textured_glb

COMPRESSED = ("quantize", "meshopt")


@pytest.fixture(scope="module")
def asset():
    source = textured_glb()
    mesh = ss.load_mesh(source, format="glb")
    dec = ss.decompose(mesh, method="m3", steps=6)
    kept = GlbAsset(source, mesh.vertices, mesh.faces)
    filtered = dec.synthesize(np.linspace(0.0, 2.5, dec.n_bands))
    return source, kept, filtered


def image_bytes(doc: dict, binary: bytes) -> list[bytes]:
    return [view_bytes(doc, binary, image["bufferView"]) for image in doc["images"]]


@pytest.mark.parametrize("compress", COMPRESSED)
def test_a_textured_glb_is_compressed_and_keeps_its_materials_textures_and_nodes(asset, compress, tmp_path):
    source, kept, filtered = asset
    compression = GlbCompression.for_asset(kept, compress)
    assert compression.notes == []
    out = kept.write(filtered, compression)
    plain = kept.write(filtered)
    before, bin_before = chunks(source)
    after, bin_after = chunks(out)
    assert len(out) < 0.7 * len(plain)
    for key in ("materials", "textures", "samplers", "scene", "scenes", "asset"):
        assert after[key] == before[key], key
    strip = [{k: v for k, v in image.items() if k != "bufferView"} for image in before["images"]]
    assert [{k: v for k, v in image.items() if k != "bufferView"} for image in after["images"]] == strip
    assert image_bytes(after, bin_after) == image_bytes(before, bin_before)
    used = ["KHR_mesh_quantization"] + (["EXT_meshopt_compression"] if compress == "meshopt" else [])
    assert after["extensionsUsed"] == after["extensionsRequired"] == used
    # the nodes: the same, but the mesh one level down, in a child holding the grid's transform
    assert len(after["nodes"]) == len(before["nodes"]) + 1
    ball, child = after["nodes"][1], after["nodes"][2]
    assert {k: v for k, v in ball.items() if k != "children"} == {
        k: v for k, v in before["nodes"][1].items() if k != "mesh"
    }
    assert ball["children"] == [2] and after["nodes"][0] == before["nodes"][0]
    assert child["mesh"] == 0 and set(child) == {"name", "mesh", "translation", "scale"}
    # every primitive: the filtered positions within the grid, the UVs within 1/65535, the
    # colours byte for byte, the normals and tangents near the float writer's, the same triangles
    plain_doc, plain_bin = chunks(plain)
    side = np.ptp(filtered, axis=0).max()
    local = np.concatenate(
        [
            accessor(plain_doc, plain_bin, p["attributes"]["POSITION"])
            for p in before["meshes"][0]["primitives"]
        ]
    )
    assert child["scale"] == pytest.approx([np.ptp(local, axis=0).max() / 65535] * 3, rel=1e-6)
    assert child["translation"] == pytest.approx(local.min(axis=0).tolist(), abs=1e-7)
    for p, (old, new, entry) in enumerate(
        zip(before["meshes"][0]["primitives"], after["meshes"][0]["primitives"], kept.vertex_map, strict=True)
    ):
        assert new == old  # the same accessors, material, mode
        attributes = new["attributes"]
        assert after["accessors"][attributes["POSITION"]]["componentType"] == 5123
        world = world_positions(after, bin_after, 0, p)
        want = filtered[np.asarray(entry["vertices"])]
        assert np.abs(world - want).max() <= side / 65535
        assert np.abs(world - want).max() > 0  # on the grid, not float32
        assert after["accessors"][attributes["TEXCOORD_0"]]["componentType"] == 5123
        uv = accessor(after, bin_after, attributes["TEXCOORD_0"])
        assert np.abs(uv - accessor(before, bin_before, attributes["TEXCOORD_0"])).max() <= 0.5 / 65535 + 1e-9
        normals = accessor(after, bin_after, attributes["NORMAL"])
        assert raw_accessor(after, bin_after, attributes["NORMAL"]).dtype == np.int8
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1, atol=0.01)
        assert (
            np.abs(normals - accessor(plain_doc, plain_bin, attributes["NORMAL"])).max() <= 0.5 / 127 + 1e-6
        )
        if "COLOR_0" in attributes:
            assert raw_accessor(after, bin_after, attributes["COLOR_0"]).tobytes() == (
                raw_accessor(before, bin_before, attributes["COLOR_0"]).tobytes()
            )
        if "TANGENT" in attributes:
            tangents = accessor(after, bin_after, attributes["TANGENT"])
            assert set(np.unique(tangents[:, 3])) <= {-1.0, 1.0}
            assert (
                np.abs(tangents - accessor(plain_doc, plain_bin, attributes["TANGENT"])).max()
                <= 0.5 / 127 + 1e-6
            )
        indices = new["indices"]
        assert after["accessors"][indices]["componentType"] == 5123
        got = raw_accessor(after, bin_after, indices).ravel()
        was = raw_accessor(before, bin_before, indices).ravel()
        if compress == "meshopt":  # its codec may rotate a triangle's corners, never its winding
            assert canonical_triangles(got) == canonical_triangles(was)
        else:
            assert np.array_equal(got, was)
    assert_valid(tmp_path, out, compress)


@pytest.mark.meshopt
def test_meshopt_is_smaller_than_quantize_smaller_than_float(asset):
    source, kept, filtered = asset
    sizes = [
        len(kept.write(filtered, GlbCompression.for_asset(kept, c) if c != "none" else None))
        for c in ("none", "quantize", "meshopt")
    ]
    assert sizes[2] < sizes[1] < sizes[0], sizes


@pytest.mark.meshopt
def test_a_compression_encodes_once_what_a_filter_does_not_change(asset):
    """The views a filter never touches (UVs, colours, indices) are encoded when the compression
    is made; two filters' files differ in the positions, normals and tangents only."""
    source, kept, filtered = asset
    compression = GlbCompression.for_asset(kept, "meshopt")
    static = {m.kind for m in compression.moved if m.data is not None}
    assert static == {"uv", "copy", "indices"}
    assert {m.kind for m in compression.moved if m.data is None} == {"position", "normal", "tangent"}
    assert compression.nbytes > sum(len(m.data) for m in compression.moved if m.data is not None)
    one, other = (
        kept.write(filtered, compression),
        kept.write(filtered + 0.05 * np.sin(3 * filtered), compression),
    )
    (a, bin_a), (b, bin_b) = chunks(one), chunks(other)
    for m in compression.moved:
        view = a["accessors"][m.index]["bufferView"]
        same = view_bytes(a, bin_a, view) == view_bytes(b, bin_b, view)
        assert same == (m.data is not None), m


def test_uvs_outside_the_unit_square_stay_float(tmp_path):
    source = bytearray(textured_glb())
    doc, _ = chunks(bytes(source))
    uv = doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"]
    json_length = int.from_bytes(source[12:16], "little")
    start = 28 + json_length + doc["bufferViews"][doc["accessors"][uv]["bufferView"]]["byteOffset"]
    values = np.frombuffer(source, "<f4", 2 * doc["accessors"][uv]["count"], start).copy()
    values[0] = 1.25  # a tiling UV
    source[start : start + values.nbytes] = values.tobytes()
    source = bytes(source)
    mesh = ss.load_mesh(source, format="glb")
    kept = GlbAsset(source, mesh.vertices, mesh.faces)
    out = kept.write(mesh.vertices * 1.01, GlbCompression.for_asset(kept, "quantize"))
    after, binary = chunks(out)
    other = doc["meshes"][0]["primitives"][1]["attributes"]["TEXCOORD_0"]
    assert (
        after["accessors"][uv]["componentType"] == 5126 and after["accessors"][other]["componentType"] == 5123
    )
    assert np.array_equal(accessor(after, binary, uv).ravel(), values)
    assert_valid(tmp_path, out, "tiling")


@pytest.mark.parametrize("compress", COMPRESSED)
def test_a_skinned_morphed_mesh_keeps_float_positions_and_says_so(compress, tmp_path):
    """Quantised positions need their dequantisation in the node transform, which glTF ignores
    for a skinned mesh (and a morph target's displacements are in the positions' units): the
    positions stay float32, exactly as the uncompressed writer has them, and a note says why;
    the skin, the targets and the nodes are as they were, the indices quantised."""
    source = skinned_morphed_glb()
    mesh = ss.load_mesh(source, format="glb")
    kept = GlbAsset(source, mesh.vertices, mesh.faces)
    dec = ss.decompose(mesh, method="m3", steps=6)
    filtered = dec.synthesize(np.linspace(0.0, 2.5, dec.n_bands))
    compression = GlbCompression.for_asset(kept, compress)
    assert (
        len(compression.notes) == 1
        and "mesh 0: positions kept float32 (it is skinned" in compression.notes[0]
    )
    out = kept.write(filtered, compression)
    plain, plain_bin = chunks(kept.write(filtered))
    before, bin_before = chunks(source)
    after, bin_after = chunks(out)
    for key in ("nodes", "skins", "scenes"):
        assert after[key] == before[key], key
    assert after["meshes"] == before["meshes"]
    primitive = before["meshes"][0]["primitives"][0]
    position = primitive["attributes"]["POSITION"]
    assert after["accessors"][position] == {
        **plain["accessors"][position],
        "bufferView": after["accessors"][position]["bufferView"],
    }
    assert np.array_equal(raw_accessor(after, bin_after, position), raw_accessor(plain, plain_bin, position))
    for index in [
        *primitive["attributes"].values(),
        *primitive["targets"][0].values(),
        before["skins"][0]["inverseBindMatrices"],
    ]:
        if index == position:
            continue
        assert (
            raw_accessor(after, bin_after, index).tobytes()
            == raw_accessor(before, bin_before, index).tobytes()
        )
    assert after["accessors"][primitive["indices"]]["componentType"] == 5123
    assert np.array_equal(
        canonical_triangles(raw_accessor(after, bin_after, primitive["indices"]).ravel()),
        canonical_triangles(raw_accessor(before, bin_before, primitive["indices"]).ravel()),
    )
    assert ("KHR_mesh_quantization" in after.get("extensionsUsed", [])) is False  # nothing needs it
    assert_valid(tmp_path, out, f"rigged-{compress}")


def shared_mesh_glb() -> bytes:
    """One mesh (a bumpy ball) drawn by two nodes: a root, rotated and scaled, with a child node
    of its own (a camera), and a second root, translated."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2)
    V = (sphere.vertices * (1 + 0.1 * np.sin(3 * sphere.vertices[:, [0]]))).astype("<f4")
    buffers = GlbBuffers()
    primitive = {
        "attributes": {"POSITION": buffers.add(V, "VEC3", 5126, 34962, bounds=True)},
        "indices": buffers.add(np.asarray(sphere.faces, "<u4").ravel(), "SCALAR", 5125, 34963),
    }
    return buffers.glb(
        {
            "asset": {"version": "2.0"},
            "scene": 0,
            "scenes": [{"nodes": [0, 2]}],
            "nodes": [
                {
                    "name": "a",
                    "mesh": 0,
                    "children": [1],
                    "rotation": [0.0, 0.0, 0.3826834, 0.9238795],
                    "scale": [3, 3, 3],
                },
                {"name": "a's child", "translation": [0.0, 0.0, 1.0], "camera": 0},
                {"name": "b", "mesh": 0, "translation": [5.0, 0.0, 0.0]},
            ],
            "meshes": [{"primitives": [primitive]}],
            "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01}}],
        }
    )


@pytest.mark.parametrize("compress", COMPRESSED)
def test_a_mesh_drawn_by_several_nodes_is_quantised_under_each(compress, tmp_path):
    """Each node that draws the mesh gets a child holding the grid's transform: both placements
    come out where the uncompressed writer puts them, the first node's own child (and its
    transform) unchanged."""
    source = shared_mesh_glb()
    mesh = ss.load_mesh(source, format="glb")
    kept = GlbAsset(source, mesh.vertices, mesh.faces)
    filtered = mesh.vertices * 1.1 + 0.05 * np.sin(mesh.vertices)
    out = kept.write(filtered, GlbCompression.for_asset(kept, compress))
    plain, plain_bin = chunks(kept.write(filtered))
    after, binary = chunks(out)
    assert [n.get("name") for n in after["nodes"]] == [
        "a",
        "a's child",
        "b",
        "a (dequantised)",
        "b (dequantised)",
    ]
    assert after["nodes"][0]["children"] == [1, 3] and after["nodes"][2]["children"] == [4]
    assert after["nodes"][1] == chunks(source)[0]["nodes"][1]
    assert len(mesh_placements(after, 0)) == 2
    for placement in (0, 1):
        want = world_positions(plain, plain_bin, 0, 0, placement)
        side = np.ptp(want, axis=0).max()
        assert np.abs(world_positions(after, binary, 0, 0, placement) - want).max() <= side / 65535
    assert_valid(tmp_path, out, f"shared-{compress}")


@pytest.mark.parametrize("compress", COMPRESSED)
def test_an_upload_as_it_is_is_compressed(compress, tmp_path):
    source = textured_glb()
    out, notes = compress_glb(source, compress)
    assert notes == []
    before, bin_before = chunks(source)
    after, bin_after = chunks(out)
    for p in range(len(before["meshes"][0]["primitives"])):
        want = world_positions(before, bin_before, 0, p)
        side = np.ptp(want, axis=0).max()
        assert np.abs(world_positions(after, bin_after, 0, p) - want).max() <= side / 65535
    assert image_bytes(after, bin_after) == image_bytes(before, bin_before)
    assert_valid(tmp_path, out, f"upload-{compress}")


def test_an_unknown_compression_is_refused(asset):
    _, kept, _ = asset
    with pytest.raises(ss.ParameterError, match="quantize or meshopt"):
        GlbCompression.for_asset(kept, "draco")
