"""Every export format in the registry: written, read back, and (GLB) clean by the Khronos validator."""

import io
import json

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from tests.gltf_validator import assert_clean, validate_glb


def read_back(data: bytes, fmt: str) -> tuple[np.ndarray, np.ndarray]:
    if fmt == "json":
        doc = json.loads(data)
        return np.asarray(doc["vertices"]), np.asarray(doc["faces"])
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
    assert ss.load_mesh(tmp_path / "out.ply").hash == ss.load_mesh(tmp_path / "out.obj").hash
    with pytest.raises(ss.ParameterError, match="format: must be one of glb, obj, ply, stl, json, got 'fbx'"):
        ss.write_mesh(tmp_path / "out.fbx", cow.vertices, cow.faces)


def test_glb_normals_and_material(cow):
    doc, normals = glb_parts(ss.export_mesh(cow.vertices, cow.faces, "glb"))
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    expected = trimesh.Trimesh(cow.vertices, cow.faces, process=False).vertex_normals
    assert np.median(np.einsum("ij,ij->i", normals, expected)) > 0.999  # area-weighted, as trimesh's
    material = doc["materials"][doc["meshes"][0]["primitives"][0]["material"]]
    assert material["pbrMetallicRoughness"]["metallicFactor"] == 0.0  # not glTF's fully metallic default


def glb_parts(data: bytes) -> tuple[dict, np.ndarray]:
    """The JSON chunk and the NORMAL array of a GLB written by the project."""
    json_length = int.from_bytes(data[12:16], "little")
    doc = json.loads(data[20 : 20 + json_length])
    binary = data[20 + json_length + 8 :]
    accessor = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"]]
    view = doc["bufferViews"][accessor["bufferView"]]
    normals = np.frombuffer(binary, "<f4", accessor["count"] * 3, view["byteOffset"]).reshape(-1, 3)
    return doc, normals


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
    _, normals = glb_parts(paths[2].read_bytes())
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
