"""Assets kept whole (shapespectra.assets): a textured GLB filtered and written back in its own layout."""

from __future__ import annotations

import io
import json
import struct

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.assets import AssetError
from shapespectra.formats.gltf.keeping import GlbAsset
from tests.gltf_decode import chunks
from tests.gltf_decode import raw_accessor as accessor
from tests.gltf_validator import validate_glb
from tests.samples import skinned_morphed_glb, textured_glb


@pytest.fixture(scope="module")
def asset():
    source = textured_glb()
    mesh = ss.load_mesh(source, format="glb")
    dec = ss.decompose(mesh, method="m3", steps=6)
    return source, mesh, dec


def test_the_input_is_read_as_one_closed_shape(asset):
    source, mesh, _ = asset
    assert mesh.components == 1 and mesh.report["merged_vertices"] > 0
    assert len(mesh.vertices) == 162  # the icosphere's vertices, every seam merged


def test_with_every_gain_at_1_the_asset_comes_back(asset, tmp_path):
    source, mesh, dec = asset
    kept = GlbAsset(source, mesh.vertices, mesh.faces)
    assert kept.notes == []  # every vertex of the file found its cleaned vertex
    out = kept.write(dec.synthesize(np.ones(dec.n_bands)))
    before, bin_before = chunks(source)
    after, bin_after = chunks(out)
    box = np.ptp(mesh.vertices, axis=0).max()
    for primitive in before["meshes"][0]["primitives"]:
        position = primitive["attributes"]["POSITION"]
        np.testing.assert_allclose(
            accessor(after, bin_after, position), accessor(before, bin_before, position), atol=1e-6 * box
        )
    path = tmp_path / "allpass.glb"
    path.write_bytes(out)
    assert validate_glb([path])[0]["errors"] == 0


def test_a_filtered_asset_keeps_everything_but_positions_and_normals(asset, tmp_path):
    source, mesh, dec = asset
    gains = np.linspace(0.0, 2.5, dec.n_bands)
    filtered = dec.synthesize(gains)
    out = GlbAsset(source, mesh.vertices, mesh.faces).write(filtered)
    before, bin_before = chunks(source)
    after, bin_after = chunks(out)
    rewritten = set()
    for primitive in before["meshes"][0]["primitives"]:
        rewritten |= {
            primitive["attributes"][name]
            for name in ("POSITION", "NORMAL", "TANGENT")
            if name in primitive["attributes"]
        }
    # the JSON: the same but for the positions' bounds
    for index in rewritten:
        for key in ("min", "max"):
            after["accessors"][index].pop(key, None)
            before["accessors"][index].pop(key, None)
    assert after == before
    # the binary: every byte outside the rewritten accessors as it was (UVs, colours, indices, the PNG)
    mask = np.ones(len(bin_before), bool)
    for index in rewritten:
        view = before["bufferViews"][before["accessors"][index]["bufferView"]]
        mask[view["byteOffset"] : view["byteOffset"] + view["byteLength"]] = False
    assert len(bin_after) == len(bin_before)
    assert np.array_equal(np.frombuffer(bin_after, np.uint8)[mask], np.frombuffer(bin_before, np.uint8)[mask])
    # seams: the split vertices of one point get one position, bit for bit
    split = before["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
    old_positions, new_positions = accessor(before, bin_before, split), accessor(after, bin_after, split)
    _, point = np.unique(old_positions, axis=0, return_inverse=True)
    assert point.max() + 1 < len(old_positions)  # there are seams
    for p in range(point.max() + 1):
        assert len(np.unique(new_positions[point.ravel() == p], axis=0)) == 1
    # positions moved, in each node's local space: read back as one shape, the file is the filtered mesh
    again = ss.load_mesh(out, format="glb")
    assert len(again.vertices) == len(mesh.vertices)  # the seams stayed closed: they merge again
    box = np.ptp(filtered, axis=0).max()
    assert np.abs(again.vertices - filtered).max() < 1e-5 * box
    assert np.abs(again.vertices - mesh.vertices).max() > 1e-3 * box
    # normals: unit length, pointing outwards like the ball's
    for primitive in after["meshes"][0]["primitives"]:
        normals = accessor(after, bin_after, primitive["attributes"]["NORMAL"])
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-5)
        positions = accessor(after, bin_after, primitive["attributes"]["POSITION"])
        assert np.mean(np.einsum("ij,ij->i", normals, positions - positions.mean(axis=0)) > 0) > 0.9
    # tangents: recomputed, unit, orthogonal to the new normals, along the UVs' u direction
    welded = after["meshes"][0]["primitives"][1]["attributes"]
    tangents = np.frombuffer(
        bin_after,
        "<f4",
        4 * after["accessors"][welded["TANGENT"]]["count"],
        after["bufferViews"][after["accessors"][welded["TANGENT"]]["bufferView"]]["byteOffset"],
    ).reshape(-1, 4)
    normals = accessor(after, bin_after, welded["NORMAL"])
    np.testing.assert_allclose(np.linalg.norm(tangents[:, :3], axis=1), 1, atol=1e-5)
    assert np.abs(np.einsum("ij,ij->i", tangents[:, :3], normals)).max() < 1e-5
    assert set(np.unique(tangents[:, 3])) <= {-1.0, 1.0}
    positions = accessor(after, bin_after, welded["POSITION"]).astype(np.float64)
    uv = accessor(after, bin_after, welded["TEXCOORD_0"]).astype(np.float64)
    faces = accessor(after, bin_after, before["meshes"][0]["primitives"][1]["indices"]).reshape(-1, 3)
    e1, e2 = positions[faces[:, 1]] - positions[faces[:, 0]], positions[faces[:, 2]] - positions[faces[:, 0]]
    d1, d2 = uv[faces[:, 1]] - uv[faces[:, 0]], uv[faces[:, 2]] - uv[faces[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    dp_du = (e1 * d2[:, [1]] - e2 * d1[:, [1]]) / det[:, None]
    dp_du /= np.linalg.norm(dp_du, axis=1, keepdims=True)
    mean_tangent = tangents[faces, :3].mean(axis=1)
    assert np.median(np.einsum("ij,ij->i", mean_tangent, dp_du)) > 0.9
    path = tmp_path / "filtered.glb"
    path.write_bytes(out)
    report = validate_glb([path])[0]
    assert report["errors"] == 0 and report["warnings"] == 0, report


def test_a_skinned_and_morphed_mesh_keeps_its_rig_and_targets_and_filters_its_bind_pose(tmp_path):
    """The skin (joints, weights, inverse bind matrices) and the morph target come back byte for
    byte; the positions written are the filtered bind pose (the POSITION attribute, not a posed
    or morphed shape)."""
    source = skinned_morphed_glb()
    mesh = ss.load_mesh(source, format="glb")
    before, bin_before = chunks(source)
    primitive = before["meshes"][0]["primitives"][0]
    bind_pose = accessor(before, bin_before, primitive["attributes"]["POSITION"])
    assert np.abs(mesh.vertices - bind_pose).max() == 0  # read as the bind pose, unmorphed
    dec = ss.decompose(mesh, method="m3", steps=6)
    kept = GlbAsset(source, mesh.vertices, mesh.faces)
    assert kept.notes == []
    filtered = dec.synthesize(np.linspace(0.0, 2.5, dec.n_bands))
    out = kept.write(filtered)
    after, bin_after = chunks(out)
    position = primitive["attributes"]["POSITION"]
    for key in ("min", "max"):
        after["accessors"][position].pop(key)
        before["accessors"][position].pop(key)
    assert after == before  # skins, nodes, mesh weights, targets: the same JSON
    view = before["bufferViews"][before["accessors"][position]["bufferView"]]
    mask = np.ones(len(bin_before), bool)
    mask[view["byteOffset"] : view["byteOffset"] + view["byteLength"]] = False
    assert np.array_equal(np.frombuffer(bin_after, np.uint8)[mask], np.frombuffer(bin_before, np.uint8)[mask])
    written = accessor(after, bin_after, position)
    box = np.ptp(filtered, axis=0).max()
    assert np.abs(written - filtered).max() < 1e-6 * box
    assert np.abs(written - bind_pose).max() > 1e-3 * box
    allpass = accessor(*chunks(kept.write(dec.synthesize(np.ones(dec.n_bands)))), position)
    assert np.abs(allpass - bind_pose).max() < 1e-6 * box
    path = tmp_path / "rigged.glb"
    path.write_bytes(out)
    report = validate_glb([path])[0]
    assert report["errors"] == 0 and report["warnings"] == 0, report


def test_a_compressed_asset_is_refused_clearly(asset):
    source, mesh, _ = asset
    gltf, binary = chunks(source)
    gltf["extensionsUsed"] = ["KHR_mesh_quantization"]
    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    glb = struct.pack("<III", 0x46546C67, 2, 28 + len(text) + len(binary))
    glb += (
        struct.pack("<II", len(text), 0x4E4F534A)
        + text
        + struct.pack("<II", len(binary), 0x004E4942)
        + binary
    )
    with pytest.raises(AssetError, match="KHR_mesh_quantization"):
        GlbAsset(glb, mesh.vertices, mesh.faces)


def test_an_obj_keeps_its_uvs_materials_and_face_layout():
    from shapespectra.formats.obj import ObjAsset
    from tests.samples import textured_obj

    source, _, _ = textured_obj()
    mesh = ss.load_mesh(source, format="obj")
    dec = ss.decompose(mesh, method="m3", steps=6)
    filtered = dec.synthesize(np.linspace(0.0, 2.5, dec.n_bands))
    kept = ObjAsset(source, mesh.vertices, mesh.faces)
    assert kept.notes == []
    out = kept.write(filtered)
    before, after = source.splitlines(), out.splitlines()
    assert len(before) == len(after)
    for old, new in zip(before, after, strict=True):
        kind = old.split()[0]
        if kind in (b"v", b"vn"):
            assert new.split()[0] == kind
        else:
            assert new == old  # vt, f, usemtl, mtllib, comments: byte for byte
    again = ss.load_mesh(out, format="obj")
    assert len(again.vertices) == len(mesh.vertices)
    assert np.abs(again.vertices - filtered).max() < 1e-6 * np.ptp(filtered)
    normals = np.array([[float(w) for w in line.split()[1:]] for line in after if line.startswith(b"vn ")])
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-6)
    # every gain at 1: the input, to the digits the file had
    allpass = ObjAsset(source, mesh.vertices, mesh.faces).write(dec.synthesize(np.ones(dec.n_bands)))
    np.testing.assert_allclose(
        ss.load_mesh(allpass, format="obj").vertices, mesh.vertices, atol=1e-6 * np.ptp(mesh.vertices)
    )


@pytest.mark.parametrize("binary", [True, False])
def test_a_ply_keeps_its_colours_and_other_properties(binary):
    from shapespectra.formats.ply import PlyAsset
    from tests.samples import coloured_ply

    source = coloured_ply(binary)
    mesh = ss.load_mesh(source, format="ply")
    dec = ss.decompose(mesh, method="m3", steps=6)
    filtered = dec.synthesize(np.linspace(0.0, 2.5, dec.n_bands))
    out = PlyAsset(source, mesh.vertices, mesh.faces).write(filtered)
    header_end = source.index(b"end_header\n") + len(b"end_header\n")
    assert out[:header_end] == source[:header_end]
    n = len(mesh.vertices)
    if binary:
        dtype = np.dtype(
            [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1"), ("q", "<f4")]
        )
        old = np.frombuffer(source, dtype, n, header_end)
        new = np.frombuffer(out, dtype, n, header_end)
        for name in ("r", "g", "b", "q"):
            assert np.array_equal(old[name], new[name])
        assert (
            out[header_end + n * dtype.itemsize :] == source[header_end + n * dtype.itemsize :]
        )  # the faces
    else:
        old_rows, new_rows = source[header_end:].splitlines(), out[header_end:].splitlines()
        for a, b in zip(old_rows[:n], new_rows[:n], strict=True):
            assert a.split()[3:] == b.split()[3:]
        assert old_rows[n:] == new_rows[n:]
    again = ss.load_mesh(out, format="ply")
    assert np.abs(again.vertices - filtered).max() < 1e-6 * np.ptp(filtered)


def kept_files() -> dict[str, tuple[bytes, str]]:
    """A kept file of every writer, and an OBJ padded with comments (a few lines of geometry in
    megabytes of text, which a writer that kept the file's lines held many times over)."""
    import io
    import zipfile

    from tests.samples import coloured_ply, textured_obj

    obj, mtl, png = textured_obj()
    zipped = io.BytesIO()
    with zipfile.ZipFile(zipped, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("a.obj", obj)
        archive.writestr("a.mtl", mtl)
        archive.writestr("a.png", png)
    return {
        "glb": (textured_glb(), "glb"),
        "obj": (obj, "obj"),
        "obj-padded": (obj + b"# a comment of a padded file\n" * 200_000, "obj"),
        "zip": (zipped.getvalue(), "zip"),
        "ply-binary": (coloured_ply(True), "ply"),
        "ply-ascii": (coloured_ply(False), "ply"),
    }


@pytest.mark.parametrize("kind", list(kept_files()))
def test_a_writer_made_from_its_plan_counts_what_it_holds(kind):
    """What the re-filter cache counts of a kept file (``nbytes``) is what it holds: the file and
    the plan it keeps a reference to, and what it allocates, measured by tracemalloc."""
    import tracemalloc

    source, fmt = kept_files()[kind]
    mesh = ss.load_mesh(source, fmt)
    entry, plan, _ = ss.formats.examine(io.BytesIO(source), mesh.report, mesh.vertices, mesh.faces)
    assert entry["kept"], entry
    plan = plan.to_bytes()
    tracemalloc.start()
    writer = ss.formats.asset_from_plan(source, plan, mesh.faces)
    allocated = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    held = allocated + len(source) + len(plan)
    assert 0.85 * held - 8192 <= writer.nbytes <= 1.2 * held + 8192, (
        writer.nbytes,
        held,
    )  # (a few KB of header objects aside)
    # and it writes what a writer that read the file writes
    filtered = mesh.vertices * 1.01
    assert writer.write(filtered) == ss.formats.KEEPERS[fmt].asset(source, mesh.vertices, mesh.faces).write(
        filtered
    )
