"""Assets kept whole: the filtered shape written back into the file it came from.

The flow runs on the cleaned mesh, whose vertices were merged by position (:mod:`.mesh`): UV,
colour and normal seams split one surface point into several vertices of a file, and the flow
must not tear them apart. An asset, the uploaded file itself, keeps everything else: its vertex
layout, its materials and textures, its nodes. :class:`GlbAsset` moves each of the file's own
vertices to the filtered position of the cleaned vertex at its place (the merge is by position,
so every vertex of the file finds the one it was merged into, and the vertices of a seam move
together), recomputes the normals and leaves every other byte of the binary chunk as it was; in
the JSON only the positions' ``min`` and ``max`` change.

Formats: GLB (:class:`GlbAsset`), OBJ with UVs, normals or materials (:class:`ObjAsset`), a zip
of an OBJ with its MTL and textures (:class:`ZippedObjAsset`), PLY with vertex properties
beyond x, y, z (:class:`PlyAsset`). STL holds nothing but geometry.

Reading a file is done once, where the upload is read (:func:`examine`): what the writer learnt
(where each file vertex goes, where its numbers are) is its :class:`Plan`, kept beside the file,
and :func:`asset_from_plan` makes a writer of the two without reading the file's geometry again:
the process that writes results (the API's re-filters) never parses an upload. Each writer's
``nbytes`` is the memory it holds: the file, its parsed JSON, the plan's arrays.

In a GLB a scene of several nodes is one shape, as the reader sees it
(every primitive in world space, node transforms applied); positions are written back in each
node's local space. A mesh used by several nodes (instancing) is written for the first node that
uses it; tangents are recomputed from the new positions and normals and the UVs (kept where
there is no float32 TEXCOORD_0 and NORMAL, saying so); skins and morph targets are kept as they
were (the skin's bind pose is what is filtered). What cannot be kept this way is said in :attr:`GlbAsset.notes`, and a file that
cannot be kept at all raises :class:`AssetError` (the caller writes bare geometry instead). A
kept GLB is written compressed by :mod:`.asset_compression` (``GlbAsset.write(filtered, compression)``).
"""

from __future__ import annotations

import io
import json
import re
import struct
import sys
import zipfile
from dataclasses import dataclass
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from . import glb
from .errors import ShapeSpectraError
from .intake.files import read_member
from .operators import vertex_normals

if TYPE_CHECKING:
    from .asset_compression import GlbCompression

FLOAT = 5126


class AssetError(ShapeSpectraError):
    """An asset that cannot be written back with its own layout."""


@dataclass
class Plan:
    """What a writer learnt of a file when it read it, so that it writes the file again, in
    another process, without reading it a second time (no parsing, no vertex search).

    Attributes
    ----------
    format : the writer's format (a key of :data:`ASSET_WRITERS`)
    meta : JSON-able facts (offsets, accessor indices, notes)
    arrays : named integer arrays (where each file vertex goes, line spans)
    """

    format: str
    meta: dict
    arrays: dict[str, np.ndarray]

    def to_bytes(self) -> bytes:
        """A JSON header (its length first, 4 bytes) and the arrays' raw little-endian bytes."""
        header = {
            "format": self.format,
            "meta": self.meta,
            "arrays": [[name, a.dtype.str, list(a.shape)] for name, a in self.arrays.items()],
        }
        text = json.dumps(header).encode()
        blobs = [np.ascontiguousarray(a, a.dtype.newbyteorder("<")).tobytes() for a in self.arrays.values()]
        return struct.pack("<I", len(text)) + text + b"".join(blobs)

    @classmethod
    def from_bytes(cls, data: bytes) -> Plan:
        (length,) = struct.unpack_from("<I", data, 0)
        header = json.loads(bytes(data[4 : 4 + length]))
        arrays, offset = {}, 4 + length
        for name, dtype, shape in header["arrays"]:
            dtype = np.dtype(dtype).newbyteorder("<")
            count = int(np.prod(shape))
            arrays[name] = np.frombuffer(data, dtype, count, offset).reshape(shape)
            offset += count * dtype.itemsize
        return cls(header["format"], header["meta"], arrays)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.arrays.values())


def object_nbytes(value) -> int:
    """Memory a tree of Python objects holds (dicts, lists and tuples of strings, bytes and
    numbers: a parsed JSON document, a table of records)."""
    total, stack = 0, [value]
    while stack:
        item = stack.pop()
        total += sys.getsizeof(item)
        if isinstance(item, dict):
            stack.extend(item.keys())
            stack.extend(item.values())
        elif isinstance(item, (list, tuple)):
            stack.extend(item)
    return total


LOCATE_TOLERANCE = 1e-6
"""A file's vertex is at a cleaned vertex within this fraction of the mesh's extent: a reader
applying node transforms in float32 lands a few ulps of float32 away from where this module does."""


class VertexLocator:
    """Finds the cleaned vertex at each position of the file's own vertices.

    Parameters
    ----------
    cleaned : (n, 3) the cleaned mesh's vertices
    """

    def __init__(self, cleaned: np.ndarray):
        from scipy.spatial import cKDTree

        cleaned = np.asarray(cleaned, np.float64)
        self.tolerance = LOCATE_TOLERANCE * float(np.ptp(cleaned, axis=0).max())
        self._tree = cKDTree(cleaned)

    def locate(self, points: np.ndarray) -> np.ndarray:
        """The cleaned vertex at each of ``points`` ``(k, 3)``, ``(k,)`` int, -1 where there is none
        (a vertex no face used, dropped at intake)."""
        distance, index = self._tree.query(np.asarray(points, np.float64), k=1)
        return np.where(distance <= self.tolerance, index, -1)


@dataclass
class Target:
    """A primitive to write: its mesh and primitive index, its POSITION and NORMAL accessors (or
    None), its node's world matrix ``(4, 4)`` and the cleaned vertex of each of its vertices ``(k,)``."""

    mesh: int
    primitive: int
    position: int
    normal: int | None
    matrix: np.ndarray
    where: np.ndarray
    tangent: int | None = None
    """TANGENT, recomputed from the new positions and normals and the UVs (TEXCOORD_0)."""
    uv: int | None = None
    indices: int | None = None


def node_matrix(node: dict) -> np.ndarray:
    """A glTF node's local transform ``(4, 4)``: its matrix, or T R S."""
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T  # column-major
    T = np.eye(4)
    T[:3, 3] = node.get("translation", [0, 0, 0])
    x, y, z, w = node.get("rotation", [0, 0, 0, 1])
    R = np.eye(4)
    R[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    S = np.diag([*node.get("scale", [1, 1, 1]), 1.0])
    return T @ R @ S


def _bounds(values: np.ndarray) -> tuple[list[float], list[float]]:
    """An accessor's ``min`` and ``max`` of ``values`` ``(k, c)``, column by column (a reduction
    along the strided first axis of a view took 20 times as long)."""
    columns = [values[:, j] for j in range(values.shape[1])]
    return [float(c.min()) for c in columns], [float(c.max()) for c in columns]


def world_matrices(gltf: dict) -> dict[int, np.ndarray]:
    """The world matrix of every node reachable from the scenes, by node index."""
    nodes = gltf.get("nodes", [])
    world: dict[int, np.ndarray] = {}
    scenes = gltf.get("scenes") or [{"nodes": list(range(len(nodes)))}]
    stack = [(i, np.eye(4)) for scene in scenes for i in scene.get("nodes", [])]
    while stack:
        index, parent = stack.pop()
        if index in world:
            continue
        world[index] = parent @ node_matrix(nodes[index])
        stack += [(child, world[index]) for child in nodes[index].get("children", [])]
    return world


def glb_chunks(source: bytes) -> tuple[dict, memoryview]:
    """A GLB's JSON document, parsed, and its binary chunk, a view of ``source`` (not copied);
    raises :class:`AssetError` for a file that is not a complete GLB with both."""
    try:
        return glb.chunks(source)
    except glb.NotAGlb as exc:
        raise AssetError(str(exc)) from None


class GlbAsset:
    """A GLB file ready to take filtered vertices (see the module docstring).

    Parameters
    ----------
    source : the GLB's bytes, as uploaded
    cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces (for the normals)

    Raises
    ------
    AssetError
        not a GLB with its geometry in float32 accessors of its own binary chunk (compressed,
        quantised or sparse positions, external buffers).
    """

    format = "glb"

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        try:
            self._chunks(source, faces)
            self.cleaned_vertices = len(cleaned)
            self.notes: list[str] = []
            self._targets = self._primitives(VertexLocator(cleaned))
        except AssetError:
            raise
        except (KeyError, IndexError, TypeError, ValueError, struct.error) as exc:
            raise AssetError(
                f"its glTF structure is not one this writer follows ({type(exc).__name__}: {exc})"
            ) from None

    @classmethod
    def from_plan(cls, source: bytes, plan: Plan, faces: np.ndarray) -> GlbAsset:
        """The asset as :attr:`plan` describes it, its file ``source`` not searched again."""
        asset = cls.__new__(cls)
        asset._chunks(source, faces)
        meta = plan.meta
        asset.cleaned_vertices = meta["cleaned_vertices"]
        asset.notes = list(meta["notes"])
        asset._targets = [
            Target(
                **{**t, "matrix": np.asarray(t["matrix"], np.float64).reshape(4, 4)},
                where=plan.arrays[f"where{i}"],
            )
            for i, t in enumerate(meta["targets"])
        ]
        return asset

    @property
    def plan(self) -> Plan:
        targets = [
            {
                "mesh": t.mesh,
                "primitive": t.primitive,
                "position": t.position,
                "normal": t.normal,
                "matrix": t.matrix.ravel().tolist(),
                "tangent": t.tangent,
                "uv": t.uv,
                "indices": t.indices,
            }
            for t in self._targets
        ]
        meta = {"cleaned_vertices": self.cleaned_vertices, "notes": self.notes, "targets": targets}
        return Plan("glb", meta, {f"where{i}": t.where.astype(np.int32) for i, t in enumerate(self._targets)})

    def _chunks(self, source: bytes, faces: np.ndarray) -> None:
        """The GLB's JSON, parsed, and its binary chunk, a view of ``source`` (held, not copied)."""
        self.gltf, self.binary = glb_chunks(source)
        self._source = source
        used = set(self.gltf.get("extensionsUsed", []))
        for extension in ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_mesh_quantization"):
            if extension in used:
                raise AssetError(
                    f"its geometry is compressed or quantised ({extension}): written as bare geometry"
                )
        self.faces = np.asarray(faces)
        self._json_nbytes = object_nbytes(self.gltf)

    @property
    def nbytes(self) -> int:
        """Memory held: the file, its parsed JSON and the vertex maps."""
        return len(self._source) + self._json_nbytes + sum(t.where.nbytes for t in self._targets)

    @property
    def scene_meshes(self) -> int:
        """How many of the file's meshes have vertices written (the parts of ``parts="each"``)."""
        return len({t.mesh for t in self._targets})

    def mesh_of_vertices(self) -> np.ndarray:
        """``(n,)`` the index of the glTF mesh each cleaned vertex came from (the first one, where
        meshes touch and their seams merged; -1 for none), for :func:`shapespectra.part_labels`."""
        groups = np.full(self.cleaned_vertices, -1)
        for t in reversed(self._targets):
            found = t.where[t.where >= 0]
            groups[found] = t.mesh
        return groups

    @property
    def vertex_map(self) -> list[dict]:
        """For each primitive written: its mesh and primitive index and, per vertex of it, the
        cleaned vertex it takes its position from (-1: kept as it was)."""
        return [
            {"mesh": t.mesh, "primitive": t.primitive, "vertices": t.where.tolist()} for t in self._targets
        ]

    def _view(self, accessor_index: int) -> tuple[dict, int, int]:
        """An accessor, the byte offset of its first element in the binary chunk and its stride."""
        accessor = self.gltf["accessors"][accessor_index]
        if accessor.get("sparse") or "bufferView" not in accessor:
            raise AssetError(f"accessor {accessor_index} is sparse or has no buffer view")
        if accessor.get("componentType") != FLOAT or accessor.get("type") != "VEC3":
            raise AssetError(f"accessor {accessor_index} is not float32 VEC3")
        view = self.gltf["bufferViews"][accessor["bufferView"]]
        if view.get("buffer", 0) != 0 or "uri" in self.gltf["buffers"][view.get("buffer", 0)]:
            raise AssetError("the geometry is in an external buffer")
        start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
        return accessor, start, view.get("byteStride", 12)

    def _read(self, accessor_index: int) -> np.ndarray:
        accessor, start, stride = self._view(accessor_index)
        count = accessor["count"]
        if start + stride * (count - 1) + 12 > len(self.binary):
            raise AssetError(f"accessor {accessor_index} runs past the binary chunk")
        return np.ndarray((count, 3), "<f4", self.binary, start, (stride, 4)).astype(np.float64)

    def _primitives(self, locator: VertexLocator) -> list[Target]:
        targets = []
        written: set[int] = set()
        world = world_matrices(self.gltf)
        for node_index, matrix in sorted(world.items()):
            mesh_index = self.gltf["nodes"][node_index].get("mesh")
            if mesh_index is None:
                continue
            if mesh_index in written:
                self.notes.append(
                    f"mesh {mesh_index} is used by several nodes: written for the first (node {node_index} shares it)"
                )
                continue
            written.add(mesh_index)
            for primitive_index, primitive in enumerate(self.gltf["meshes"][mesh_index]["primitives"]):
                attributes = primitive.get("attributes", {})
                if primitive.get("mode", 4) != 4 or "POSITION" not in attributes:
                    continue
                local = self._read(attributes["POSITION"])
                placed = local @ matrix[:3, :3].T + matrix[:3, 3]
                where = locator.locate(placed)
                if np.any(where < 0):
                    self.notes.append(
                        f"{int((where < 0).sum())} vertices of mesh {mesh_index} no face uses: kept"
                    )
                targets.append(
                    Target(
                        mesh_index,
                        primitive_index,
                        attributes["POSITION"],
                        attributes.get("NORMAL"),
                        matrix,
                        where,
                        attributes.get("TANGENT"),
                        attributes.get("TEXCOORD_0"),
                        primitive.get("indices"),
                    )
                )
                if "TANGENT" in attributes and not self._tangents_writable(targets[-1]):
                    targets[-1].tangent = None
                    self.notes.append(
                        f"tangents of mesh {mesh_index} kept from the input (not recomputed: they need float32 "
                        "TEXCOORD_0 and NORMAL)"
                    )
        return targets

    def _tangents_writable(self, target: Target) -> bool:
        accessors = self.gltf["accessors"]
        return (
            target.uv is not None
            and target.normal is not None
            and accessors[target.uv].get("componentType") == FLOAT
            and accessors[target.uv].get("type") == "VEC2"
            and accessors[target.tangent].get("componentType") == FLOAT
            and accessors[target.tangent].get("type") == "VEC4"
            and not accessors[target.tangent].get("sparse")
        )

    def _array(self, binary, index: int, width: int, dtype: str) -> np.ndarray:
        """A view of accessor ``index`` as ``(count, width)`` of ``dtype`` into ``binary``."""
        accessor = self.gltf["accessors"][index]
        if accessor.get("sparse") or "bufferView" not in accessor:
            raise AssetError(f"accessor {index} is sparse or has no buffer view")
        view = self.gltf["bufferViews"][accessor["bufferView"]]
        start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
        size = np.dtype(dtype).itemsize
        stride = view.get("byteStride", width * size)
        return np.ndarray((accessor["count"], width), dtype, binary, start, (stride, size))

    def _triangles(self, target: Target, count: int) -> np.ndarray:
        if target.indices is None:
            return np.arange(count - count % 3).reshape(-1, 3)
        kind = {5121: "<u1", 5123: "<u2", 5125: "<u4"}[
            self.gltf["accessors"][target.indices]["componentType"]
        ]
        return self._array(self.binary, target.indices, 1, kind).reshape(-1, 3).astype(np.int64)

    def _write_tangents(
        self, binary: bytearray, target: Target, positions: np.ndarray, normals: np.ndarray
    ) -> None:
        """Tangents by the UVs' gradient over each face (Lengyel's), summed per vertex, made
        orthogonal to the normal; w is the handedness of the UV frame."""
        uv = self._array(self.binary, target.uv, 2, "<f4").astype(np.float64)
        faces = self._triangles(target, len(positions))
        e1 = positions[faces[:, 1]] - positions[faces[:, 0]]
        e2 = positions[faces[:, 2]] - positions[faces[:, 0]]
        d1 = uv[faces[:, 1]] - uv[faces[:, 0]]
        d2 = uv[faces[:, 2]] - uv[faces[:, 0]]
        det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
        r = np.where(np.abs(det) > 1e-20, 1.0 / np.where(det == 0, 1, det), 0.0)[:, None]
        t_face = (e1 * d2[:, [1]] - e2 * d1[:, [1]]) * r
        b_face = (e2 * d1[:, [0]] - e1 * d2[:, [0]]) * r
        t = np.zeros_like(positions)
        b = np.zeros_like(positions)
        for corner in range(3):
            np.add.at(t, faces[:, corner], t_face)
            np.add.at(b, faces[:, corner], b_face)
        t -= normals * np.einsum("ij,ij->i", normals, t)[:, None]
        length = np.linalg.norm(t, axis=1)
        old = self._array(self.binary, target.tangent, 4, "<f4")
        usable = (length > 1e-12) & (target.where >= 0)
        out = self._array(binary, target.tangent, 4, "<f4")
        out[usable, :3] = t[usable] / length[usable, None]
        handed = np.einsum("ij,ij->i", np.cross(normals, t), b)
        out[usable, 3] = np.where(handed < 0, -1.0, 1.0)[usable]
        out[~usable] = old[~usable]

    @property
    def rewritten_accessors(self) -> set[int]:
        """The accessors a write changes: the positions, the normals and the recomputed tangents
        (every other accessor is written as it was)."""
        return {
            index
            for t in self._targets
            for index in (t.position, t.normal, t.tangent if t.normal is not None else None)
            if index is not None
        }

    def write(self, filtered: np.ndarray, compression: GlbCompression | None = None) -> bytes:
        """The GLB with the filtered cleaned vertices ``filtered`` ``(n, 3)`` in place of the
        positions, re-encoded by ``compression`` (:class:`.asset_compression.GlbCompression`, made
        for this asset) or as the upload was (float32)."""
        gltf, binary = self._written(filtered)
        if compression is not None:
            return compression.write(gltf, binary)
        return glb.glb_file(gltf, bytes(binary))

    def _written(self, filtered: np.ndarray) -> tuple[dict, bytearray]:
        """The JSON and the binary chunk of :meth:`write`, uncompressed."""
        filtered = np.asarray(filtered, np.float64)
        normals = vertex_normals(filtered, self.faces)
        binary = bytearray(self.binary)
        gltf = json.loads(json.dumps(self.gltf))  # a copy: min and max change
        for target in self._targets:
            position_index, normal_index, matrix, where = (
                target.position,
                target.normal,
                target.matrix,
                target.where,
            )
            accessor, start, stride = self._view(position_index)
            local = self._read(position_index)
            inverse = np.linalg.inv(matrix)
            found = where >= 0
            moved = filtered[np.where(found, where, 0)] @ inverse[:3, :3].T + inverse[:3, 3]
            local[found] = moved[found]
            out = np.ndarray((len(local), 3), "<f4", binary, start, (stride, 4))
            out[...] = local
            kept = gltf["accessors"][position_index]
            kept["min"], kept["max"] = _bounds(out)
            if normal_index is not None:
                _, n_start, n_stride = self._view(normal_index)
                normal_out = np.ndarray((len(local), 3), "<f4", binary, n_start, (n_stride, 4))
                # normals go by the inverse transpose of the node's linear part
                turned = normals[np.where(found, where, 0)] @ matrix[:3, :3]
                turned /= np.maximum(np.linalg.norm(turned, axis=1, keepdims=True), 1e-30)
                normal_out[found] = turned[found]
                declared = gltf["accessors"][normal_index]
                if "min" in declared or "max" in declared:
                    declared["min"], declared["max"] = _bounds(normal_out)
                if target.tangent is not None:
                    self._write_tangents(binary, target, local, normal_out.astype(np.float64))
                    declared = gltf["accessors"][target.tangent]
                    if "min" in declared or "max" in declared:
                        written = self._array(binary, target.tangent, 4, "<f4")
                        declared["min"], declared["max"] = _bounds(written)
        return gltf, binary


def _fmt(values: np.ndarray) -> bytes:
    return b" ".join(b"%.9g" % v for v in values)


class _FromPlan:
    """A writer that its plan and the file make again: ``_load(source, plan, faces)`` is all it needs."""

    @classmethod
    def from_plan(cls, source: bytes, plan: Plan, faces: np.ndarray):
        asset = cls.__new__(cls)
        asset._load(bytes(source), plan, faces)
        return asset


def unused_notes(where: np.ndarray) -> list[str]:
    """The note on a file's vertices no face uses (``where`` ``-1``: dropped at intake, kept as they are)."""
    missing = int((where < 0).sum())
    return [f"{missing} vertices no face uses: kept"] if missing else []


_OBJ_LINE = re.compile(rb"(?:\A|(?<=[\r\n]))[ \t]*(v|vn|f)[ \t]")
"""The start of a ``v``, ``vn`` or ``f`` line (lines end with LF, CRLF or CR)."""
_THREE = re.compile(rb"[ \t]*(\S+)[ \t]+(\S+)[ \t]+([^\s]+)")
_LINE_END = re.compile(rb"[\r\n]")


class ObjAsset(_FromPlan):
    """An OBJ file ready to take filtered vertices: each ``v`` line gets the filtered position of
    the cleaned vertex at its place (what follows x y z, colours, kept byte for byte), each ``vn``
    the normal of the cleaned vertex its first face corner uses; ``vt``, faces, groups,
    ``mtllib`` and ``usemtl`` lines and every other byte stay as they were.

    It holds the file and, per ``v`` and ``vn`` line, where its numbers are (arrays, not lines).

    Parameters
    ----------
    source : the OBJ's bytes; cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """

    format = "obj"
    scene_meshes = 1
    """One mesh: the file is one shape."""

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        source = bytes(source)
        v_spans, vn_spans, positions = [], [], []
        vn_vertex: dict[int, int] = {}  # vn index -> the v index of the first corner using it
        has_normals = b"vn" in source
        try:
            for match in _OBJ_LINE.finditer(source):
                kind, at = match.group(1), match.end()
                if kind == b"f":
                    if has_normals:
                        end = _LINE_END.search(source, at)
                        for corner in source[at : end.start() if end else len(source)].split():
                            parts = corner.split(b"/")
                            if len(parts) == 3 and parts[2]:
                                v, vn = int(parts[0]), int(parts[2])
                                v = v - 1 if v > 0 else len(v_spans) + v
                                vn = vn - 1 if vn > 0 else len(vn_spans) + vn
                                vn_vertex.setdefault(vn, v)
                    continue
                three = _THREE.match(source, at)
                if three is None:
                    raise ValueError(f"a {kind.decode()} line with fewer than 3 numbers")
                if kind == b"v":
                    positions.append([float(three.group(i)) for i in (1, 2, 3)])
                    v_spans.append((match.start(1), three.end()))
                else:
                    vn_spans.append((match.start(1), three.end()))
        except ValueError as exc:
            raise AssetError(f"an OBJ line this writer cannot read: {exc}") from None
        if not positions:
            raise AssetError("the OBJ has no vertices")
        where = VertexLocator(cleaned).locate(np.asarray(positions))
        vertex = np.array([vn_vertex.get(i, -1) for i in range(len(vn_spans))], np.int64)
        arrays = {
            "v_spans": np.asarray(v_spans, np.int64).reshape(-1, 2),
            "where": where.astype(np.int32),
            "vn_spans": np.asarray(vn_spans, np.int64).reshape(-1, 2),
            "vn_vertex": vertex.astype(np.int32),
        }
        self._load(source, Plan("obj", {"notes": unused_notes(where)}, arrays), faces)

    def _load(self, source: bytes, plan: Plan, faces: np.ndarray) -> None:
        self.source = source
        self.plan = plan
        self.notes = list(plan.meta["notes"])
        self.faces = np.asarray(faces)
        self._where = plan.arrays["where"]

    @property
    def nbytes(self) -> int:
        """Memory held: the file and the spans of its v and vn lines."""
        return len(self.source) + self.plan.nbytes

    def write(self, filtered: np.ndarray) -> bytes:
        """The OBJ with the filtered cleaned vertices ``filtered`` ``(n, 3)``."""
        filtered = np.asarray(filtered, np.float64)
        normals = vertex_normals(filtered, self.faces)
        a = self.plan.arrays
        edits = []  # (start, stop, new bytes): "v x y z" and "vn x y z" replaced, the rest kept
        for (start, stop), where in zip(a["v_spans"].tolist(), self._where.tolist(), strict=True):
            if where >= 0:
                edits.append((start, stop, b"v " + _fmt(filtered[where])))
        for (start, stop), vertex in zip(a["vn_spans"].tolist(), a["vn_vertex"].tolist(), strict=True):
            if vertex >= 0 and self._where[vertex] >= 0:
                edits.append((start, stop, b"vn " + _fmt(normals[self._where[vertex]])))
        edits.sort()
        view = memoryview(self.source)
        pieces, kept_from = [], 0
        for start, stop, text in edits:
            pieces += [view[kept_from:start], text]
            kept_from = stop
        pieces.append(view[kept_from:])
        return b"".join(pieces)


class PlyAsset(_FromPlan):
    """A PLY file ready to take filtered vertices: ``x y z`` (and ``nx ny nz``, recomputed) of its
    vertex element rewritten in place; colours, other vertex properties, faces and other elements
    stay as they were, byte for byte. The vertex element must come first and hold no lists.

    Parameters
    ----------
    source : the PLY's bytes; cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """

    format = "ply"
    scene_meshes = 1
    """One mesh: the file is one shape."""

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        source = bytes(source)
        self._load(source, Plan("ply", {"notes": []}, {}), faces)
        if self.encoding == "ascii":
            rows = source[self.body_start :].split(b"\n", self.count)[: self.count]
            if len(rows) < self.count:
                raise AssetError("the PLY is shorter than its vertex element")
            columns = [self.names.index(c) for c in "xyz"]
            positions = np.array([[float(row.split()[c]) for c in columns] for row in rows])
        else:
            table = np.frombuffer(source, self.dtype, self.count, self.body_start)
            positions = np.stack([table[c].astype(np.float64) for c in "xyz"], axis=1)
        where = VertexLocator(cleaned).locate(positions)
        self.notes = unused_notes(where)
        self.plan = Plan("ply", {"notes": self.notes}, {"where": where.astype(np.int32)})
        self._where = self.plan.arrays["where"]

    def _load(self, source: bytes, plan: Plan, faces: np.ndarray) -> None:
        from .intake.formats.ply import PLY_TYPES, parse_header

        try:
            header = parse_header(source[: source.find(b"end_header") + 64])
        except ShapeSpectraError as exc:
            raise AssetError(str(exc)) from None
        if not header.elements or header.elements[0].name != "vertex":
            raise AssetError("the PLY's first element is not its vertices")
        vertex = header.elements[0]
        if any(p.count_kind for p in vertex.properties):
            raise AssetError("the PLY's vertex element holds lists")
        self.names = [p.name for p in vertex.properties]
        if not {"x", "y", "z"} <= set(self.names):
            raise AssetError("the PLY's vertices have no x, y, z")
        self.encoding, self.count, self.body_start = header.encoding, vertex.count, header.body_start
        if self.encoding in ("binary_little_endian", "binary_big_endian"):
            order = "<" if self.encoding == "binary_little_endian" else ">"
            self.dtype = np.dtype([(p.name, order + PLY_TYPES[p.kind]) for p in vertex.properties])
            if self.body_start + self.count * self.dtype.itemsize > len(source):
                raise AssetError("the PLY is shorter than its vertex element")
        elif self.encoding != "ascii":
            raise AssetError(f"unknown PLY encoding {self.encoding!r}")
        self.source = source
        self.plan = plan
        self.notes = list(plan.meta["notes"])
        self.faces = np.asarray(faces)
        self._where = plan.arrays.get("where")

    @property
    def nbytes(self) -> int:
        return len(self.source) + self.plan.nbytes

    def write(self, filtered: np.ndarray) -> bytes:
        """The PLY with the filtered cleaned vertices ``filtered`` ``(n, 3)``."""
        filtered = np.asarray(filtered, np.float64)
        normals = vertex_normals(filtered, self.faces) if "nx" in self.names else None
        found = self._where >= 0
        at = np.where(found, self._where, 0)
        if self.encoding == "ascii":
            body = self.source[self.body_start :].split(b"\n", self.count)
            rows, rest = body[: self.count], body[self.count :]
            columns = {c: self.names.index(c) for c in ("x", "y", "z", "nx", "ny", "nz") if c in self.names}
            for i in np.nonzero(found)[0]:
                words = rows[i].split()
                for k, c in enumerate("xyz"):
                    words[columns[c]] = b"%.9g" % filtered[at[i], k]
                if normals is not None:
                    for k, c in enumerate(("nx", "ny", "nz")):
                        words[columns[c]] = b"%.9g" % normals[at[i], k]
                rows[i] = b" ".join(words) + (b"\r" if rows[i].endswith(b"\r") else b"")
            return self.source[: self.body_start] + b"\n".join(rows + rest)
        out = bytearray(self.source)
        table = np.ndarray((self.count,), self.dtype, out, self.body_start)
        for k, c in enumerate("xyz"):
            table[c][found] = filtered[at[found], k]
        if normals is not None:
            for k, c in enumerate(("nx", "ny", "nz")):
                if c in self.names:
                    table[c][found] = normals[at[found], k]
        return bytes(out)


class ZippedObjAsset:
    """A zip of one OBJ with its MTL and textures: the OBJ written back as :class:`ObjAsset` does,
    every other member copied as it is, compressed bytes and all (a texture is never unpacked
    or packed again), in the members' order, names and compression.

    Parameters
    ----------
    source : the zip's bytes; cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """

    format = "zip"
    scene_meshes = 1
    """One mesh: the file is one shape."""

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        self.source = bytes(source)
        self.member = obj_member(self.source)
        self._layout = _ZipLayout(self.source, self.member)
        with zipfile.ZipFile(io.BytesIO(self.source)) as archive:
            self.obj = ObjAsset(read_member(archive, archive.getinfo(self.member)), cleaned, faces)
        self.notes = self.obj.notes
        self.plan = Plan("zip", {"member": self.member, "obj": self.obj.plan.meta}, self.obj.plan.arrays)

    @classmethod
    def from_plan(cls, source: bytes, plan: Plan, faces: np.ndarray) -> ZippedObjAsset:
        asset = cls.__new__(cls)
        asset.source = bytes(source)
        asset.member = plan.meta["member"]
        asset._layout = _ZipLayout(asset.source, asset.member)
        with zipfile.ZipFile(io.BytesIO(asset.source)) as archive:  # unpacked a bounded chunk at a time
            member = read_member(archive, archive.getinfo(asset.member))
        asset.obj = ObjAsset.from_plan(member, Plan("obj", plan.meta["obj"], plan.arrays), faces)
        asset.notes = asset.obj.notes
        asset.plan = plan
        return asset

    @property
    def nbytes(self) -> int:
        """Memory held: the zip, its directory's records, its OBJ unpacked and the OBJ's spans."""
        return len(self.source) + self._layout.nbytes + self.obj.nbytes

    def write(self, filtered: np.ndarray) -> bytes:
        return self._layout.with_member(self.obj.write(filtered))


class _ZipLayout:
    """Where a zip's records are, so that one member is replaced and every other one copied raw.

    A zip is its members' local records (header, data, descriptor) one after the other, then a
    central directory of one record per member pointing at its local record, then an end record:
    the replaced member gets a new local and central record, every other local record is copied
    and its central record's pointer moved. ZIP64 archives are not written back this way.
    """

    def __init__(self, source: bytes, member: str):
        end = source.rfind(b"PK\x05\x06")
        if end < 0 or end + 22 > len(source):
            raise AssetError("not a readable zip: no end-of-directory record")
        _, _, _, entries, size, offset, _ = struct.unpack_from("<HHHHIIH", source, end + 4)
        if 0xFFFFFFFF in (size, offset) or entries == 0xFFFF:
            raise AssetError("a ZIP64 archive is written back as bare geometry")
        self.source, self.end, self.directory = source, end, offset
        with zipfile.ZipFile(io.BytesIO(source)) as archive:
            infos = archive.infolist()
        # (name, date and time, attributes, system, local header offset, the central record's
        # bytes), in directory order
        self.records: list[tuple] = []
        at = offset
        for info in infos:
            if source[at : at + 4] != b"PK\x01\x02":
                raise AssetError("not a readable zip: its central directory is broken")
            names, extras, comments = struct.unpack_from("<HHH", source, at + 28)
            local = struct.unpack_from("<I", source, at + 42)[0]
            length = 46 + names + extras + comments
            attributes = (info.filename, info.date_time, info.external_attr, info.create_system)
            self.records.append((*attributes, local, source[at : at + length]))
            at += length
        if member not in {record[0] for record in self.records}:
            raise AssetError(f"the zip has no member {member!r}")
        self.member = member
        self.nbytes = object_nbytes(self.records)

    def with_member(self, data: bytes) -> bytes:
        """The zip with ``data`` as the member's content (deflated, fast), the rest as it was."""
        name, date_time, attributes, system, _, _ = next(r for r in self.records if r[0] == self.member)
        single = io.BytesIO()
        with zipfile.ZipFile(single, "w") as archive:
            written = zipfile.ZipInfo(name, date_time)
            written.external_attr, written.create_system = attributes, system
            archive.writestr(written, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=1)
        single = single.getvalue()
        end = single.rfind(b"PK\x05\x06")
        size, offset = struct.unpack_from("<II", single, end + 12)
        new_local, new_central = single[:offset], single[offset : offset + size]
        starts = sorted(record[4] for record in self.records) + [self.directory]
        extent = dict(zip(starts[:-1], starts[1:], strict=True))
        view = memoryview(self.source)
        pieces, moved, position = [view[: starts[0]]], {}, starts[0]
        for name, *_, local, _ in sorted(self.records, key=lambda record: record[4]):
            moved[name] = position
            piece = new_local if name == self.member else view[local : extent[local]]
            pieces.append(piece)
            position += len(piece)
        directory_start = position
        for name, *_, central in self.records:
            central = new_central if name == self.member else central
            pieces.append(central[:42] + struct.pack("<I", moved[name]) + central[46:])
            position += len(central)
        record = bytearray(self.source[self.end :])
        struct.pack_into("<II", record, 12, position - directory_start, directory_start)
        pieces.append(record)
        return b"".join(pieces)


def obj_member(source: bytes) -> str:
    """The name of the one OBJ in a zip; raises :class:`AssetError` for none or several."""
    try:
        with zipfile.ZipFile(io.BytesIO(bytes(source))) as archive:
            found = [
                info
                for info in archive.infolist()
                if info.filename.lower().endswith(".obj") and not info.filename.startswith("__MACOSX/")
            ]
    except zipfile.BadZipFile as exc:
        raise AssetError(f"not a readable zip: {exc}") from None
    if len(found) != 1:
        raise AssetError(f"a zip upload must hold exactly one .obj file, this one holds {len(found)}")
    return found[0].filename


ASSET_WRITERS = {"glb": GlbAsset, "obj": ObjAsset, "ply": PlyAsset, "zip": ZippedObjAsset}
"""The formats whose files are written back in their own layout, by their writer."""

KeptAsset = GlbAsset | ObjAsset | PlyAsset | ZippedObjAsset
"""An upload read by its writer, ready to take filtered positions (``write``)."""


def asset_from_plan(source: bytes, plan: Plan | bytes, faces: np.ndarray) -> KeptAsset:
    """The writer of a kept file from the :class:`Plan` made when it was read (no parsing of the
    file's geometry, no vertex search): what a process that did not read the upload uses."""
    plan = Plan.from_bytes(plan) if not isinstance(plan, Plan) else plan
    try:
        return ASSET_WRITERS[plan.format].from_plan(source, plan, faces)
    except (KeyError, IndexError, TypeError, ValueError, struct.error) as exc:
        raise AssetError(f"the kept file does not match its plan ({type(exc).__name__}: {exc})") from None


_OBJ_MORE = re.compile(rb"(?:\A|[\r\n])[ \t]*(vt|vn|mtllib|usemtl)[ \t]")


def carries_more_than_geometry(source: bytes, format: str) -> bool:
    """Whether a file holds anything the bare geometry loses: a GLB always (materials, nodes);
    an OBJ with UVs, normals or materials; a PLY with vertex properties beyond x, y, z or
    elements beyond vertices and faces (its header tells: ``source`` may be only its head)."""
    if format in ("glb", "zip"):
        return True
    if format == "obj":
        return _OBJ_MORE.search(source) is not None
    if format == "ply":
        end = source.find(b"end_header")
        header = bytes(source[: max(end, 0)]).decode("ascii", "replace").splitlines()
        elements, extra = [], False
        for line in header:
            words = line.split()
            if words[:1] == ["element"]:
                elements.append(words[1])
            elif words[:1] == ["property"] and elements and elements[-1] == "vertex":
                extra |= words[-1] not in ("x", "y", "z")
        return extra or any(e not in ("vertex", "face") for e in elements)
    return False


ONLY_GEOMETRY = "the file holds only geometry"
NOT_KEPT = {
    "gltf": "a glTF (JSON) file is written back as bare geometry; send it as GLB to keep its materials, "
    "textures and nodes",
    "off": "an OFF file's colours, if any, are not kept: results are bare geometry",
    "stl": ONLY_GEOMETRY,
}
"""Why the files of these formats are not kept."""


def examine(
    stream: BinaryIO, report: dict, cleaned: np.ndarray, faces: np.ndarray
) -> tuple[dict, Plan | None, np.ndarray | None]:
    """Whether an upload can be kept and written back with its results (what the mesh's report
    says of it as ``asset``), the :class:`Plan` its writer made of it (``None`` when it is not
    kept), and, for a GLB of several meshes, the mesh each cleaned vertex came from (``(n,)``,
    for :func:`shapespectra.part_labels`; ``None`` otherwise).

    Parameters
    ----------
    stream : the file as uploaded, a seekable binary stream (read whole only when it may be kept:
        a PLY's header tells first)
    report : its mesh's report (its ``format`` and ``zip_member``)
    cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """
    fmt = report.get("format")
    member = (report.get("zip_member") or {}).get("format")
    if fmt == "zip" and member != "obj":
        why = NOT_KEPT.get(member, f"a zipped {str(member).upper()} is written back as bare geometry")
        return {"format": fmt, "kept": False, "reason": why}, None, None
    if fmt in NOT_KEPT or fmt not in ASSET_WRITERS:
        return {"format": fmt, "kept": False, "reason": NOT_KEPT.get(fmt, ONLY_GEOMETRY)}, None, None
    stream.seek(0)
    if fmt == "ply" and not carries_more_than_geometry(stream.read(1 << 20), fmt):
        return {"format": fmt, "kept": False, "reason": ONLY_GEOMETRY}, None, None
    stream.seek(0)
    source = stream.read()
    if not carries_more_than_geometry(source, fmt):
        return {"format": fmt, "kept": False, "reason": ONLY_GEOMETRY}, None, None
    try:
        kept = ASSET_WRITERS[fmt](source, cleaned, faces)
    except AssetError as exc:
        return {"format": fmt, "kept": False, "reason": f"{exc}: results are bare geometry"}, None, None
    entry = {"format": fmt, "kept": True, "notes": kept.notes}
    if kept.scene_meshes > 1:  # what parts=each decomposes apart
        entry["meshes"] = kept.scene_meshes
        return entry, kept.plan, kept.mesh_of_vertices()
    return entry, kept.plan, None
