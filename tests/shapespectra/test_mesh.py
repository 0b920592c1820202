"""Mesh intake: formats, cleaning, hashing, and every rejection with its message."""

import base64
import json
import struct

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.intake import geometry_hash, read_arrays
from tests.conftest import COW, DATA, REAL_MESHES
from tests.samples import TETRA_F, TETRA_V, gltf_with_buffer_uri


def obj(text: str) -> bytes:
    return text.encode()


def test_reads_every_format_to_the_same_geometry(cow, tmp_path):
    source = trimesh.Trimesh(cow.vertices, cow.faces, process=False)
    hashes = {}
    for fmt in ("obj", "ply", "stl", "off", "glb"):
        data = source.export(file_type=fmt)
        data = data.encode() if isinstance(data, str) else data
        mesh = ss.load_mesh(data, format=fmt)
        assert mesh.faces.shape == cow.faces.shape, fmt
        assert mesh.vertices.shape == cow.vertices.shape, fmt
        hashes[fmt] = mesh.hash
    # text keeps every digit, and the vertex order: the same mesh, the same id; trimesh writes
    # PLY and GLB positions as float32, which are other positions (0.24e-6 off), and another id
    assert hashes["obj"] == hashes["off"] == cow.hash
    assert hashes["ply"] == hashes["glb"] != cow.hash


def test_format_is_sniffed_from_bytes_and_suffix(cow, tmp_path):
    assert ss.load_mesh(COW.read_bytes()).hash == cow.hash
    off = ss.load_mesh(DATA / "bob.off")
    assert off.report["format"] == "off" and len(off.vertices) == 5344
    glb = trimesh.Trimesh(cow.vertices, cow.faces, process=False).export(file_type="glb")
    assert ss.load_mesh(glb).report["format"] == "glb"


def test_tabs_and_crlf_in_obj():
    text = (TETRA_V + TETRA_F).replace(" ", "\t").replace("\n", "\r\n")
    mesh = ss.load_mesh(obj(text), format="obj")
    assert mesh.faces.shape == (4, 3)
    assert mesh.hash == ss.load_mesh(obj(TETRA_V + TETRA_F), format="obj").hash


def test_quads_and_ngons_are_triangulated():
    text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 1\nf 1 2 3 4\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n"
    mesh = ss.load_mesh(obj(text), format="obj")
    assert mesh.faces.shape == (6, 3)
    assert mesh.area == pytest.approx(1 + 4 * 0.5 * np.sqrt(1 + 0.25), rel=1e-12)


def seamed_obj() -> tuple[bytes, int]:
    """The cow with a UV seam as exporters of split vertices write it: faces on one side of
    x = 0 use their own copies of the seam vertices (v lines of their own, at the same places)."""
    cow = trimesh.load(COW, process=False)
    V, F = np.asarray(cow.vertices), np.asarray(cow.faces)
    left = V[F].mean(axis=1)[:, 0] < np.median(V[:, 0])
    seam = np.intersect1d(np.unique(F[left]), np.unique(F[~left]))
    copy = np.full(len(V), -1)
    copy[seam] = len(V) + np.arange(len(seam))
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in np.vstack([V, V[seam]])]
    lines += [f"vt {i / len(V):.6f} 0" for i in range(len(V))]
    lines += [f"vt {i / len(V):.6f} 1" for i in range(len(V))]
    for face, is_left in zip(F, left, strict=True):
        # the right half takes the seam's copies and the second row of texture coordinates
        corners = face if is_left else np.where(copy[face] >= 0, copy[face], face)
        uv = face + 1 + (0 if is_left else len(V))
        lines.append("f " + " ".join(f"{v + 1}/{t}" for v, t in zip(corners, uv, strict=True)))
    return ("\n".join(lines) + "\n").encode(), len(seam)


def test_texture_seams_are_merged_and_stay_closed_after_exaggeration(tmp_path):
    data, seam_vertices = seamed_obj()
    raw = ss.intake.read_raw(data, "obj")
    assert len(raw.vertices) == 2903 + seam_vertices  # the file splits the seam
    mesh = ss.load_mesh(data, format="obj")
    assert len(mesh.vertices) == 2903
    assert mesh.report["merged_vertices"] == seam_vertices > 0
    dec = ss.decompose(mesh, method="m1", steps=9, bands=4)
    out = trimesh.Trimesh(dec.synthesize([1.0, 3.0, 3.0, 1.0]), dec.faces, process=False)
    assert out.is_watertight
    assert np.abs(out.vertices - mesh.vertices).max() > 1e-3 * np.ptp(mesh.vertices)


def test_cleaning_report_counts_what_was_removed():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [5, 5, 5], [1, 0, 0], [2, 0, 0]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 5, 6], [3, 3, 2]])
    mesh = ss.clean_mesh(V, F)
    r = mesh.report
    assert r["merged_vertices"] == 1  # vertex 5 duplicates vertex 1
    assert r["degenerate_faces_removed"] == 2  # (0, 5->1, 6) is collinear; (3, 3, 2) repeats a vertex
    assert r["duplicate_faces_removed"] == 1
    assert r["unreferenced_vertices_removed"] == 2  # vertex 4 and vertex 6
    assert mesh.faces.shape == (4, 3) and mesh.vertices.shape == (4, 3)
    assert r["components"] == 1


def test_inconsistent_winding_is_reoriented():
    flipped = TETRA_F.replace("f 1 2 4", "f 1 4 2")
    mesh = ss.load_mesh(obj(TETRA_V + flipped), format="obj")
    assert mesh.report["faces_reoriented"] >= 1
    assert trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).is_winding_consistent


@pytest.mark.parametrize(
    "data, fmt, message",
    [
        (b"", "obj", "empty"),
        (obj(TETRA_V), "obj", "no faces"),
        (
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            b"end_header\n0 0 0\n1 0 0\n0 1 0\n",
            "ply",
            "no faces",
        ),
        (obj(TETRA_V.replace("v 0 0 1", "v 0 nan 1") + TETRA_F), "obj", "NaN or infinite"),
        (obj(TETRA_V.replace("v 0 0 1", "v 0 inf 1") + TETRA_F), "obj", "NaN or infinite"),
        (
            b"OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 9\n",
            "off",
            "must lie in",
        ),
        (obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), "obj", "at least 4"),
        (obj("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 1 2 3\nf 2 3 4\n"), "obj", "zero area"),
        (b"\x00\x01garbage" * 10, "ply", "not a PLY file"),
        (
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\n"
            b"property float y\nproperty float z\nend_header\n",
            "ply",
            "declares 1,000,000,000,000 vertices",
        ),
        (b"solid x\nendsolid x\n", "stl", "no faces"),
        (obj(TETRA_V + TETRA_F), "xyz", "unknown mesh format"),
    ],
    ids=[
        "empty",
        "point-cloud-obj",
        "point-cloud-ply",
        "nan",
        "inf",
        "index-out-of-range",
        "three-vertices",
        "only-zero-area",
        "random-bytes",
        "huge-ply-header",
        "empty-stl",
        "unknown-format",
    ],
)
def test_rejections_have_actionable_messages(data, fmt, message):
    with pytest.raises(ss.MeshError, match=message):
        ss.load_mesh(data, format=fmt)


def test_negative_indices_and_non_finite_arrays_are_refused():
    V = np.eye(4, 3)
    with pytest.raises(ss.MeshError, match="face indices must lie in"):
        ss.clean_mesh(V, [[0, 1, -1], [0, 1, 2]])
    with pytest.raises(ss.MeshError, match=r"\(n, 3\)"):
        ss.clean_mesh(np.zeros((4, 2)), [[0, 1, 2]])


def test_vertex_limit(cow):
    data = COW.read_bytes()
    with pytest.raises(ss.MeshError, match="more than the limit of 2,000"):
        ss.load_mesh(data, format="obj", max_vertices=2000)
    with pytest.raises(ss.MeshError, match="5,804 faces, more than 4 x the vertex limit of 1,000"):
        ss.load_mesh(data, format="obj", max_vertices=1000)  # counted before the file is parsed
    assert len(ss.load_mesh(data, format="obj", max_vertices=2903).vertices) == 2903


@pytest.mark.parametrize(
    "uri", ["../../etc/passwd", "/etc/passwd", "file:///etc/passwd", "http://127.0.0.1:9/x.bin"]
)
def test_gltf_external_buffers_are_refused(uri):
    with pytest.raises(ss.MeshError, match="external resource"):
        ss.load_mesh(gltf_with_buffer_uri(uri), format="gltf")


def test_gltf_with_embedded_buffer_is_read():
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype="<f4")
    indices = np.array([0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2], dtype="<u4")
    blob = positions.tobytes() + indices.tobytes()
    doc = json.loads(
        gltf_with_buffer_uri("data:application/octet-stream;base64," + base64.b64encode(blob).decode())
    )
    doc["buffers"][0]["byteLength"] = len(blob)
    doc["bufferViews"].append({"buffer": 0, "byteOffset": positions.nbytes, "byteLength": indices.nbytes})
    doc["accessors"].append({"bufferView": 1, "componentType": 5125, "count": 12, "type": "SCALAR"})
    doc["meshes"][0]["primitives"][0]["indices"] = 1
    mesh = ss.load_mesh(json.dumps(doc).encode(), format="gltf")
    assert mesh.faces.shape == (4, 3)


def test_truncated_binary_stl_is_refused(cow):
    data = trimesh.Trimesh(cow.vertices, cow.faces, process=False).export(file_type="stl")
    assert struct.unpack("<I", data[80:84])[0] == len(cow.faces)
    with pytest.raises(ss.MeshError):
        ss.load_mesh(data[: len(data) // 2], format="stl")


def test_truncated_ascii_files_are_refused(cow):
    source = trimesh.Trimesh(cow.vertices, cow.faces, process=False)
    for fmt, kwargs in (("ply", {"encoding": "ascii"}), ("off", {})):
        data = source.export(file_type=fmt, **kwargs)
        data = data.encode() if isinstance(data, str) else data
        for kept in (0.5, 0.9):  # cut in the vertices (the reader fails) and in the faces
            with pytest.raises(
                ss.MeshError, match="truncated.*header declares 2,903 vertices and 5,804 faces"
            ):
                ss.load_mesh(data[: int(len(data) * kept)], format=fmt)


def test_huge_coordinates_and_broken_gltf_json_are_refused():
    huge = TETRA_V.replace("v 1 0 0", "v 1e200 0 0") + TETRA_F
    with pytest.raises(ss.MeshError, match="too large to compute with"):
        ss.load_mesh(obj(huge), format="obj")
    lopsided = TETRA_V.replace("v 1 0 0", "v 1e80 0 0") + TETRA_F
    with pytest.raises(ss.MeshError, match="once the 2 vertices closer than 1e-10 of the mesh's size"):
        ss.load_mesh(obj(lopsided), format="obj")
    with pytest.raises(ss.MeshError, match="JSON does not parse"):
        ss.load_mesh(b'{"asset":', format="gltf")
    with pytest.raises(ss.MeshError, match="nests deeper than a reader can follow"):
        ss.load_mesh(b'{"asset": ' + b"[" * 5000 + b"]" * 5000 + b"}", format="gltf")


@pytest.mark.parametrize("scale, offset", [(1e20, 0.0), (1e-20, 0.0), (1.0, 1e12), (1e25, 1e27)])
def test_units_and_offsets_change_nothing_but_the_coordinates(cow, scale, offset):
    """Merging, dropping and hashing work in the mesh's own size: the cow scaled by 1e20 or moved
    by 1e12 keeps every vertex and face, and its flows give the same shape, scaled and moved."""
    V = scale * cow.vertices + offset
    mesh = ss.clean_mesh(V, cow.faces)
    assert mesh.vertices.shape == cow.vertices.shape and mesh.report["merged_vertices"] == 0
    np.testing.assert_array_equal(mesh.faces, cow.faces)
    gains = [0.0, 2.0, 1.0]
    expected = scale * ss.decompose(cow, method="m1", steps=4).synthesize(gains) + offset
    got = ss.decompose(mesh, method="m1", steps=4).synthesize(gains)
    assert np.abs(got - expected).max() < 1e-6 * scale * np.ptp(cow.vertices) + 1e-12 * abs(offset)


def test_non_utf8_comments_and_tiny_meshes_are_read():
    latin1 = b"# Cr\xe9\xe9 par un scanner\n" + COW.read_bytes()
    assert len(ss.load_mesh(latin1, format="obj").vertices) == 2903
    sphere = trimesh.creation.icosphere(subdivisions=2)
    for scale in (1e-8, 1e6):  # merging is relative to the mesh's size
        mesh = ss.clean_mesh(sphere.vertices * scale, sphere.faces)
        assert len(mesh.vertices) == 162 and mesh.report["merged_vertices"] == 0


@pytest.mark.parametrize("fmt", ["ply", "stl", "glb", "obj"])
def test_paths_file_objects_and_bytes_read_alike(cow, tmp_path, fmt):
    path = tmp_path / f"cow.{fmt}"
    ss.write_mesh(path, cow.vertices, cow.faces)
    from_path = ss.load_mesh(path)
    with path.open("rb") as stream:
        stream.read(7)  # a file object is read from its start wherever it stands
        from_stream = ss.load_mesh(stream)
    from_bytes = ss.load_mesh(path.read_bytes())
    assert from_path.hash == from_stream.hash == from_bytes.hash
    assert from_path.report["format"] == fmt


def test_binary_ply_is_read_without_a_copy_of_the_file(cow, tmp_path):
    import tracemalloc

    V, F = cow.vertices, cow.faces
    for _ in range(2):
        V, F = trimesh.remesh.subdivide(V, F)
    path = tmp_path / "big.ply"
    ss.write_mesh(path, V, F)
    size = path.stat().st_size

    def peak(read) -> int:
        tracemalloc.start()
        try:
            read()
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    streamed = peak(lambda: read_arrays(path))
    whole = peak(lambda: read_arrays(path.read_bytes(), "ply"))
    assert whole - streamed > 0.9 * size, (streamed, whole, size)


def test_the_vertex_limit_counts_merged_vertices_of_a_triangle_soup(cow):
    data = trimesh.Trimesh(cow.vertices, cow.faces, process=False).export(file_type="stl")
    assert len(ss.load_mesh(data, format="stl", max_vertices=2903).vertices) == 2903
    with pytest.raises(ss.MeshError, match="more than the limit of 2,902"):
        ss.load_mesh(data, format="stl", max_vertices=2902)
    with pytest.raises(ss.MeshError, match="even before merging"):
        ss.load_mesh(data, format="stl", max_vertices=1000)


def test_truncated_binary_ply_is_refused(cow):
    data = trimesh.Trimesh(cow.vertices, cow.faces, process=False).export(file_type="ply")
    assert b"format binary" in data[:200]
    with pytest.raises(ss.MeshError):
        ss.load_mesh(data[: len(data) - 100], format="ply")


def test_components_are_counted_by_shared_edges(cow):
    import igl

    bob = ss.load_mesh(DATA / "bob.off")
    # two triangles that share only a vertex are two patches (as libigl's bfs_orient counts them)
    bowtie = np.array([[20, 0, 0], [21, 0, 0], [20, 1, 0], [19, 0, 0], [20, -1, 0]], float)
    V = np.vstack([cow.vertices, bob.vertices + 10.0, bowtie])
    start = len(cow.vertices) + len(bob.vertices)
    F = np.vstack([cow.faces, bob.faces + len(cow.vertices), [[0, 1, 2], [0, 3, 4]] + np.int64(start)])
    mesh = ss.clean_mesh(V, F)
    _, component = igl.bfs_orient(mesh.faces)
    assert mesh.components == int(component.max()) + 1 == 4
    assert mesh.report["faces_reoriented"] == 0


def test_glb_scenes_are_flattened_with_their_transforms(cow):
    bob = ss.load_mesh(DATA / "bob.off")
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.Trimesh(cow.vertices, cow.faces, process=False), geom_name="cow")
    shift = np.eye(4)
    shift[:3, 3] = [100.0, 0.0, 0.0]
    scene.add_geometry(
        trimesh.Trimesh(bob.vertices, bob.faces, process=False), geom_name="bob", transform=shift
    )
    mesh = ss.load_mesh(scene.export(file_type="glb"), format="glb")
    assert len(mesh.vertices) == len(cow.vertices) + len(bob.vertices)
    assert mesh.components == 2
    assert mesh.vertices[:, 0].max() == pytest.approx(bob.vertices[:, 0].max() + 100.0, rel=1e-6)
    # one geometry moved by its node: the transform is applied too
    moved = trimesh.Scene()
    moved.add_geometry(trimesh.Trimesh(cow.vertices, cow.faces, process=False), transform=shift)
    placed = ss.load_mesh(moved.export(file_type="glb"), format="glb")
    np.testing.assert_allclose(placed.bbox[0], np.array(cow.bbox[0]) + [100, 0, 0], rtol=1e-6)
    # ... and one moved by its parent node
    nested = trimesh.Scene()
    nested.graph.update(frame_from=nested.graph.base_frame, frame_to="parent", matrix=shift)
    nested.add_geometry(trimesh.Trimesh(cow.vertices, cow.faces, process=False), parent_node_name="parent")
    inherited = ss.load_mesh(nested.export(file_type="glb"), format="glb")
    np.testing.assert_allclose(inherited.bbox[0], np.array(cow.bbox[0]) + [100, 0, 0], rtol=1e-6)


@pytest.mark.parametrize("path", REAL_MESHES, ids=lambda p: p.name)
def test_a_mesh_keeps_its_id_through_a_file_that_holds_its_positions(path):
    """The id names the positions exactly: a file that holds them (float64 text written with
    every digit, a float32 file of float32 positions) reads back to the same id; a float32 copy of
    float64 positions is other data, and another id."""
    mesh = ss.load_mesh(path)
    again = ss.load_mesh(ss.export_mesh(mesh.vertices, mesh.faces, "obj"), format="obj")
    np.testing.assert_array_equal(again.vertices, mesh.vertices)
    assert again.hash == mesh.hash
    as_float32 = ss.load_mesh(ss.export_mesh(mesh.vertices, mesh.faces, "glb"), format="glb")
    if not np.array_equal(mesh.vertices.astype(np.float32), mesh.vertices):
        assert as_float32.hash != mesh.hash
    once_more = ss.load_mesh(ss.export_mesh(as_float32.vertices, as_float32.faces, "glb"), format="glb")
    assert once_more.hash == as_float32.hash  # float32 positions survive float32


def test_one_id_names_one_geometry():
    """A scan far from the origin and its float32 copy (0.25 units apart out there) are two
    meshes; a signed zero is the zero it is, and is stored as one."""
    far = np.array([[6.4e6, 0.0, 0.0], [6.4e6 + 40, 0.0, 0.0], [6.4e6, 40.0, 0.0], [6.4e6, 0.0, 40.0]])
    far[:, 0] += 0.1234  # (float32 keeps a quarter unit out there)
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    copy = far.astype(np.float32).astype(np.float64)
    assert np.abs(copy - far).max() > 0.09
    assert geometry_hash(far, F) != geometry_hash(copy, F)
    assert geometry_hash(far + 1e-9, F) != geometry_hash(far, F)  # any difference is one
    assert geometry_hash(far, F[::-1]) != geometry_hash(far, F)
    V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    signed = np.where(V == 0, -0.0, V)
    assert geometry_hash(signed, F) == geometry_hash(V, F)
    cleaned = ss.clean_mesh(signed, F)
    assert not np.signbit(cleaned.vertices).any() and cleaned.hash == geometry_hash(V, F)


def test_the_up_axis_is_guessed_from_a_flat_base_and_glTF_is_y_up():
    import trimesh

    cone = trimesh.creation.cone(radius=1.0, height=2.0, sections=48)  # its flat base faces -z
    V, F = np.asarray(cone.vertices), np.asarray(cone.faces)
    assert ss.intake.guess_up_axis(V, F) == "z"
    assert ss.intake.guess_up_axis(V[:, [0, 2, 1]] * [1, -1, 1], F[:, [0, 2, 1]]) == "y"  # base facing -y
    assert ss.intake.guess_up_axis(V, F, "glb") == "y"
    assert ss.intake.guess_up_axis(*(lambda s: (s.vertices, s.faces))(trimesh.creation.icosphere(3))) == "y"
