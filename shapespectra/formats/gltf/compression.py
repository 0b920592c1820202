"""Kept GLB assets compressed: the upload's geometry re-encoded, everything else as it was.

A kept GLB (:class:`.assets.GlbAsset`) asked for with ``compress="quantize"`` or ``"meshopt"`` is
written with its geometry in the encodings of :mod:`.export.glb` (its grid, :data:`GRID`, and
its packings) and everything else kept: materials, textures, samplers and images (their bytes),
nodes, skins, animations, cameras, extras. Each accessor of a mesh primitive moves to a buffer
view of its own:

* ``POSITION``: uint16 on the grid of its mesh's bounding box (one box per mesh, all its
  primitives on it), the dequantisation (translation and uniform scale) in a child node added
  under each node that uses the mesh: the node keeps its transform, children, name and
  animations, and the mesh moves one level down, to the child (instances each get one, all
  alike). Where that transform has no correct place the positions stay float32 and
  :attr:`GlbCompression.notes` says why: a skinned mesh (glTF ignores its node's transform), a
  mesh with morph targets (their displacements are in the positions' units), a node with
  extensions (GPU instancing places the mesh inside the node's transform), an accessor shared
  with another mesh or another use;
* ``NORMAL``: normalised int8, padded to 4 bytes; ``TANGENT``: normalised int8 (w stays +-1);
* ``TEXCOORD_n``: normalised uint16 where every coordinate is in [0, 1] (at most 0.5 / 65535
  off), else float32 as it was;
* indices: uint16 where they fit (below 65535, the restart value), else uint32; uint8 ones stay
  (``"meshopt"``: uint16, its codec's smallest);
* every other attribute (``COLOR_n``, ``JOINTS_n``, ``WEIGHTS_n``, morph targets, custom ones):
  the same bytes, each element padded to 4;
* an accessor that is sparse, in another buffer, or used outside the meshes too (a skin, an
  animation, an extension) stays in its own view, as it was.

``"meshopt"`` encodes each view made this way with ``EXT_meshopt_compression`` as
:class:`.export.glb.GlbEncoder` does: the vertex codec for attributes, the index codec for
triangle lists (it may rotate a triangle's corners, never its winding), the index sequence
codec for other indices; the views' decoded layout is a fallback buffer with no data. Views
that hold anything else (images, inverse bind matrices, animations) are copied byte for byte.

A :class:`GlbCompression` is made once per file and encoding: the accessors' new types, the new
JSON document and the encoded bytes of every view a filter does not change (UVs, colours,
indices, skins) are made then; :meth:`GlbCompression.write` encodes the positions, normals and
tangents a filter moved and joins the file.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from ...assets import AssetError, object_nbytes
from ...errors import ParameterError
from .container import (
    ARRAY_BUFFER,
    BYTE,
    COMPONENT_DTYPES,
    ELEMENT_ARRAY_BUFFER,
    FLOAT,
    UNSIGNED_BYTE,
    UNSIGNED_INT,
    UNSIGNED_SHORT,
    glb_file,
)
from .keeping import glb_chunks
from .writing import COMPRESSIONS, grid_step, meshoptimizer_module, position_grid, snorm8, unorm16

COMPRESSED = tuple(c for c in COMPRESSIONS if c != "none")
"""The encodings a kept GLB can be written in besides its own (``"quantize"``, ``"meshopt"``)."""

_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
_QUANTIZED = {"position", "normal", "tangent"}
"""The kinds of accessor whose types only ``KHR_mesh_quantization`` allows."""


@dataclass
class Moved:
    """An accessor moved to a buffer view of its own, and how it is written there.

    Attributes
    ----------
    index : the accessor
    kind : ``position``, ``normal``, ``tangent``, ``uv``, ``indices`` or ``copy`` (its bytes)
    component : its glTF component type as written; ``normalized`` whether it is normalised
    dtype : the written elements' NumPy type; ``width`` how many of them per element (padded)
    target : ``ARRAY_BUFFER`` or ``ELEMENT_ARRAY_BUFFER``
    mode : its ``EXT_meshopt_compression`` codec (``ATTRIBUTES``, ``TRIANGLES``, ``INDICES``)
    dynamic : written anew by every filter (positions, normals, tangents)
    mesh : for positions on a grid, the mesh whose box the grid spans
    data : for the others, the view's bytes (encoded for meshopt), made once
    """

    index: int
    kind: str
    component: int
    normalized: bool
    dtype: str
    width: int
    target: int
    mode: str
    dynamic: bool
    mesh: int | None = None
    data: bytes | None = None

    @property
    def stride(self) -> int:
        return np.dtype(self.dtype).itemsize * self.width


def _layout(gltf: dict, index: int) -> tuple[int, int, int, int]:
    """An accessor's first byte in the binary chunk, its stride, its element size and its count."""
    accessor = gltf["accessors"][index]
    view = gltf["bufferViews"][accessor["bufferView"]]
    size = np.dtype(COMPONENT_DTYPES[accessor["componentType"]]).itemsize * _WIDTHS[accessor["type"]]
    start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    return start, view.get("byteStride", size), size, accessor["count"]


def _values(gltf: dict, binary, index: int) -> np.ndarray:
    """Accessor ``index`` as ``(count, width)`` of its own type, a view into ``binary``."""
    accessor = gltf["accessors"][index]
    start, stride, _, count = _layout(gltf, index)
    dtype = np.dtype(COMPONENT_DTYPES[accessor["componentType"]])
    shape = (count, _WIDTHS[accessor["type"]])
    return np.ndarray(shape, dtype, binary, start, (stride, dtype.itemsize))


def _elements(gltf: dict, binary, index: int) -> np.ndarray:
    """Accessor ``index``'s elements as their bytes, ``(count, element size)`` uint8, a view."""
    start, stride, size, count = _layout(gltf, index)
    return np.ndarray((count, size), np.uint8, binary, start, (stride, 1))


class GlbCompression:
    """How a kept GLB is written in ``compress`` (see the module docstring), made once per file.

    Parameters
    ----------
    gltf : the file's JSON document; binary : its binary chunk
    compress : one of :data:`COMPRESSED`
    dynamic : the accessors a filter rewrites (:attr:`.assets.GlbAsset.rewritten_accessors`):
        encoded by every :meth:`write`, the others once, here

    Raises
    ------
    AssetError
        a file whose first buffer is not its binary chunk.
    ParameterError
        a ``compress`` not in :data:`COMPRESSED`.
    """

    def __init__(self, gltf: dict, binary, compress: str, dynamic: Collection[int] = frozenset()):
        if compress not in COMPRESSED:
            raise ParameterError("compress", f"a kept GLB is compressed as {' or '.join(COMPRESSED)}")
        buffers = gltf.get("buffers") or []
        if not buffers or "uri" in buffers[0]:
            raise AssetError("its first buffer is not the GLB's binary chunk")
        self.compress = compress
        self.notes: list[str] = []
        self._dynamic = set(dynamic)
        if compress == "meshopt":
            self._meshopt = meshoptimizer_module()  # a ParameterError naming the extra without it
        template = copy.deepcopy(gltf)
        uses, modes = _primitive_uses(template)
        outside = _uses_outside_meshes(template)
        movable = {i for i in uses if _movable(template, binary, i, uses[i], outside)}
        self._gridded = self._meshes_on_a_grid(template, uses, movable)
        self.moved = [self._decide(template, binary, i, uses[i], modes.get(i), i in dynamic) for i in movable]
        self.moved.sort(key=lambda m: m.index)
        for moved in self.moved:
            if not moved.dynamic and moved.kind != "position":
                moved.data = self._encode(moved, self._convert(moved, template, binary))
        self._template = json.dumps(self._document(template))
        self._json_nbytes = object_nbytes(json.loads(self._template))

    @classmethod
    def for_asset(cls, asset, compress: str) -> GlbCompression:
        """The compression of a :class:`.assets.GlbAsset`'s file (its filter's accessors dynamic)."""
        return cls(asset.gltf, asset.binary, compress, asset.rewritten_accessors)

    @property
    def nbytes(self) -> int:
        """Memory held: the encoded static views and the JSON document (its text, and as parsed
        for each write)."""
        return sum(len(m.data or b"") for m in self.moved) + len(self._template) + self._json_nbytes

    # -- deciding, once ------------------------------------------------------------------------

    def _meshes_on_a_grid(self, gltf: dict, uses: dict, movable: set[int]) -> dict[int, list[int]]:
        """The meshes whose positions go on a grid, each with the nodes that use it; a note for
        every other mesh with positions."""
        nodes = gltf.get("nodes", [])
        users: dict[int, list[int]] = {}
        for n, node in enumerate(nodes):
            if node.get("mesh") is not None:
                users.setdefault(node["mesh"], []).append(n)
        gridded = {}
        for m, mesh in enumerate(gltf.get("meshes", [])):
            primitives = mesh.get("primitives", [])
            positions = [
                p["attributes"]["POSITION"] for p in primitives if "POSITION" in p.get("attributes", {})
            ]
            if not positions:
                continue
            accessors = [gltf["accessors"][i] for i in positions]
            if not users.get(m):
                why = "no node uses it"
            elif any("skin" in nodes[n] for n in users[m]):
                why = "it is skinned: glTF ignores a skinned mesh's node transform, which holds the grid's"
            elif any(p.get("targets") for p in primitives):
                why = "its morph targets' displacements are in the positions' units"
            elif any(nodes[n].get("extensions") for n in users[m]):
                why = "a node using it has extensions the grid's transform would change"
            elif not all(
                i in movable and uses[i] == {("POSITION", m)} and _is(a, FLOAT, "VEC3")
                for i, a in zip(positions, accessors, strict=True)
            ):
                why = "its positions are shared with another mesh or use, sparse, or not float32"
            else:
                gridded[m] = users[m]
                continue
            self.notes.append(f"mesh {m}: positions kept float32 ({why}); its other attributes compressed")
        return gridded

    def _decide(self, gltf: dict, binary, index: int, roles: set, modes: set | None, dynamic: bool) -> Moved:
        accessor = gltf["accessors"][index]
        component, width = accessor["componentType"], _WIDTHS[accessor["type"]]
        names = {name for name, _ in roles}
        meshopt = self.compress == "meshopt"
        if names == {"indices"}:
            top = int(_values(gltf, binary, index).max()) if accessor["count"] else 0
            if component == UNSIGNED_BYTE and not meshopt:
                kind_type = (UNSIGNED_BYTE, "u1")
            else:
                kind_type = (UNSIGNED_SHORT, "<u2") if top < 65535 else (UNSIGNED_INT, "<u4")
            triangles = modes == {4} and accessor["count"] % 3 == 0
            return Moved(
                index,
                "indices",
                kind_type[0],
                False,
                kind_type[1],
                1,
                ELEMENT_ARRAY_BUFFER,
                "TRIANGLES" if triangles else "INDICES",
                dynamic,
            )
        raw = not accessor.get("normalized") and component == FLOAT
        attribute = dict(target=ARRAY_BUFFER, mode="ATTRIBUTES", dynamic=dynamic)
        if len(roles) == 1 and next(iter(roles))[1] in self._gridded and names == {"POSITION"}:
            return Moved(
                index, "position", UNSIGNED_SHORT, False, "<u2", 4, mesh=next(iter(roles))[1], **attribute
            )
        if names == {"NORMAL"} and raw and width == 3:
            return Moved(index, "normal", BYTE, True, "i1", 4, **attribute)
        if names == {"TANGENT"} and raw and width == 4:
            return Moved(index, "tangent", BYTE, True, "i1", 4, **attribute)
        if names == {"TEXCOORD"} and raw and width == 2 and not dynamic:
            uv = _values(gltf, binary, index)
            if np.all((uv >= 0) & (uv <= 1)):  # NaN fails both
                return Moved(index, "uv", UNSIGNED_SHORT, True, "<u2", 2, **attribute)
        size = _layout(gltf, index)[2]
        return Moved(
            index, "copy", component, bool(accessor.get("normalized")), "u1", -(-size // 4) * 4, **attribute
        )

    def _document(self, gltf: dict) -> dict:
        """The JSON of every write: the moved accessors' types and views, the views kept, renumbered,
        the grid's nodes, the buffers and extensions; the numbers of each write filled in by it."""
        moved = {m.index: m for m in self.moved}
        # every part of the document that may name a view: the accessors kept and all but the views
        # and buffers themselves
        parts = [a for i, a in enumerate(gltf.get("accessors", [])) if i not in moved]
        parts += [value for key, value in gltf.items() if key not in ("accessors", "bufferViews", "buffers")]
        referenced: set[int] = set()
        for part in parts:
            _views_in(part, referenced)
        views = gltf.get("bufferViews", [])
        self._kept = sorted(referenced)
        renumber = {old: new for new, old in enumerate(self._kept)}
        for part in parts:
            _renumber(part, renumber)
        new_views = [copy.deepcopy(views[v]) for v in self._kept]
        for m in self.moved:
            accessor = gltf["accessors"][m.index]
            accessor["bufferView"] = len(new_views)
            accessor.pop("byteOffset", None)
            accessor["componentType"] = m.component
            if m.normalized:
                accessor["normalized"] = True
            else:
                accessor.pop("normalized", None)
            if m.kind != "copy":
                accessor.pop("min", None)
                accessor.pop("max", None)
            view = {"buffer": 0, "byteLength": m.stride * accessor["count"], "target": m.target}
            if m.target == ARRAY_BUFFER:
                view["byteStride"] = m.stride
            new_views.append(view)
        gltf["bufferViews"] = new_views
        # the grid's transform: a child of each node that uses a gridded mesh holds the mesh
        nodes = gltf.get("nodes", [])
        self._grid_nodes: dict[int, list[int]] = {}
        for mesh, users in self._gridded.items():
            for n in users:
                node = nodes[n]
                del node["mesh"]
                name = node.get("name", f"node {n}")
                nodes.append({"name": f"{name} (dequantised)", "mesh": mesh})
                node["children"] = [*node.get("children", []), len(nodes) - 1]
                self._grid_nodes.setdefault(mesh, []).append(len(nodes) - 1)
        used = list(gltf.get("extensionsUsed", []))
        required = list(gltf.get("extensionsRequired", []))
        wanted = []
        if any(m.kind in _QUANTIZED for m in self.moved):
            wanted.append("KHR_mesh_quantization")
        if self.compress == "meshopt" and self.moved:
            wanted.append("EXT_meshopt_compression")
            gltf["buffers"].append(
                {"byteLength": 0, "extensions": {"EXT_meshopt_compression": {"fallback": True}}}
            )
        for extension in wanted:
            used += [extension] if extension not in used else []
            required += [extension] if extension not in required else []
        if used:
            gltf["extensionsUsed"] = used
        if required:
            gltf["extensionsRequired"] = required
        return gltf

    # -- writing, per filter ---------------------------------------------------------------------

    def _convert(self, m: Moved, gltf: dict, binary) -> np.ndarray:
        """The view of ``m`` in its written type, ``(count, width)`` (positions: :meth:`write`)."""
        if m.kind == "normal" or m.kind == "tangent":
            return snorm8(_values(gltf, binary, m.index).astype(np.float32))
        if m.kind == "uv":
            return unorm16(_values(gltf, binary, m.index))
        if m.kind == "indices":
            return _values(gltf, binary, m.index).astype(m.dtype)
        elements = _elements(gltf, binary, m.index)
        padded = np.zeros((len(elements), m.width), np.uint8)
        padded[:, : elements.shape[1]] = elements
        return padded

    def _encode(self, m: Moved, array: np.ndarray) -> bytes:
        """A view's bytes: raw, or encoded by its meshopt codec."""
        array = np.ascontiguousarray(array)
        if self.compress != "meshopt":
            return array.tobytes()
        meshopt = self._meshopt
        if m.target == ARRAY_BUFFER:
            meshopt.encode_vertex_version(0)  # EXT_meshopt_compression's vertex codec
            return meshopt.encode_vertex_buffer(
                array.view(np.uint8).reshape(len(array), -1), len(array), m.stride
            )
        indices = array.ravel().astype(np.uint32)
        vertices = int(indices.max()) + 1 if indices.size else 0
        if m.mode == "TRIANGLES":
            meshopt.encode_index_version(1)
            return meshopt.encode_index_buffer(indices, indices.size, vertices)
        return meshopt.encode_index_sequence(indices, indices.size, vertices)

    def write(self, gltf: dict, binary) -> bytes:
        """The GLB of a kept file's JSON ``gltf`` and binary chunk ``binary`` as a filter wrote them
        (:meth:`.assets.GlbAsset.write`: every accessor where it was, float32), compressed."""
        doc = json.loads(self._template)
        payloads: dict[int, bytes] = {}
        for mesh, children in self._grid_nodes.items():
            on_grid = [m for m in self.moved if m.kind == "position" and m.mesh == mesh]
            points = [np.ascontiguousarray(_values(gltf, binary, m.index), np.float32) for m in on_grid]
            bounds = [_bounds(p) for p in points]
            low = np.min([b[0] for b in bounds], axis=0)
            high = np.max([b[1] for b in bounds], axis=0)
            for m, p, own in zip(on_grid, points, bounds, strict=True):
                grid, step, _ = position_grid(p, low, high)
                # the grid's bounds are the positions' on the grid (the rounding is monotonic)
                corners = position_grid(own, low, high)[0]
                accessor = doc["accessors"][m.index]
                accessor["min"], accessor["max"] = corners[:, :3].astype(int).tolist()
                payloads[m.index] = self._encode(m, grid)
            step = grid_step(low, high)
            for child in children:
                doc["nodes"][child]["translation"] = low.astype(float).tolist()
                doc["nodes"][child]["scale"] = [float(step)] * 3
        for m in self.moved:
            if m.index in payloads:
                continue
            if m.data is not None:
                payloads[m.index] = m.data
                continue
            payloads[m.index] = self._encode(m, self._convert(m, gltf, binary))
        kinds = {m.index: m.kind for m in self.moved}
        for index in self._dynamic:  # a float32 position of a mesh off the grid: its bounds as written
            if kinds.get(index, "copy") == "copy":
                for key in ("min", "max"):
                    if key in gltf["accessors"][index]:
                        doc["accessors"][index][key] = gltf["accessors"][index][key]
        return glb_file(doc, self._join(doc, gltf, binary, payloads))

    def _join(self, doc: dict, gltf: dict, binary, payloads: dict[int, bytes]) -> bytes:
        """The binary chunk: the kept views (each at its old offset's place modulo 4, so that
        its accessors stay aligned), then the moved ones; their offsets and lengths set in ``doc``."""
        views = doc["bufferViews"]
        pieces, at = [], 0
        source = memoryview(binary)
        for new, old in enumerate(self._kept):
            original = gltf["bufferViews"][old]
            if original.get("buffer", 0) != 0:
                continue  # another buffer's view: as it was
            start = original.get("byteOffset", 0)
            pad = (start - at) % 4
            pieces += [b"\0" * pad, source[start : start + original["byteLength"]]]
            at += pad
            views[new]["byteOffset"] = at
            at += original["byteLength"]
        meshopt = self.compress == "meshopt"
        fallback = len(doc["buffers"]) - 1
        decoded = 0
        for m in self.moved:
            data = payloads[m.index]
            pad = -at % 4
            pieces += [b"\0" * pad, data]
            at += pad
            view = views[doc["accessors"][m.index]["bufferView"]]
            if meshopt:
                view["buffer"] = fallback
                view["byteOffset"] = decoded
                view["extensions"] = {
                    "EXT_meshopt_compression": {
                        "buffer": 0,
                        "byteOffset": at,
                        "byteLength": len(data),
                        "byteStride": m.stride,
                        "count": doc["accessors"][m.index]["count"],
                        "mode": m.mode,
                    }
                }
                decoded += view["byteLength"] + (-view["byteLength"] % 4)
            else:
                view["byteOffset"] = at
            at += len(data)
        pieces.append(b"\0" * (-at % 4))
        at += -at % 4
        doc["buffers"][0]["byteLength"] = at
        if meshopt and self.moved:
            doc["buffers"][fallback]["byteLength"] = decoded
        return b"".join(pieces)


def compress_glb(source: bytes, compress: str) -> tuple[bytes, list[str]]:
    """A kept GLB file ``source`` as it is (no filter) in ``compress`` (one of
    :data:`COMPRESSED`), and the notes of what stayed uncompressed."""
    gltf, binary = glb_chunks(source)
    compression = GlbCompression(gltf, binary, compress)
    return compression.write(gltf, binary), compression.notes


def _bounds(points: np.ndarray) -> np.ndarray:
    """The per-axis minimum and maximum ``(2, 3)`` of ``points`` ``(k, 3)`` (column by column:
    NumPy's reduction over the first axis of a narrow array is 20 times slower)."""
    return np.array(
        [[column.min() for column in points.T], [column.max() for column in points.T]], points.dtype
    )


def _is(accessor: dict, component: int, kind: str) -> bool:
    return (
        accessor.get("componentType") == component
        and accessor.get("type") == kind
        and not accessor.get("normalized")
    )


def _primitive_uses(gltf: dict) -> tuple[dict[int, set], dict[int, set]]:
    """Each accessor the meshes' primitives use, with its uses (``(role, mesh)``: role
    ``POSITION``, ``NORMAL``, ``TANGENT``, ``TEXCOORD``, ``indices``, ``attribute`` for every other
    attribute, ``target`` for a morph target's), and the primitive modes its indices draw."""
    uses: dict[int, set] = {}
    modes: dict[int, set] = {}
    for m, mesh in enumerate(gltf.get("meshes", [])):
        for primitive in mesh.get("primitives", []):
            for name, index in primitive.get("attributes", {}).items():
                role = name if name in ("POSITION", "NORMAL", "TANGENT") else name.split("_")[0]
                role = role if role in ("POSITION", "NORMAL", "TANGENT", "TEXCOORD") else "attribute"
                uses.setdefault(index, set()).add((role, m))
            for target in primitive.get("targets", []):
                for index in target.values():
                    uses.setdefault(index, set()).add(("target", m))
            if "indices" in primitive:
                uses.setdefault(primitive["indices"], set()).add(("indices", m))
                modes.setdefault(primitive["indices"], set()).add(primitive.get("mode", 4))
    return uses, modes


def _uses_outside_meshes(gltf: dict) -> set[int]:
    """Accessors used by skins, animations or node extensions (GPU instancing's attributes)."""
    found = {skin["inverseBindMatrices"] for skin in gltf.get("skins", []) if "inverseBindMatrices" in skin}
    for animation in gltf.get("animations", []):
        for sampler in animation.get("samplers", []):
            found |= {sampler.get("input"), sampler.get("output")}
    for node in gltf.get("nodes", []):
        for extension in (node.get("extensions") or {}).values():
            if isinstance(extension, dict):
                found |= set((extension.get("attributes") or {}).values())
    return found


def _movable(gltf: dict, binary, index: int, roles: set, outside: set[int]) -> bool:
    """Whether accessor ``index`` can move to a view of its own: read from the binary chunk (no
    sparse, no other buffer), a type a primitive may use, every use a primitive's, one kind of use."""
    accessor = gltf["accessors"][index]
    if index in outside or accessor.get("sparse") or "bufferView" not in accessor:
        return False
    if accessor.get("componentType") not in COMPONENT_DTYPES or accessor.get("type") not in _WIDTHS:
        return False
    if {name for name, _ in roles} & {"indices"} and len({name for name, _ in roles}) > 1:
        return False
    if "indices" in {name for name, _ in roles} and (
        accessor["type"] != "SCALAR"
        or accessor["componentType"] not in (UNSIGNED_BYTE, UNSIGNED_SHORT, UNSIGNED_INT)
    ):
        return False
    view = gltf["bufferViews"][accessor["bufferView"]]
    if view.get("buffer", 0) != 0 or accessor.get("count", 0) < 1:
        return False
    start, stride, size, count = _layout(gltf, index)
    end = min(view.get("byteOffset", 0) + view.get("byteLength", 0), len(binary))
    return start + stride * (count - 1) + size <= end


def _views_in(value, found: set[int]) -> None:
    """Every buffer view ``value`` (a part of the JSON) refers to (``"bufferView"``, not in extras)."""
    if isinstance(value, dict):
        for key, item in value.items():
            if key == "bufferView" and isinstance(item, int):
                found.add(item)
            elif key != "extras":
                _views_in(item, found)
    elif isinstance(value, list):
        for item in value:
            _views_in(item, found)


def _renumber(value, renumber: dict[int, int]) -> None:
    """Point every ``"bufferView"`` in ``value`` at its view's new index."""
    if isinstance(value, dict):
        for key, item in value.items():
            if key == "bufferView" and isinstance(item, int):
                value[key] = renumber[item]
            elif key != "extras":
                _renumber(item, renumber)
    elif isinstance(value, list):
        for item in value:
            _renumber(item, renumber)
