"""The readers' table: every format triangulates alike (against trimesh.load on generated files of
every kind), reads nothing outside what it was given, and refuses past its limits before it expands."""

from __future__ import annotations

import io
import json
import os
import struct
import time
import tracemalloc
import zipfile
import zlib

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.intake import READERS, ReadLimits, read_raw, triangulate
from shapespectra.intake.polygons import Ragged, strip_triangles
from tests.samples import (
    CUBE_QUADS,
    CUBE_STRIPS,
    CUBE_V,
    glb_container,
    gltf_with_buffer_uri,
    polygon_file,
    strips_ply,
)


def trimesh_reference(data: bytes, fmt: str) -> trimesh.Trimesh:
    """What trimesh.load makes of a file (its own triangulation), for comparison."""
    return trimesh.load(io.BytesIO(data), file_type=fmt, process=False, force="mesh")


def signed_volume(mesh: ss.Mesh) -> float:
    V, F = mesh.vertices, mesh.faces
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)


CUBE_FILES = [
    ("obj", False),
    ("off", False),
    ("ply", False),
    ("ply", True),
]


@pytest.mark.parametrize("fmt, binary", CUBE_FILES, ids=["obj", "off", "ply-ascii", "ply-binary"])
def test_an_all_quad_cube_is_twelve_triangles_of_area_six(fmt, binary):
    data = polygon_file(fmt, CUBE_V, CUBE_QUADS.tolist(), binary)
    mesh = ss.load_mesh(data, fmt)
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0, rel=1e-12)
    assert mesh.components == 1 and signed_volume(mesh) == pytest.approx(1.0, rel=1e-12)
    assert mesh.report["polygons_triangulated"] == 6
    reference = trimesh_reference(data, fmt)
    assert len(reference.faces) == 12 and reference.area == pytest.approx(mesh.area, rel=1e-12)


def test_a_single_quad_and_an_ngon_are_fans():
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1.0]], float)
    for fmt in ("obj", "off", "ply"):
        raw = read_raw(polygon_file(fmt, square, [[0, 1, 2, 3]]), fmt)
        faces, counts = triangulate(raw.faces)
        assert faces.tolist() == [[0, 1, 2], [0, 2, 3]] and counts["polygons_triangulated"] == 1, fmt
    # a pentagon pyramid's base as one n-gon, its sides as triangles: 3 + 5 triangles
    angles = np.linspace(0, 2 * np.pi, 6)[:-1]
    pyramid = np.vstack([np.c_[np.cos(angles), np.sin(angles), np.zeros(5)], [[0, 0, 1]]])
    polygons = [[4, 3, 2, 1, 0]] + [[i, (i + 1) % 5, 5] for i in range(5)]
    base = 5 / 2 * np.sin(2 * np.pi / 5)
    for fmt in ("obj", "off", "ply"):
        mesh = ss.load_mesh(polygon_file(fmt, pyramid, polygons), fmt)
        sides = trimesh.Trimesh(pyramid, [p for p in polygons[1:]]).area
        assert mesh.faces.shape == (8, 3) and mesh.area == pytest.approx(base + sides, rel=1e-6), fmt
        assert signed_volume(mesh) > 0


def random_polygon_mesh(seed: int) -> tuple[np.ndarray, list[list[int]]]:
    """An icosphere with random pairs of neighbouring triangles merged into quads and some
    triangle fans into pentagons and hexagons: polygons of mixed sizes, in random order."""
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions=2)
    F = np.asarray(sphere.faces)
    used = np.zeros(len(F), bool)
    polygons = []
    for (f, g), edge in zip(sphere.face_adjacency, sphere.face_adjacency_edges, strict=True):
        if used[f] or used[g] or rng.random() < 0.4:
            continue
        a = [v for v in F[f] if v not in edge][0]
        b = [v for v in F[g] if v not in edge][0]
        i = list(F[f]).index(a)
        p, q = F[f][(i + 1) % 3], F[f][(i + 2) % 3]  # f runs a -> p -> q, g runs q -> p -> b
        polygons.append([int(a), int(p), int(b), int(q)])
        used[[f, g]] = True
    polygons += [list(map(int, F[k])) for k in np.flatnonzero(~used)]
    rng.shuffle(polygons)
    return np.asarray(sphere.vertices), polygons


@pytest.mark.parametrize("seed", range(3))
def test_mixed_polygons_read_as_trimesh_load_reads_them(seed):
    V, polygons = random_polygon_mesh(seed)
    sizes = {len(p) for p in polygons}
    assert sizes == {3, 4}
    areas = {}
    for fmt, binary in CUBE_FILES:
        data = polygon_file(fmt, V, polygons, binary)
        mesh = ss.load_mesh(data, fmt)
        areas[fmt, binary] = mesh.area
        assert len(mesh.faces) == sum(len(p) - 2 for p in polygons), fmt
        assert mesh.components == 1 and signed_volume(mesh) > 0
        if fmt == "obj" or fmt == "ply" and not binary:
            # (trimesh's OFF reader fails on mixed polygons under numpy 2, its binary PLY reader on
            # lists of differing lengths: those are compared with the others' areas below)
            reference = trimesh_reference(data, fmt)
            assert len(reference.faces) == len(mesh.faces) and reference.area == pytest.approx(
                mesh.area, rel=1e-6
            )
    assert np.ptp(list(areas.values())) < 1e-6 * max(areas.values())


def test_obj_corners_with_uvs_normals_and_negative_indices():
    lines = [f"v {x} {y} {z}" for x, y, z in CUBE_V] + ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    lines += ["vn 0 0 -1", "vn 0 0 1", "vn 0 -1 0", "vn 1 0 0", "vn 0 1 0", "vn -1 0 0"]
    for n, quad in enumerate(CUBE_QUADS):
        # v/vt/vn corners, each face written with negative (relative) indices for half of them
        corners = [
            f"{v - 8}/{t - 4}/{n - 6}" if n % 2 else f"{v + 1}/{t + 1}/{n + 1}"
            for t, v in zip(range(4), quad, strict=True)
        ]
        lines.append("f " + " ".join(corners))
    data = ("\n".join(lines) + "\n").encode()
    mesh = ss.load_mesh(data, "obj")
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0) and len(mesh.vertices) == 8
    # a corner's vt and vn do not split its vertex: nothing to merge
    assert mesh.report.get("merged_vertices", 0) == 0 and signed_volume(mesh) == pytest.approx(1.0)
    reference = trimesh_reference(data, "obj")
    assert len(reference.faces) == 12 and reference.area == pytest.approx(6.0)


@pytest.mark.parametrize("binary", [False, True])
def test_ply_triangle_strips_with_restarts(binary):
    mesh = ss.load_mesh(strips_ply(CUBE_V, CUBE_STRIPS, binary), "ply")
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0, rel=1e-12)
    assert mesh.components == 1 and mesh.report["faces_reoriented"] == 0
    assert signed_volume(mesh) == pytest.approx(1.0, rel=1e-12)


def test_strips_and_fans_by_hand():
    # a strip turns every second triangle to keep its winding; -1 restarts it
    assert strip_triangles(np.array([0, 1, 2, 3, -1, 4, 5, 6])).tolist() == [[0, 1, 2], [2, 1, 3], [4, 5, 6]]
    assert strip_triangles(np.array([0, 1])).shape == (0, 3)
    faces, counts = triangulate(Ragged(np.array([0, 1, 2, 3, 4, 5, 6, 7, 8]), np.array([3, 2, 4])))
    assert faces.tolist() == [[0, 1, 2], [5, 6, 7], [5, 7, 8]]
    assert counts == {"polygons_triangulated": 1, "short_faces_removed": 1}


def test_every_format_is_in_the_readers_table():
    assert list(READERS) == list(ss.FORMATS) == ["obj", "ply", "stl", "off", "glb", "gltf", "zip"]
    for name, reader in READERS.items():
        assert reader.name == name and reader.description


# -- nothing outside the upload ----------------------------------------------------------------


def planted(tmp_path, name="secret.bin") -> bytes:
    """A file of 36 bytes that, read as vertices, would be a triangle: what must never come back."""
    secret = np.array([[7, 7, 7], [8, 7, 7], [7, 8, 7]], "<f4").tobytes()
    (tmp_path / name).write_bytes(secret)
    return secret


def triangle_gltf(uri: str) -> bytes:
    """A glTF of one triangle whose 36 bytes of positions are in the buffer ``uri``."""
    doc = json.loads(gltf_with_buffer_uri(uri))
    doc["buffers"][0]["byteLength"] = doc["bufferViews"][0]["byteLength"] = 36
    doc["accessors"][0]["count"] = 3
    return json.dumps(doc).encode()


def test_bytes_and_streams_never_read_a_file_beside_them(tmp_path, monkeypatch):
    planted(tmp_path)
    monkeypatch.chdir(tmp_path)  # a relative name would find it in the working folder, or the temp folder
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    gltf = triangle_gltf("secret.bin")
    with pytest.raises(ss.MeshError, match="external resource 'secret.bin'"):
        ss.load_mesh(gltf, "gltf")
    with open(tmp_path / "upload.gltf", "wb") as f:  # a file object, as the service's readers get
        f.write(gltf)
    with (
        open(tmp_path / "upload.gltf", "rb") as stream,
        pytest.raises(ss.MeshError, match="external resource"),
    ):
        ss.load_mesh(stream, "gltf")
    doc = json.loads(gltf)
    doc["buffers"][0].pop("uri")
    glb = glb_container({**doc, "buffers": [{"uri": "secret.bin", "byteLength": 36}]}, b"")
    with pytest.raises(ss.MeshError, match="external resource"):
        ss.load_mesh(glb, "glb")


def test_a_path_reads_the_files_of_its_own_folder_only(tmp_path):
    secret = planted(tmp_path)
    (tmp_path / "scene.gltf").write_bytes(triangle_gltf("secret.bin"))
    raw = read_raw(tmp_path / "scene.gltf")  # the library's own use: a glTF and its .bin beside it
    np.testing.assert_array_equal(raw.vertices, np.frombuffer(secret, "<f4").reshape(-1, 3))
    outside = tmp_path / "outside"
    outside.mkdir()
    planted(outside, "elsewhere.bin")
    inner = tmp_path / "inner"
    inner.mkdir()
    os.symlink(outside / "elsewhere.bin", inner / "link.bin")
    for uri, folder in (("link.bin", inner), ("../secret.bin", inner), ("%2e%2e/secret.bin", inner)):
        (folder / "scene.gltf").write_bytes(triangle_gltf(uri))
        with pytest.raises(ss.MeshError, match="external resource"):
            read_raw(folder / "scene.gltf")


# -- limits checked before anything is expanded ------------------------------------------------


def node_bomb(nodes: int, vertices_per_mesh: int = 4) -> bytes:
    """A glTF placing one small mesh at ``nodes`` nodes (a few MB of JSON)."""
    doc = json.loads(gltf_with_buffer_uri("data:application/octet-stream;base64,"))
    doc["accessors"][0]["count"] = vertices_per_mesh
    doc["nodes"] = [{"mesh": 0, "translation": [i, 0, 0]} for i in range(nodes)]
    doc["scenes"] = [{"nodes": list(range(nodes))}]
    return json.dumps(doc).encode()


def test_a_node_bomb_is_refused_before_it_is_expanded():
    started = time.perf_counter()
    with pytest.raises(
        ss.MeshError, match=r"100,000 nodes, more than this reader's limit of 10,000 \(MAX_GLTF_NODES\)"
    ):
        ss.load_mesh(node_bomb(100_000), "gltf")
    assert time.perf_counter() - started < 5
    limits = ReadLimits(max_vertices=1000, max_gltf_nodes=10**6, max_gltf_instances=10**6)
    with pytest.raises(ss.MeshError, match="places 20,000 vertices, more than 6 x the limit of 1,000"):
        ss.load_mesh(node_bomb(5000), "gltf", limits=limits)
    with pytest.raises(ss.MeshError, match="MAX_GLTF_INSTANCES"):
        ss.load_mesh(node_bomb(5000), "gltf", limits=ReadLimits(max_gltf_instances=4999))


@pytest.mark.parametrize(
    "nodes, message",
    [
        ([{"children": [1]}, {"children": [0], "mesh": 0}], "cycle"),
        ([{"children": [2]}, {"children": [2]}, {"mesh": 0}], "two parents"),
        ([{"children": [0]}], "no other node"),
        ([{"children": [i + 1]} for i in range(300)] + [{"mesh": 0}], "more than 256 levels deep"),
    ],
    ids=["cycle", "two-parents", "own-child", "deep"],
)
def test_a_node_hierarchy_that_is_no_forest_is_refused(nodes, message):
    doc = json.loads(gltf_with_buffer_uri("data:application/octet-stream;base64,"))
    doc["nodes"] = nodes
    doc.pop("scenes"), doc.pop("scene")
    with pytest.raises(ss.MeshError, match=message):
        ss.load_mesh(json.dumps(doc).encode(), "gltf")


def png_header(width: int, height: int) -> bytes:
    """A PNG that declares ``width`` x ``height`` pixels and holds almost none of them."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\0" * 64))
        + chunk(b"IEND", b"")
    )


def zipped(members: dict[str, bytes], compression=zipfile.ZIP_DEFLATED) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return out.getvalue()


def test_zips_are_read_through_their_members_only(tmp_path, monkeypatch):
    planted(tmp_path)
    monkeypatch.chdir(tmp_path)
    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist())
    mesh = ss.load_mesh(zipped({"model/cube.obj": cube, "model/cube.mtl": b"newmtl a\n"}))
    assert mesh.report["format"] == "zip" and mesh.report["zip_member"] == {
        "name": "model/cube.obj",
        "format": "obj",
    }
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0)
    # a zipped glTF finds its buffer among the members, relative to its own folder, and nowhere else
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    indices = np.array([0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2], "<u4").tobytes()
    doc = json.loads(gltf_with_buffer_uri("buffers/tetra.bin"))
    doc["buffers"][0]["byteLength"] = 96
    doc["bufferViews"].append({"buffer": 0, "byteOffset": 48, "byteLength": 48})
    doc["accessors"].append({"bufferView": 1, "componentType": 5125, "count": 12, "type": "SCALAR"})
    doc["meshes"][0]["primitives"][0]["indices"] = 1
    scene = json.dumps(doc).encode()
    tetra = ss.load_mesh(zipped({"scene/tetra.gltf": scene, "scene/buffers/tetra.bin": positions + indices}))
    assert tetra.faces.shape == (4, 3) and tetra.up_axis == "y"
    with pytest.raises(ss.MeshError, match="which is not in the zip"):
        ss.load_mesh(
            zipped(
                {
                    "tetra.gltf": json.dumps(
                        {**doc, "buffers": [{"uri": "secret.bin", "byteLength": 48}]}
                    ).encode()
                }
            )
        )


def test_a_zip_is_checked_before_it_is_unpacked():
    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist())
    bomb = zipped({"cube.obj": cube, "texture.raw": b"\0" * (64 << 20)})  # 64 MB of zeros in 65 KB
    assert len(bomb) < 100_000
    started = time.perf_counter()
    with pytest.raises(ss.MeshError, match=r"unpack to 67,108,9\d\d bytes, more than the limit of 1,000,000"):
        ss.load_mesh(bomb, limits=ReadLimits(max_inflated_bytes=1_000_000))
    assert time.perf_counter() - started < 1  # nothing was inflated
    many = zipped({f"m{i}.txt": b"" for i in range(50)} | {"cube.obj": cube}, zipfile.ZIP_STORED)
    with pytest.raises(
        ss.MeshError, match=r"51 zip members, more than this reader's limit of 50 \(MAX_ZIP_MEMBERS\)"
    ):
        ss.load_mesh(many, limits=ReadLimits(max_zip_members=50))
    for members, message in (
        ({"a.obj": cube, "b.ply": cube}, "holds 2: a.obj, b.ply"),
        ({"x.txt": b""}, "holds 0"),
    ):
        with pytest.raises(ss.MeshError, match=message):
            ss.load_mesh(zipped(members))
    with pytest.raises(ss.MeshError, match=r"image tex.png declares 100,000 x 100,000 pixels"):
        ss.load_mesh(zipped({"cube.obj": cube, "tex.png": png_header(100_000, 100_000)}))
    assert ss.load_mesh(zipped({"cube.obj": cube, "tex.png": png_header(64, 64)})).faces.shape == (12, 3)


def test_a_large_zipped_obj_is_read():
    """Past the service's 8 MB in-memory threshold, as its uploads are."""
    V, polygons = random_polygon_mesh(0)
    sphere = trimesh.creation.icosphere(subdivisions=6)
    big = ss.export_mesh(sphere.vertices, sphere.faces, "obj") + b"# padding\n" * 600_000
    data = zipped({"sphere.obj": big})
    assert len(big) > 8 << 20
    mesh = ss.load_mesh(data)
    assert mesh.faces.shape == sphere.faces.shape


def test_a_glb_image_past_the_pixel_limit_is_refused():
    doc = json.loads(gltf_with_buffer_uri("data:,"))
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    image = png_header(50_000, 50_000)
    doc["buffers"] = [{"byteLength": len(positions) + len(image)}]
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(positions), "byteLength": len(image)})
    doc["images"] = [{"bufferView": 1, "mimeType": "image/png"}]
    with pytest.raises(ss.MeshError, match="image 0 of the glTF declares 50,000 x 50,000 pixels"):
        ss.load_mesh(glb_container(doc, positions + image), "glb")


def test_a_zip_member_that_lies_about_its_size_is_unpacked_no_further():
    """A member declaring the cube's size and CRC whose deflate stream carries 1 GB more: zipfile's
    own read unpacks it all before it cuts (2 GB and seconds); the readers stop at the declared size."""
    from tests.samples import lying_zip

    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist()).replace(b"\nf ", b"\nvt 0 0\nf ", 1)
    bomb = lying_zip("cube.obj", cube, 1 << 30)
    assert len(bomb) < 2 << 20
    tracemalloc.start()
    started = time.perf_counter()
    mesh = ss.load_mesh(bomb)
    seconds, peak = time.perf_counter() - started, tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert mesh.faces.shape == (12, 3) and peak < 50e6 and seconds < 2, (peak, seconds)
    entry, plan, _ = ss.assets.examine(io.BytesIO(bomb), mesh.report, mesh.vertices, mesh.faces)
    assert entry["kept"]
    tracemalloc.start()
    writer = ss.assets.asset_from_plan(bomb, plan, mesh.faces)  # as the API makes it
    written = writer.write(mesh.vertices)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 50e6, peak
    assert zipfile.ZipFile(io.BytesIO(written)).read("cube.obj").count(b"\nv ") == 7  # (and the first line)
    with pytest.raises(ss.MeshError, match="compressed with other than deflate"):
        ss.load_mesh(lying_zip("cube.obj", cube, 1 << 20, "bzip2"))


def test_copies_of_one_flat_face_cost_no_more_than_other_faces():
    """Was quadratic in the faces on one edge: 100,000 copies of a zero-area face (an 800 KB
    OBJ) held a reader past any deadline. A tetrahedron beside them is what is left."""
    head = (
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 0 0 5\nv 2 0 5\nv 1 0 5\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    )
    started = time.perf_counter()
    mesh = ss.load_mesh(head + b"f 5 6 7\n" * 100_000, "obj")
    assert time.perf_counter() - started < 20
    assert (
        mesh.faces.shape == (4, 3)
        and mesh.report["degenerate_faces_removed"] + mesh.report["duplicate_faces_removed"] == 100_000
    )


def stride_bomb(view_bytes: int, accessors: int, stride: int = 1) -> bytes:
    """A GLB of a tetrahedron with ``accessors`` more MAT4 float accessors that no mesh uses, all
    on one view of ``view_bytes`` with a byte stride of ``stride``: each would decode to 64 bytes
    per byte of the view at a stride of one."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    indices = np.array([0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3], "<u2").tobytes()
    binary = positions + indices + b"\0" * view_bytes
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 24},
            {"buffer": 0, "byteOffset": 72, "byteLength": view_bytes, "byteStride": stride},
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 4,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 1],
            },
            {"bufferView": 1, "componentType": 5123, "count": 12, "type": "SCALAR"},
        ]
        + [{"bufferView": 2, "componentType": 5126, "count": (view_bytes - 64) // stride + 1, "type": "MAT4"}]
        * accessors,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    return glb_container(doc, binary)


def test_glb_accessors_decode_to_no_more_than_the_upload_limit():
    """A byte stride of 1 (the specification's least is 4) made a 1 MB view decode to 64 MB per
    accessor, used or not: 25 of them took a reader to 1.7 GB."""
    with pytest.raises(ss.MeshError, match="byte stride of 1 for elements of 64 bytes"):
        ss.load_mesh(stride_bomb(1 << 20, 25), "glb")
    # within the specification, many accessors over one view: what they decode to is counted
    with pytest.raises(
        ss.MeshError, match=r"accessors decode to [\d,]+ bytes, more than the limit of 10,000,000"
    ):
        ss.load_mesh(
            stride_bomb(1 << 20, 25, stride=64), "glb", limits=ReadLimits(max_inflated_bytes=10_000_000)
        )
    assert ss.load_mesh(stride_bomb(1 << 12, 2, stride=64), "glb").faces.shape == (4, 3)
    doc = json.loads(gltf_with_buffer_uri("data:,"))
    doc["images"] = [{"uri": "data:,"}] * 1001
    with pytest.raises(ss.MeshError, match="1,001 images, more than this reader's limit of 1,000"):
        ss.load_mesh(json.dumps(doc).encode(), "gltf")


def same_shape(a: ss.Mesh, b: ss.Mesh) -> bool:
    """The same cleaned mesh up to the order of its vertices and faces: the same positions, and
    the same triangles of them, each with its winding."""
    if a.vertices.shape != b.vertices.shape or a.faces.shape != b.faces.shape:
        return False
    keys = []
    for mesh in (a, b):
        _, rank = np.unique(mesh.vertices, axis=0, return_inverse=True)
        F = rank.ravel()[mesh.faces]
        F = np.take_along_axis(F, (np.argmin(F, axis=1)[:, None] + np.arange(3)) % 3, axis=1)  # winding kept
        keys.append((np.sort(mesh.vertices, axis=0), F[np.lexsort(F.T[::-1])]))
    return np.array_equal(keys[0][0], keys[1][0]) and np.array_equal(keys[0][1], keys[1][1])


def obj_kinds() -> dict[str, bytes]:
    """OBJ files of every kind the reader meets: real scans and models, UVs and normals with
    materials, objects and groups sharing the file's vertices, colours after x y z, CR LF, tabs,
    leading spaces, inline comments, points and lines among the faces."""
    from tests.conftest import COW, DATA
    from tests.samples import textured_obj

    kinds = {name: (DATA / name).read_bytes() for name in ("homer.obj", "fandisk.obj", "cheburashka.obj")}
    kinds["cow.obj"] = COW.read_bytes()
    kinds["uvs, normals and materials"] = textured_obj()[0]
    V, polygons = random_polygon_mesh(5)
    lines = [f"v {x:.9f} {y:.9f} {z:.9f} 0.5 0.25 1" for x, y, z in V]
    half = len(polygons) // 2
    lines += ["o first", "g top"] + ["f " + " ".join(str(i + 1) for i in p) for p in polygons[:half]]
    lines += ["l 1 2 3", "p 4", "o second", "usemtl m"] + [
        "f " + " ".join(str(i + 1) for i in p) for p in polygons[half:]
    ]
    kinds["objects sharing vertices, colours, lines, points"] = ("\n".join(lines) + "\n").encode()
    messy = [f"  v\t{x:.9f} {y:.9f}\t{z:.9f}  # vertex {i}" for i, (x, y, z) in enumerate(V)]
    messy += ["", "# faces"] + [" f " + "\t".join(str(i + 1) for i in p) for p in polygons]
    kinds[MESSY] = "\r\n".join(messy).encode()
    return kinds


MESSY = "CR LF, tabs, leading spaces, comments"
"""(trimesh's reader read none of it: compared with the same file written plainly)"""


@pytest.mark.parametrize("kind", list(obj_kinds()))
def test_obj_reads_as_trimeshs_reader_read_it(kind):
    """The OBJ reader replaced trimesh's (the path before it, here the reference): the same
    cleaned mesh from every kind of file, up to the order of its vertices."""
    kinds = obj_kinds()
    mesh = ss.load_mesh(kinds[kind], "obj")
    V, polygons = random_polygon_mesh(5)
    plain = polygon_file("obj", V, polygons) if kind == MESSY else kinds[kind]
    reference = trimesh_reference(plain, "obj")
    assert same_shape(mesh, ss.clean_mesh(reference.vertices, reference.faces)), kind
    assert mesh.area == pytest.approx(reference.area, rel=1e-9)


def test_obj_continued_lines_and_empty_faces():
    """A backslash at a line's end continues it (the OBJ specification); an f line with no
    corners is no face."""
    lines = [f"v {x} {y} {z}" for x, y, z in CUBE_V] + ["f"]
    lines += ["f " + " \\\n".join(str(i + 1) for i in quad) for quad in CUBE_QUADS]
    mesh = ss.load_mesh(("\n".join(lines) + "\n").encode(), "obj")
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0, rel=1e-12)


@pytest.mark.parametrize(
    "text, message",
    [
        ("v 0 0 0\nv 1 0\nf 1 2 1\n", "fewer than 3 coordinates"),
        ("v 0 0 0\nv 1 0 x\nf 1 2 1\n", "not a number"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "a whole number from 1"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 inf\n", "a whole number from 1"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 a\n", "not a number"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "names vertex 9, past the 3 the file has"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 1e300\n", "past the 3 the file has"),
    ],
)
def test_obj_mistakes_are_named(text, message):
    with pytest.raises(ss.MeshError, match=message):
        ss.load_mesh(text.encode(), "obj")
