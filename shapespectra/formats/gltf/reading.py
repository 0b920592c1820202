"""glTF 2.0: GLB (binary, read from the stream) and glTF JSON (its buffers as ``data:`` URIs, or
files of the zip it came in); the scene flattened into one mesh in world space.

Before any buffer is decoded, the document is checked against the read's limits: its nodes,
primitives, accessors and images, the primitives as the scene places them (instancing counts
each placement) and the vertices and faces they come to, every accessor within its buffer view
and all of them decoding to no more than the upload limit, the node hierarchy (a forest of at
most :data:`~shapespectra.intake.limits.MAX_SCENE_DEPTH` levels, no node with two parents, no cycle) and the
pixels each embedded image declares (an image of no known format is refused).

The geometry's sparse accessors (a POSITION or indices accessor whose ``sparse`` substitution
moves some of its elements) are substituted here, bounds checked, before trimesh's reader, which
ignores ``sparse``, reads the document (:func:`without_sparse`).
"""

from __future__ import annotations

import base64
import io
import json
import struct

import numpy as np

from ...errors import MeshError
from ...intake.files import Files
from ...intake.images import check_image
from ...intake.limits import MAX_SCENE_DEPTH, ReadLimits
from .._reading import RawMesh, Source
from .._trimesh import scene_arrays
from . import container as glb
from .container import COMPONENT_DTYPES, INDEX_DTYPES

IMAGE_HEAD_BYTES = 1 << 18
"""Bytes of an image read to learn its size (a JPEG's header may follow tens of KB of metadata)."""


def parse_json(text: bytes) -> dict:
    """A glTF's JSON document; raises :class:`MeshError` for one that does not parse or nests too deep."""
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise MeshError(f"not a glTF file: its JSON does not parse ({exc})") from None
    except RecursionError:
        raise MeshError("not a usable glTF file: its JSON nests deeper than a reader can follow") from None
    if not isinstance(doc, dict):
        raise MeshError("not a glTF file: its JSON is not an object")
    return doc


def glb_chunks(source: Source) -> tuple[dict, int, int]:
    """A GLB's JSON document and where its binary chunk starts and how long it is (0, 0 without one)."""
    try:
        json_length, offset = glb.read_head(source.head, source.size)
    except glb.NotAGlb as exc:
        raise MeshError(str(exc)) from None
    source.stream.seek(glb.HEADER_BYTES + glb.CHUNK_HEADER_BYTES)
    doc = parse_json(source.stream.read(json_length))
    if offset + glb.CHUNK_HEADER_BYTES > source.size:
        return doc, 0, 0
    source.stream.seek(offset)
    bin_length, bin_type = struct.unpack("<II", source.stream.read(glb.CHUNK_HEADER_BYTES))
    if bin_type != glb.BIN_CHUNK:
        return doc, 0, 0
    begin = offset + glb.CHUNK_HEADER_BYTES
    return doc, begin, min(bin_length, source.size - begin)


def check_document(doc: dict, limits: ReadLimits) -> None:
    """Refuse a document past the limits (the module docstring), before anything is expanded."""
    nodes = _list(doc, "nodes")
    meshes = _list(doc, "meshes")
    accessors = _list(doc, "accessors")
    limits.check_count("nodes", len(nodes), "max_gltf_nodes")
    limits.check_count("accessors", len(accessors), "max_gltf_accessors")
    primitives = [_list(mesh, "primitives") for mesh in meshes]
    limits.check_count("mesh primitives", sum(map(len, primitives)), "max_gltf_primitives")
    limits.check_count("images", len(_list(doc, "images")), "max_gltf_images")
    _check_accessors(accessors, _list(doc, "bufferViews"), limits)
    parent: dict[int, int] = {}
    for index, node in enumerate(nodes):
        for child in _list(node, "children"):
            if not isinstance(child, int) or not 0 <= child < len(nodes) or child == index:
                raise MeshError(f"node {index} of the glTF has a child {child!r} that is no other node")
            if child in parent:
                raise MeshError(
                    f"node {child} of the glTF has two parents (nodes {parent[child]} and {index})"
                )
            parent[child] = index
    _check_depth(parent, len(nodes))
    scenes = _list(doc, "scenes")
    roots = [i for scene in scenes for i in _list(scene, "nodes")]
    for root in roots:
        if not isinstance(root, int) or not 0 <= root < len(nodes):
            raise MeshError(f"a scene of the glTF names a node {root!r} that does not exist")
        if root in parent:
            raise MeshError(
                f"a scene of the glTF places node {root}, which is a child of node {parent[root]}"
            )
    if not scenes:
        roots = [i for i in range(len(nodes)) if i not in parent]
    instances = corners = faces = 0
    stack = list(dict.fromkeys(roots))
    while stack:
        node = nodes[stack.pop()]
        mesh = node.get("mesh") if isinstance(node, dict) else None
        if isinstance(mesh, int) and 0 <= mesh < len(meshes):
            for primitive in primitives[mesh]:
                instances += 1
                count = _count(accessors, _get(_get(primitive, "attributes"), "POSITION"))
                corners += count
                indices = _get(primitive, "indices")
                faces += (_count(accessors, indices) if indices is not None else count) // 3
        stack += _list(node, "children")
    limits.check_count("mesh primitives as its scene places them", instances, "max_gltf_instances")
    limits.check_declared("the glTF's scene places", corners, faces=faces)


COMPONENT_BYTES = {component: int(dtype[-1]) for component, dtype in COMPONENT_DTYPES.items()}
TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def _check_accessors(accessors: list, views: list, limits: ReadLimits) -> None:
    """Every accessor as the specification bounds it (its elements within its buffer view, a
    byte stride of 4 to 252 bytes and at least one element), and all of them together decoding
    to no more than ``limits.max_inflated_bytes``: the reader decodes every accessor, used or
    not, and a stride of one byte would make a view of a megabyte decode to 64 of them."""
    decoded = 0
    for index, accessor in enumerate(accessors):
        if not isinstance(accessor, dict):
            raise MeshError(f"accessor {index} of the glTF is not an object")
        count = accessor.get("count", 0)
        size = COMPONENT_BYTES.get(accessor.get("componentType"), 0) * TYPE_COMPONENTS.get(
            accessor.get("type"), 0
        )
        if not isinstance(count, int) or count < 0 or not size:
            raise MeshError(f"accessor {index} of the glTF has no valid count, component type and type")
        decoded += count * size
        view = accessor.get("bufferView")
        if view is None or count == 0:
            continue
        if not isinstance(view, int) or not 0 <= view < len(views) or not isinstance(views[view], dict):
            raise MeshError(f"accessor {index} of the glTF names a buffer view {view!r} that does not exist")
        stride = views[view].get("byteStride", size)
        offset, length = accessor.get("byteOffset", 0), views[view].get("byteLength", 0)
        if not all(isinstance(v, int) for v in (stride, offset, length)):
            raise MeshError(
                f"accessor {index} of the glTF or its buffer view has an offset or length that is no integer"
            )
        explicit = "byteStride" in views[view]
        if stride < size or explicit and not (4 <= stride <= 252 and stride % 4 == 0):
            raise MeshError(
                f"accessor {index} of the glTF has a byte stride of {stride} for elements of {size} bytes "
                "(the specification allows multiples of 4 from 4 to 252, and no less than an element)"
            )
        if offset < 0 or offset + stride * (count - 1) + size > length:
            raise MeshError(f"accessor {index} of the glTF runs past the end of its buffer view {view}")
    if decoded > limits.max_inflated_bytes:
        raise MeshError(
            f"the glTF's accessors decode to {decoded:,} bytes, more than the limit of "
            f"{limits.max_inflated_bytes:,} (MAX_UPLOAD_BYTES counts what a file decodes to)"
        )


def _check_depth(parent: dict[int, int], count: int) -> None:
    """Refuse a hierarchy deeper than :data:`MAX_SCENE_DEPTH`, or with a cycle (a chain of parents
    that never ends)."""
    depth: dict[int, int] = {}
    for start in range(count):
        chain = []
        node = start
        while node not in depth and node in parent and len(chain) <= MAX_SCENE_DEPTH:
            chain.append(node)
            node = parent[node]
        below = depth.get(node, 0 if node not in parent else MAX_SCENE_DEPTH + 1)
        for level, member in enumerate(reversed(chain), start=1):
            depth[member] = below + level
        if depth.get(start, 0) > MAX_SCENE_DEPTH:
            raise MeshError(
                f"the glTF's node hierarchy is more than {MAX_SCENE_DEPTH} levels deep, or has a cycle "
                f"(node {start})"
            )


def check_images(doc: dict, limits: ReadLimits, binary_at, files: Files) -> None:
    """Refuse images past ``limits.max_image_pixels``, or of no image format known
    (:func:`~..images.check_image`); ``binary_at(offset, length)`` reads the GLB's binary chunk
    (``None`` for a glTF JSON)."""
    views = _list(doc, "bufferViews")
    for index, image in enumerate(_list(doc, "images")):
        data = _image_head(image, views, binary_at, files)
        if data is not None:
            name = _get(image, "name")
            label = f"{index} ({name!r})" if isinstance(name, str) and name else str(index)
            check_image(f"{label} of the glTF", data, limits.max_image_pixels)


def _image_head(image, views: list, binary_at, files: Files) -> bytes | None:
    if not isinstance(image, dict):
        return None
    uri = image.get("uri")
    if isinstance(uri, str):
        if uri.startswith("data:"):
            payload = uri.split(",", 1)[-1]
            cut = IMAGE_HEAD_BYTES // 3 * 4
            try:
                return base64.b64decode(payload[:cut] + "=" * (-len(payload[:cut]) % 4))
            except ValueError:
                return None
        return files.get(uri)[:IMAGE_HEAD_BYTES]
    view = image.get("bufferView")
    if (
        binary_at is not None
        and isinstance(view, int)
        and 0 <= view < len(views)
        and isinstance(views[view], dict)
    ):
        if views[view].get("buffer", 0) == 0:
            offset = int(views[view].get("byteOffset", 0))
            return binary_at(offset, min(int(views[view].get("byteLength", 0)), IMAGE_HEAD_BYTES))
    return None


def _list(owner, key: str) -> list:
    value = owner.get(key, []) if isinstance(owner, dict) else []
    if not isinstance(value, list):
        raise MeshError(f"the glTF's {key!r} is not a list")
    return value


def _get(owner, key: str):
    return owner.get(key) if isinstance(owner, dict) else None


def _count(accessors: list, index) -> int:
    if (
        not isinstance(index, int)
        or not 0 <= index < len(accessors)
        or not isinstance(accessors[index], dict)
    ):
        return 0
    count = accessors[index].get("count", 0)
    return count if isinstance(count, int) and count > 0 else 0


def geometry_accessors(doc: dict) -> list[int]:
    """The accessors the geometry is read from: every primitive's POSITION and indices."""
    found = set()
    for mesh in _list(doc, "meshes"):
        for primitive in _list(mesh, "primitives"):
            for index in (_get(_get(primitive, "attributes"), "POSITION"), _get(primitive, "indices")):
                if isinstance(index, int):
                    found.add(index)
    return sorted(found)


def without_sparse(doc: dict, view_bytes) -> dict | None:
    """``doc`` with the sparse substitution applied to the geometry's sparse accessors, or ``None``
    when it has none (trimesh's reader ignores ``sparse``: the positions a file moves that way
    stayed where the base values, or zeros, put them).

    Each such accessor's values (its buffer view's, or zeros without one), with the sparse
    ``values`` put at the sparse ``indices`` (glTF 2.0, 3.6.2.3: strictly increasing, each below
    the accessor's count, checked), go into a new ``data:`` buffer of their own that the accessor
    then reads; ``view_bytes(view)`` gives a buffer view's bytes. Sparse accessors the geometry
    does not read (morph targets, which the reader leaves out) stay as they are.
    """
    accessors, views = _list(doc, "accessors"), _list(doc, "bufferViews")
    sparse = [
        i
        for i in geometry_accessors(doc)
        if 0 <= i < len(accessors) and isinstance(accessors[i], dict) and "sparse" in accessors[i]
    ]
    if not sparse:
        return None
    accessors, views = list(accessors), list(views)
    blob = bytearray()
    for index in sparse:
        accessor = accessors[index]
        values = _dense_values(index, accessor, views, view_bytes)
        views.append(
            {"buffer": len(_list(doc, "buffers")), "byteOffset": len(blob), "byteLength": len(values)}
        )
        accessors[index] = {
            **{k: v for k, v in accessor.items() if k not in ("sparse", "byteOffset")},
            "bufferView": len(views) - 1,
        }
        blob += values + b"\0" * (-len(values) % 4)
    uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(blob)).decode()
    buffers = [*_list(doc, "buffers"), {"byteLength": len(blob), "uri": uri}]
    return {**doc, "accessors": accessors, "bufferViews": views, "buffers": buffers}


def _dense_values(index: int, accessor: dict, views: list, view_bytes) -> bytes:
    """The ``count`` elements of a sparse accessor, tightly packed, the substitution applied."""
    # (its count, types and base values within their view were checked by _check_accessors)
    count = accessor["count"]
    size = COMPONENT_BYTES[accessor["componentType"]] * TYPE_COMPONENTS[accessor["type"]]
    rows = np.zeros((count, size), np.uint8)
    if accessor.get("bufferView") is not None and count:
        view = accessor["bufferView"]
        stride = views[view].get("byteStride", size)
        raw = np.frombuffer(view_bytes(view), np.uint8)
        start = accessor.get("byteOffset", 0)
        rows[:] = np.lib.stride_tricks.as_strided(raw[start:], (count, size), (stride, 1))
    sparse = accessor["sparse"]
    wrong = f"accessor {index} of the glTF has a sparse substitution that "
    n = sparse.get("count") if isinstance(sparse, dict) else None
    if not isinstance(n, int) or not 1 <= n <= count:
        raise MeshError(wrong + f"does not count 1 to {count:,} elements")
    indices, values = _get(sparse, "indices"), _get(sparse, "values")
    kind = INDEX_DTYPES.get(_get(indices, "componentType"))  # (as any indices: glTF 2.0, 3.6.2.3)
    if kind is None or not isinstance(values, dict):
        raise MeshError(wrong + "has no indices of unsigned bytes, shorts or ints, or no values")
    at = np.frombuffer(_sparse_part(indices, n * np.dtype(kind).itemsize, views, view_bytes, wrong), kind)
    at = at.astype(np.int64)
    if np.any(at >= count) or np.any(np.diff(at) <= 0):
        raise MeshError(
            wrong + f"names elements that are not strictly increasing below its count of {count:,}"
        )
    rows[at] = np.frombuffer(_sparse_part(values, n * size, views, view_bytes, wrong), np.uint8).reshape(
        n, size
    )
    return rows.tobytes()


def _sparse_part(part: dict, length: int, views: list, view_bytes, wrong: str) -> bytes:
    """The ``length`` bytes of a sparse accessor's indices or values, within their buffer view."""
    view, offset = part.get("bufferView"), part.get("byteOffset", 0)
    if not isinstance(view, int) or not 0 <= view < len(views) or not isinstance(views[view], dict):
        raise MeshError(wrong + f"names a buffer view {view!r} that does not exist")
    data = view_bytes(view)
    if not isinstance(offset, int) or offset < 0 or offset + length > len(data):
        raise MeshError(wrong + f"runs past the end of its buffer view {view}")
    return data[offset : offset + length]


def view_reader(doc: dict, binary_at, files: Files):
    """``view_bytes(view)``: a buffer view's bytes, from the GLB's binary chunk (``binary_at``) or
    a buffer's ``data:`` URI or file (each buffer decoded once); raises :class:`MeshError` for a
    view past its buffer."""
    buffers, views = _list(doc, "buffers"), _list(doc, "bufferViews")
    decoded: dict[int, bytes] = {}

    def view_bytes(index: int) -> bytes:
        view = views[index] if 0 <= index < len(views) and isinstance(views[index], dict) else {}
        buffer, offset, length = view.get("buffer", 0), view.get("byteOffset", 0), view.get("byteLength", 0)
        if not all(isinstance(v, int) for v in (buffer, offset, length)) or not 0 <= buffer < len(buffers):
            raise MeshError(f"buffer view {index} of the glTF names no buffer")
        uri = _get(buffers[buffer], "uri")
        if uri is None and binary_at is not None and buffer == 0:
            data = binary_at(offset, length)
        else:
            if buffer not in decoded:
                decoded[buffer] = _buffer_data(uri, buffer, files)
            data = decoded[buffer][offset : offset + length]
        if offset < 0 or len(data) != length:
            raise MeshError(f"buffer view {index} of the glTF runs past the end of its buffer {buffer}")
        return data

    return view_bytes


def _buffer_data(uri, index: int, files: Files) -> bytes:
    if not isinstance(uri, str):
        raise MeshError(
            f"buffer {index} of the glTF has no data (no uri, and it is not a GLB's binary chunk)"
        )
    if uri.startswith("data:"):
        try:
            return base64.b64decode(uri.split(",", 1)[-1], validate=False)
        except ValueError:
            raise MeshError(f"buffer {index} of the glTF is a data: URI that is not base64") from None
    return files.get(uri)


def read_glb(source: Source, limits: ReadLimits) -> RawMesh:
    doc, bin_start, bin_length = glb_chunks(source)
    check_document(doc, limits)

    def binary_at(offset: int, length: int) -> bytes:
        if offset < 0 or offset >= bin_length:
            return b""
        source.stream.seek(bin_start + offset)
        return source.stream.read(min(length, bin_length - offset))

    check_images(doc, limits, binary_at, source.files)
    dense = without_sparse(doc, view_reader(doc, binary_at, source.files))
    if dense is not None:  # (a GLB of the new document and the same binary chunk)
        stream = io.BytesIO(glb.glb_file(dense, binary_at(0, bin_length) if bin_length else None))
        return RawMesh(*scene_arrays(stream, "glb", source.files))
    source.stream.seek(0)
    return RawMesh(*scene_arrays(source.stream, "glb", source.files))


def read_gltf(source: Source, limits: ReadLimits) -> RawMesh:
    data = source.data()
    doc = parse_json(data)
    check_document(doc, limits)
    check_images(doc, limits, None, source.files)
    dense = without_sparse(doc, view_reader(doc, None, source.files))
    if dense is not None:
        data = json.dumps(dense).encode()
    return RawMesh(*scene_arrays(io.BytesIO(data), "gltf", source.files))
