"""Every export format in the registry: written, read back, and (GLB) clean by the Khronos validator."""

import io
import json

import igl
import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.formats.gltf.normals import normals_and_bounds
from tests.conftest import REAL_MESHES
from tests.gltf_validator import assert_clean, validate_glb


def read_back(data: bytes, fmt: str) -> tuple[np.ndarray, np.ndarray]:
    if fmt == "json":
        doc = json.loads(data)
        return np.asarray(doc["vertices"]), np.asarray(doc["faces"])
    if fmt not in trimesh.available_formats():  # (a format trimesh does not know: our own reader)
        mesh = ss.load_mesh(data, fmt)
        return mesh.vertices, mesh.faces
    mesh = trimesh.load(io.BytesIO(data), file_type=fmt, force="mesh", process=False)
    if fmt == "stl":  # a soup: merge its corners back
        mesh.merge_vertices()
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


@pytest.mark.parametrize("fmt", list(ss.EXPORT_FORMATS))
def test_round_trip(cow, fmt):
    chosen = ss.EXPORT_FORMATS[fmt]
    assert chosen.name == fmt and "/" in chosen.media_type and chosen.description
    data = ss.export_mesh(cow.vertices, cow.faces, fmt)
    V, F = read_back(data, fmt)
    assert len(F) == len(cow.faces)
    if fmt == "stl":  # corners merged: compare the triangles, not the vertex order
        np.testing.assert_allclose(
            np.sort(V[F].reshape(-1, 3), axis=0),
            np.sort(cow.vertices[cow.faces].reshape(-1, 3), axis=0),
            atol=1e-5,
        )
        return
    tolerance = 1e-6 if chosen.vertex_dtype == "float32" else 1e-8
    np.testing.assert_array_equal(F, cow.faces)
    assert np.abs(V - cow.vertices).max() < tolerance * np.ptp(cow.vertices)
    assert ss.mesh_encoder(cow.faces, fmt)(cow.vertices) == data  # an encoder prepared once, the same bytes


def test_write_mesh_takes_the_format_from_the_suffix(cow, tmp_path):
    for name in ("out.obj", "out.ply", "out"):
        ss.write_mesh(tmp_path / name, cow.vertices, cow.faces)
    assert (tmp_path / "out").read_bytes()[:4] == b"glTF"
    assert ss.load_mesh(tmp_path / "out.obj").hash == cow.hash  # every digit of the positions
    # PLY is written in float32: those positions, another id
    np.testing.assert_array_equal(
        ss.load_mesh(tmp_path / "out.ply").vertices, cow.vertices.astype(np.float32)
    )
    with pytest.raises(
        ss.ParameterError, match=f"format: must be one of {', '.join(ss.EXPORT_FORMATS)}, got 'fbx'"
    ):
        ss.write_mesh(tmp_path / "out.fbx", cow.vertices, cow.faces)


def test_glb_normals_and_material(cow):
    doc, _, normals, _ = read_glb(ss.export_mesh(cow.vertices, cow.faces, "glb"))
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    expected = trimesh.Trimesh(cow.vertices, cow.faces, process=False).vertex_normals
    assert np.median(np.einsum("ij,ij->i", normals, expected)) > 0.999  # area-weighted, as trimesh's
    material = doc["materials"][doc["meshes"][0]["primitives"][0]["material"]]
    assert material["pbrMetallicRoughness"]["metallicFactor"] == 0.0  # not glTF's fully metallic default


def test_every_glb_is_clean_by_the_khronos_validator(cow, tmp_path):
    """The plain mesh, a filtered one, one whose faces all collapsed (zero normals), and one with
    an unreferenced vertex."""
    dec = ss.decompose(cow, method="m1", steps=6)
    collapsed = np.zeros_like(cow.vertices)
    extra = np.vstack([cow.vertices, [[0.0, 0.0, 0.0]]])
    cases = {
        "cow": (cow.vertices, cow.faces),
        "filtered": (dec.synthesize([0, 3, 1, 2, 0]), dec.faces),
        "collapsed": (collapsed, cow.faces),
        "unreferenced": (extra, cow.faces),
    }
    paths = []
    for name, (V, F) in cases.items():
        paths.append(tmp_path / f"{name}.glb")
        paths[-1].write_bytes(ss.export_mesh(V, F, "glb"))
    assert_clean(validate_glb(paths))
    _, _, normals, _ = read_glb(paths[2].read_bytes())
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)


def test_compiled_normals_and_bounds_are_libigls_and_numpys(cow):
    """The writers' compiled kernel against libigl's area-weighted normals (float64) and NumPy's
    min and max, on a real mesh with an unreferenced vertex and a vertex of only zero-area faces."""
    V = np.vstack([cow.vertices, [[5.0, 5.0, 5.0]], [[1.0, 1.0, 1.0]] * 3]).astype(np.float32)
    n = len(cow.vertices)
    F = np.vstack([cow.faces, [[n + 1, n + 2, n + 3]]]).astype(np.int32)  # three copies of one point
    normals, low, high = normals_and_bounds(V, F)
    expected = igl.per_vertex_normals(cow.vertices, cow.faces, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA)
    np.testing.assert_allclose(normals[:n], expected, atol=1e-5)  # float32 sums
    np.testing.assert_array_equal(normals[n:], [[0.0, 0.0, 1.0]] * 4)
    np.testing.assert_array_equal(low, V.min(axis=0))
    np.testing.assert_array_equal(high, V.max(axis=0))


def read_glb(data: bytes) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """Read back a GLB the project wrote, in any of its encodings: the JSON chunk, positions
    ``(n, 3)`` in world space (the node's transform applied), unit normals ``(n, 3)`` and faces."""
    json_length = int.from_bytes(data[12:16], "little")
    doc = json.loads(data[20 : 20 + json_length])
    binary = data[20 + json_length + 8 :]

    def view_bytes(index: int) -> bytes:
        view = doc["bufferViews"][index]
        packed = view.get("extensions", {}).get("EXT_meshopt_compression")
        if packed is None:
            return binary[view["byteOffset"] : view["byteOffset"] + view["byteLength"]]
        import meshoptimizer  # the optional extra: only a meshopt view needs it

        source = binary[packed["byteOffset"] : packed["byteOffset"] + packed["byteLength"]]
        if packed["mode"] == "TRIANGLES":
            decoded = meshoptimizer.decode_index_buffer(packed["count"], packed["byteStride"], source)
            return decoded.tobytes()[: packed["count"] * packed["byteStride"]]  # the wheel's array is uint32
        return meshoptimizer.decode_vertex_buffer(packed["count"], packed["byteStride"], source).tobytes()

    def array(accessor_index: int) -> np.ndarray:
        accessor = doc["accessors"][accessor_index]
        dtype = {5120: "i1", 5123: "<u2", 5125: "<u4", 5126: "<f4"}[accessor["componentType"]]
        width = {"SCALAR": 1, "VEC3": 3}[accessor["type"]]
        view = doc["bufferViews"][accessor["bufferView"]]
        stride = view.get("byteStride", np.dtype(dtype).itemsize * width)
        raw = np.frombuffer(view_bytes(accessor["bufferView"]), np.uint8).reshape(accessor["count"], stride)
        values = raw[:, : np.dtype(dtype).itemsize * width].copy().view(dtype).astype(np.float64)
        if accessor.get("normalized"):
            values = np.maximum(values / 127.0, -1.0)  # the only normalised type written: int8
        return values

    primitive = doc["meshes"][0]["primitives"][0]
    node = doc["nodes"][0]
    positions = array(primitive["attributes"]["POSITION"]) * node.get("scale", [1.0] * 3)
    positions += node.get("translation", [0.0] * 3)
    faces = array(primitive["indices"]).astype(np.int64).reshape(-1, 3)
    return doc, positions, array(primitive["attributes"]["NORMAL"]), faces


def canonical_triangles(F: np.ndarray) -> set:
    """Each triangle as its vertices from the smallest on, in its winding order."""
    first = F.argmin(axis=1)
    rolled = np.stack([np.roll(f, -k) for f, k in zip(F, first, strict=True)])
    return set(map(tuple, rolled))


@pytest.mark.parametrize("compress", ["none", "quantize", "meshopt"])
def test_every_glb_encoding_reads_back_and_is_clean(cow, tmp_path, compress):
    """Positions to half a grid step of the longest side (exactly float32 without compression),
    normals to 1/127, the same triangles with the same winding, validator-clean (the validator
    does not decode EXT_meshopt_compression: the decoding here is meshoptimizer's own)."""
    dec = ss.decompose(cow, method="m1", steps=6)
    V = dec.synthesize([0, 3, 1, 2, 0])
    data = ss.export_mesh(V, dec.faces, "glb", compress)
    doc, positions, normals, faces = read_glb(data)
    plain = read_glb(ss.export_mesh(V, dec.faces, "glb"))
    side = np.ptp(V, axis=0).max()
    tolerance = 0 if compress == "none" else side / ss.formats.gltf.writing.GRID / 2 + 1e-6 * side
    assert np.abs(positions - V.astype(np.float32)).max() <= tolerance
    assert np.abs(normals - plain[2]).max() <= (1e-7 if compress == "none" else 1 / 127)
    assert canonical_triangles(faces) == canonical_triangles(dec.faces)
    required = {"none": set(), "quantize": {"KHR_mesh_quantization"}}.get(
        compress, {"KHR_mesh_quantization", "EXT_meshopt_compression"}
    )
    assert set(doc.get("extensionsRequired", [])) == required
    sizes = {c: len(ss.export_mesh(V, dec.faces, "glb", c)) for c in ("none", compress)}
    assert sizes[compress] <= {"none": 1, "quantize": 0.55, "meshopt": 0.35}[compress] * sizes["none"]
    path = tmp_path / f"{compress}.glb"
    path.write_bytes(data)
    assert_clean(validate_glb([path]))


def test_compression_is_glbs_only():
    with pytest.raises(ss.ParameterError, match="obj is written as none, not 'meshopt'"):
        ss.export_mesh(np.eye(3), [[0, 1, 2]], "obj", "meshopt")
    with pytest.raises(ss.ParameterError, match="not 'zip'"):
        ss.mesh_encoder([[0, 1, 2]], "glb", "zip")


@pytest.mark.parametrize("mesh_path", REAL_MESHES, ids=lambda p: p.name)
def test_the_writers_normals_in_numpy_are_the_compiled_ones_to_the_last_bit(mesh_path):
    """Small meshes in a process without numba take the NumPy normals: the same float32 sums in
    the same order, so the same GLB; a face without area and a vertex no face uses among them."""
    from shapespectra.formats.gltf import normals

    mesh = ss.load_mesh(mesh_path)
    V = np.vstack([mesh.vertices, mesh.vertices[:1] * 2]).astype(np.float32)
    F = np.vstack([mesh.faces, [[0, 1, 1]]]).astype(np.int32)
    for a, b in zip(normals._normals_and_bounds_np(V, F), normals._kernel()(V, F), strict=True):
        assert a.dtype == b.dtype == np.float32 and np.array_equal(a, b)
