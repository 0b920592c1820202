"""The tests' own reader of the GLBs the project writes, in every encoding: accessors of any
component type (normalised ones scaled back as glTF says), views compressed with
EXT_meshopt_compression (meshoptimizer's decoders), node transforms to world space."""

from __future__ import annotations

import json
import struct

import numpy as np

from shapespectra.formats.gltf.keeping import world_matrices
from tests.gltf_validator import validate_glb

UPLOADS_OWN = {("UNUSED_MESH_TANGENT", "/meshes/0/primitives/1/attributes/TANGENT")}
"""The validator's info on the textured sample itself (:func:`tests.samples.textured_glb`):
tangents, and no normal texture to use them."""

DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
NORMALIZED = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


def chunks(glb: bytes) -> tuple[dict, bytes]:
    """A GLB's JSON document and its binary chunk."""
    length = struct.unpack_from("<I", glb, 12)[0]
    return json.loads(glb[20 : 20 + length]), glb[28 + length :]


def view_bytes(doc: dict, binary: bytes, index: int) -> bytes:
    """The bytes of buffer view ``index`` (of buffer 0, the binary chunk), meshopt views decoded."""
    view = doc["bufferViews"][index]
    packed = view.get("extensions", {}).get("EXT_meshopt_compression")
    if packed is None:
        assert view.get("buffer", 0) == 0
        start = view.get("byteOffset", 0)
        return binary[start : start + view["byteLength"]]
    assert (
        packed["buffer"] == 0
        and doc["buffers"][view["buffer"]]["extensions"]["EXT_meshopt_compression"]["fallback"]
    )
    import meshoptimizer  # the optional extra: only a meshopt view needs it

    source = binary[packed["byteOffset"] : packed["byteOffset"] + packed["byteLength"]]
    count, stride = packed["count"], packed["byteStride"]
    if packed["mode"] == "ATTRIBUTES":
        data = meshoptimizer.decode_vertex_buffer(count, stride, source).tobytes()
    else:
        decode = (
            meshoptimizer.decode_index_buffer
            if packed["mode"] == "TRIANGLES"
            else meshoptimizer.decode_index_sequence
        )
        indices = decode(count, 4, source)  # every index, as uint32
        data = indices.astype("<u2" if stride == 2 else "<u4").tobytes()
    assert len(data) == view["byteLength"]
    return data


def raw_accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    """Accessor ``index`` as ``(count, width)`` of its own component type."""
    accessor = doc["accessors"][index]
    dtype = np.dtype(DTYPES[accessor["componentType"]])
    width = WIDTHS[accessor["type"]]
    view = doc["bufferViews"][accessor["bufferView"]]
    stride = view.get("byteStride", dtype.itemsize * width)
    data = view_bytes(doc, binary, accessor["bufferView"])
    return np.ndarray(
        (accessor["count"], width), dtype, data, accessor.get("byteOffset", 0), (stride, dtype.itemsize)
    ).copy()


def accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    """Accessor ``index`` as float64 ``(count, width)``, normalised integers scaled to [-1, 1] or [0, 1]."""
    values = raw_accessor(doc, binary, index).astype(np.float64)
    info = doc["accessors"][index]
    if info.get("normalized"):
        values = np.maximum(values / NORMALIZED[info["componentType"]], -1.0)
    return values


def mesh_placements(doc: dict, mesh: int) -> list[np.ndarray]:
    """The world matrix of every node that draws ``mesh``, in node order."""
    world = world_matrices(doc)
    return [world[i] for i, node in enumerate(doc["nodes"]) if node.get("mesh") == mesh and i in world]


def world_positions(doc: dict, binary: bytes, mesh: int, primitive: int, placement: int = 0) -> np.ndarray:
    """A primitive's POSITION ``(k, 3)`` in world space, as the ``placement``-th node drawing its
    mesh places it."""
    attributes = doc["meshes"][mesh]["primitives"][primitive]["attributes"]
    local = accessor(doc, binary, attributes["POSITION"])
    matrix = mesh_placements(doc, mesh)[placement]
    return local @ matrix[:3, :3].T + matrix[:3, 3]


def canonical_triangles(indices: np.ndarray) -> list[tuple]:
    """Triangles ``(m*3,)`` each from its smallest corner on, winding kept, in order (meshopt's
    index codec may rotate a triangle's corners)."""
    out = []
    for a, b, c in np.asarray(indices).reshape(-1, 3).tolist():
        rotations = [(a, b, c), (b, c, a), (c, a, b)]
        out.append(min(rotations))
    return out


def without_meshopt(glb: bytes) -> bytes:
    """The same GLB with every meshopt view decoded into the binary chunk and the extension
    dropped: what the glTF validator can check (it does not decode EXT_meshopt_compression)."""
    doc, binary = chunks(glb)
    pieces, at = [], 0
    fallback = None
    for index, view in enumerate(doc["bufferViews"]):
        if view.get("buffer", 0) != 0 and "EXT_meshopt_compression" not in view.get("extensions", {}):
            continue
        data = view_bytes(doc, binary, index)
        pad = (view.get("byteOffset", 0) - at) % 4
        pieces += [b"\0" * pad, data]
        at += pad
        if "EXT_meshopt_compression" in view.get("extensions", {}):
            fallback = view["buffer"]
            del view["extensions"]["EXT_meshopt_compression"]
            if not view["extensions"]:
                del view["extensions"]
        view["buffer"], view["byteOffset"] = 0, at
        at += len(data)
    pieces.append(b"\0" * (-at % 4))
    doc["buffers"][0]["byteLength"] = at + (-at % 4)
    if fallback is not None:
        del doc["buffers"][fallback]
        for extensions in ("extensionsUsed", "extensionsRequired"):
            doc[extensions].remove("EXT_meshopt_compression")
            if not doc[extensions]:
                del doc[extensions]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = b"".join(pieces)
    return b"".join(
        [
            struct.pack("<III", 0x46546C67, 2, 28 + len(text) + len(body)),
            struct.pack("<II", len(text), 0x4E4F534A),
            text,
            struct.pack("<II", len(body), 0x004E4942),
            body,
        ]
    )


def assert_valid(tmp_path, glb: bytes, name: str) -> None:
    """No errors, warnings or hints from the Khronos validator, and no infos but the textured
    sample's own and, for a meshopt file, those saying that the validator cannot decode its
    views; a meshopt file is checked decoded too (:func:`without_meshopt`: its accessors' values,
    bounds and unit lengths then checked as well)."""
    files = [(f"{name}.glb", glb)]
    if b"EXT_meshopt_compression" in glb:
        files.append((f"{name}-decoded.glb", without_meshopt(glb)))
    paths = []
    for file, data in files:
        paths.append(tmp_path / file)
        paths[-1].write_bytes(data)
    for report in validate_glb(paths):
        assert report["errors"] == 0 and report["warnings"] == 0 and report["hints"] == 0, report
        # infos: the sample's tangents with no normal texture (the upload's own); the validator
        # cannot decode meshopt, so it sees no view in the binary chunk when all are compressed
        infos = {(m["code"], m["pointer"]) for m in report["messages"]} - UPLOADS_OWN
        if report["file"].endswith(f"{name}.glb") and b"EXT_meshopt_compression" in glb:
            at = chunks(glb)[0]["extensionsUsed"].index("EXT_meshopt_compression")
            infos -= {("UNSUPPORTED_EXTENSION", f"/extensionsUsed/{at}"), ("UNUSED_OBJECT", "/buffers/0")}
        assert not infos, report
