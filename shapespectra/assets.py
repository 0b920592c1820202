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

In a GLB a scene of several nodes is one shape, as the reader sees it
(every primitive in world space, node transforms applied); positions are written back in each
node's local space. A mesh used by several nodes (instancing) is written for the first node that
uses it; tangents are recomputed from the new positions and normals and the UVs (kept where
there is no float32 TEXCOORD_0 and NORMAL, saying so); skins and morph targets are kept as they
were (the skin's bind pose is what is filtered). What cannot be kept this way is said in :attr:`GlbAsset.notes`, and a file that
cannot be kept at all raises :class:`AssetError` (the caller writes bare geometry instead).
"""

from __future__ import annotations

import io
import json
import struct
import zipfile
from dataclasses import dataclass

import numpy as np

from .errors import ShapeSpectraError
from .operators import vertex_normals

GLB_MAGIC = 0x46546C67
JSON_CHUNK = 0x4E4F534A
BIN_CHUNK = 0x004E4942
FLOAT = 5126


class AssetError(ShapeSpectraError):
    """An asset that cannot be written back with its own layout."""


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


def _node_matrix(node: dict) -> np.ndarray:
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


def _world_matrices(gltf: dict) -> dict[int, np.ndarray]:
    """The world matrix of every node reachable from the scenes, by node index."""
    nodes = gltf.get("nodes", [])
    world: dict[int, np.ndarray] = {}
    scenes = gltf.get("scenes") or [{"nodes": list(range(len(nodes)))}]
    stack = [(i, np.eye(4)) for scene in scenes for i in scene.get("nodes", [])]
    while stack:
        index, parent = stack.pop()
        if index in world:
            continue
        world[index] = parent @ _node_matrix(nodes[index])
        stack += [(child, world[index]) for child in nodes[index].get("children", [])]
    return world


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

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        try:
            self._parse(source, cleaned, faces)
        except AssetError:
            raise
        except (KeyError, IndexError, TypeError, ValueError, struct.error) as exc:
            raise AssetError(
                f"its glTF structure is not one this writer follows ({type(exc).__name__}: {exc})"
            ) from None

    def _parse(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray) -> None:
        magic, _, length = struct.unpack_from("<III", source, 0)
        if magic != GLB_MAGIC or length != len(source):
            raise AssetError("not a complete GLB file")
        json_length, json_type = struct.unpack_from("<II", source, 12)
        if json_type != JSON_CHUNK:
            raise AssetError("the GLB does not start with its JSON chunk")
        self.gltf = json.loads(source[20 : 20 + json_length])
        offset = 20 + json_length
        if offset + 8 > len(source):
            raise AssetError("the GLB has no binary chunk")
        bin_length, bin_type = struct.unpack_from("<II", source, offset)
        if bin_type != BIN_CHUNK:
            raise AssetError("the GLB's second chunk is not its binary chunk")
        self.binary = bytes(source[offset + 8 : offset + 8 + bin_length])
        used = set(self.gltf.get("extensionsUsed", []))
        for extension in ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_mesh_quantization"):
            if extension in used:
                raise AssetError(
                    f"its geometry is compressed or quantised ({extension}): written as bare geometry"
                )
        self.faces = np.asarray(faces)
        self.cleaned_vertices = len(cleaned)
        self.notes: list[str] = []
        locator = VertexLocator(cleaned)
        self._targets = self._primitives(locator)

    @property
    def nbytes(self) -> int:
        """Memory held: the binary chunk and the vertex map."""
        return len(self.binary) + sum(t.where.nbytes for t in self._targets)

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
        world = _world_matrices(self.gltf)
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

    def write(self, filtered: np.ndarray) -> bytes:
        """The GLB with the filtered cleaned vertices ``filtered`` ``(n, 3)`` in place of the positions."""
        filtered = np.asarray(filtered, np.float64)
        normals = vertex_normals(filtered, self.faces)
        binary = bytearray(self.binary)
        gltf = json.loads(json.dumps(self.gltf))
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
            kept["min"] = out.min(axis=0).astype(float).tolist()
            kept["max"] = out.max(axis=0).astype(float).tolist()
            if normal_index is not None:
                _, n_start, n_stride = self._view(normal_index)
                normal_out = np.ndarray((len(local), 3), "<f4", binary, n_start, (n_stride, 4))
                # normals go by the inverse transpose of the node's linear part
                turned = normals[np.where(found, where, 0)] @ matrix[:3, :3]
                turned /= np.maximum(np.linalg.norm(turned, axis=1, keepdims=True), 1e-30)
                normal_out[found] = turned[found]
                declared = gltf["accessors"][normal_index]
                if "min" in declared or "max" in declared:
                    declared["min"] = normal_out.min(axis=0).astype(float).tolist()
                    declared["max"] = normal_out.max(axis=0).astype(float).tolist()
                if target.tangent is not None:
                    self._write_tangents(binary, target, local, normal_out.astype(np.float64))
                    declared = gltf["accessors"][target.tangent]
                    if "min" in declared or "max" in declared:
                        written = self._array(binary, target.tangent, 4, "<f4")
                        declared["min"] = written.min(axis=0).astype(float).tolist()
                        declared["max"] = written.max(axis=0).astype(float).tolist()
        return _glb(gltf, bytes(binary))


def _glb(gltf: dict, binary: bytes) -> bytes:
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    length = 12 + 8 + len(text) + 8 + len(binary)
    return b"".join(
        [
            struct.pack("<III", GLB_MAGIC, 2, length),
            struct.pack("<II", len(text), JSON_CHUNK),
            text,
            struct.pack("<II", len(binary), BIN_CHUNK),
            binary,
        ]
    )


def _fmt(values: np.ndarray) -> bytes:
    return b" ".join(b"%.9g" % v for v in values)


class ObjAsset:
    """An OBJ file ready to take filtered vertices: each ``v`` line gets the filtered position of
    the cleaned vertex at its place (colours after x y z kept), each ``vn`` the normal of the
    cleaned vertex its first face corner uses; ``vt``, faces, groups, ``mtllib`` and ``usemtl``
    lines and every other byte stay as they were.

    Parameters
    ----------
    source : the OBJ's bytes; cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """

    scene_meshes = 1
    """One mesh: the file is one shape."""

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        self.lines = bytes(source).splitlines(keepends=True)
        self.faces = np.asarray(faces)
        self.notes: list[str] = []
        self._v: list[int] = []  # line numbers of the v lines
        self._vn: list[int] = []
        positions = []
        vn_vertex: dict[int, int] = {}  # vn index -> the v index of the first corner using it
        try:
            for number, line in enumerate(self.lines):
                words = line.split()
                if not words:
                    continue
                if words[0] == b"v":
                    self._v.append(number)
                    positions.append([float(w) for w in words[1:4]])
                elif words[0] == b"vn":
                    self._vn.append(number)
                elif words[0] == b"f":
                    for corner in words[1:]:
                        parts = corner.split(b"/")
                        if len(parts) == 3 and parts[2]:
                            v, vn = int(parts[0]), int(parts[2])
                            v = v - 1 if v > 0 else len(self._v) + v
                            vn = vn - 1 if vn > 0 else len(self._vn) + vn
                            vn_vertex.setdefault(vn, v)
        except ValueError as exc:
            raise AssetError(f"an OBJ line this writer cannot read: {exc}") from None
        if not positions:
            raise AssetError("the OBJ has no vertices")
        self._where = VertexLocator(cleaned).locate(np.asarray(positions))
        missing = int((self._where < 0).sum())
        if missing:
            self.notes.append(f"{missing} vertices no face uses: kept")
        self._vn_vertex = np.array([vn_vertex.get(i, -1) for i in range(len(self._vn))], np.int64)

    @property
    def nbytes(self) -> int:
        return sum(map(len, self.lines)) + self._where.nbytes + self._vn_vertex.nbytes

    def write(self, filtered: np.ndarray) -> bytes:
        """The OBJ with the filtered cleaned vertices ``filtered`` ``(n, 3)``."""
        filtered = np.asarray(filtered, np.float64)
        normals = vertex_normals(filtered, self.faces)
        lines = list(self.lines)
        for number, where in zip(self._v, self._where, strict=True):
            if where < 0:
                continue
            line = lines[number]
            body = line.rstrip(b"\r\n")
            words = body.split()
            lines[number] = (
                b"v " + _fmt(filtered[where]) + b"".join(b" " + w for w in words[4:]) + line[len(body) :]
            )
        for number, vertex in zip(self._vn, self._vn_vertex, strict=True):
            if vertex < 0 or self._where[vertex] < 0:
                continue
            line = lines[number]
            body = line.rstrip(b"\r\n")
            lines[number] = b"vn " + _fmt(normals[self._where[vertex]]) + line[len(body) :]
        return b"".join(lines)


PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


class PlyAsset:
    """A PLY file ready to take filtered vertices: ``x y z`` (and ``nx ny nz``, recomputed) of its
    vertex element rewritten in place; colours, other vertex properties, faces and other elements
    stay as they were, byte for byte. The vertex element must come first and hold no lists.

    Parameters
    ----------
    source : the PLY's bytes; cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """

    scene_meshes = 1
    """One mesh: the file is one shape."""

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        source = bytes(source)
        end = source.find(b"end_header")
        if not source.startswith(b"ply") or end < 0:
            raise AssetError("not a PLY file")
        self.body_start = source.index(b"\n", end) + 1
        header = source[: self.body_start].decode("ascii", "replace").splitlines()
        self.encoding = next((line.split()[1] for line in header if line.startswith("format")), "")
        elements: list[tuple[str, int, list[tuple[str, str]]]] = []
        for line in header:
            words = line.split()
            if words[:1] == ["element"]:
                elements.append((words[1], int(words[2]), []))
            elif words[:1] == ["property"] and elements:
                if words[1] == "list":
                    elements[-1][2].append(("list", words[-1]))
                else:
                    elements[-1][2].append((words[2], words[1]))
        if not elements or elements[0][0] != "vertex":
            raise AssetError("the PLY's first element is not its vertices")
        _, self.count, properties = elements[0]
        names = [name for name, _ in properties]
        if "list" in names or any(kind not in PLY_TYPES for name, kind in properties):
            raise AssetError("the PLY's vertex element holds lists or unknown types")
        if not {"x", "y", "z"} <= set(names):
            raise AssetError("the PLY's vertices have no x, y, z")
        self.names = names
        self.source = source
        self.faces = np.asarray(faces)
        self.notes: list[str] = []
        if self.encoding == "ascii":
            rows = source[self.body_start :].split(b"\n", self.count)[: self.count]
            self._rows = rows
            table = np.array([[float(w) for w in row.split()[: len(names)]] for row in rows])
            positions = table[:, [names.index(c) for c in "xyz"]]
        elif self.encoding in ("binary_little_endian", "binary_big_endian"):
            order = "<" if self.encoding == "binary_little_endian" else ">"
            self.dtype = np.dtype([(name, order + PLY_TYPES[kind]) for name, kind in properties])
            if self.body_start + self.count * self.dtype.itemsize > len(source):
                raise AssetError("the PLY is shorter than its vertex element")
            table = np.frombuffer(source, self.dtype, self.count, self.body_start)
            positions = np.stack([table[c].astype(np.float64) for c in "xyz"], axis=1)
        else:
            raise AssetError(f"unknown PLY encoding {self.encoding!r}")
        self._where = VertexLocator(cleaned).locate(positions)
        missing = int((self._where < 0).sum())
        if missing:
            self.notes.append(f"{missing} vertices no face uses: kept")

    @property
    def nbytes(self) -> int:
        return len(self.source) + self._where.nbytes

    def write(self, filtered: np.ndarray) -> bytes:
        """The PLY with the filtered cleaned vertices ``filtered`` ``(n, 3)``."""
        filtered = np.asarray(filtered, np.float64)
        normals = vertex_normals(filtered, self.faces) if "nx" in self.names else None
        found = self._where >= 0
        at = np.where(found, self._where, 0)
        if self.encoding == "ascii":
            rows = list(self._rows)
            columns = {c: self.names.index(c) for c in ("x", "y", "z", "nx", "ny", "nz") if c in self.names}
            for i in np.nonzero(found)[0]:
                words = rows[i].split()
                for k, c in enumerate("xyz"):
                    words[columns[c]] = b"%.9g" % filtered[at[i], k]
                if normals is not None:
                    for k, c in enumerate(("nx", "ny", "nz")):
                        words[columns[c]] = b"%.9g" % normals[at[i], k]
                rows[i] = b" ".join(words) + (b"\r" if rows[i].endswith(b"\r") else b"")
            rest = self.source[self.body_start :].split(b"\n", self.count)[self.count :]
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
    every other member (and the members' order, names and compression) as it was.

    Parameters
    ----------
    source : the zip's bytes; cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """

    scene_meshes = 1
    """One mesh: the file is one shape."""

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        self.source = bytes(source)
        self.member = obj_member(self.source)
        with zipfile.ZipFile(io.BytesIO(self.source)) as archive:
            self.obj = ObjAsset(archive.read(self.member), cleaned, faces)
        self.notes = self.obj.notes

    @property
    def nbytes(self) -> int:
        return len(self.source) + self.obj.nbytes

    def write(self, filtered: np.ndarray) -> bytes:
        out = io.BytesIO()
        with zipfile.ZipFile(io.BytesIO(self.source)) as archive, zipfile.ZipFile(out, "w") as written:
            for info in archive.infolist():
                data = self.obj.write(filtered) if info.filename == self.member else archive.read(info)
                written.writestr(info, data, compress_type=info.compress_type)
        return out.getvalue()


def obj_member(source: bytes, largest: int | None = None) -> str:
    """The name of the one OBJ in a zip; raises :class:`AssetError` for none, several, or one
    larger than ``largest`` bytes unpacked."""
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
    if largest is not None and found[0].file_size > largest:
        raise AssetError(
            f"its OBJ unpacks to {found[0].file_size:,} bytes, more than the limit of {largest:,}"
        )
    return found[0].filename


def read_zipped_obj(source: bytes, largest: int | None = None) -> bytes:
    """The OBJ of a zip upload (see :func:`obj_member`)."""
    member = obj_member(source, largest)
    with zipfile.ZipFile(io.BytesIO(bytes(source))) as archive:
        return archive.read(member)


ASSET_WRITERS = {"glb": GlbAsset, "obj": ObjAsset, "ply": PlyAsset, "zip": ZippedObjAsset}
"""The formats whose files are written back in their own layout, by their writer."""

KeptAsset = GlbAsset | ObjAsset | PlyAsset | ZippedObjAsset
"""An upload read by its writer, ready to take filtered positions (``write``)."""


def carries_more_than_geometry(source: bytes, format: str) -> bool:
    """Whether a file holds anything the bare geometry loses: a GLB always (materials, nodes);
    an OBJ with UVs, normals or materials; a PLY with vertex properties beyond x, y, z or
    elements beyond vertices and faces."""
    if format in ("glb", "zip"):
        return True
    if format == "obj":
        return any(
            line.split()[:1] in ([b"vt"], [b"vn"], [b"mtllib"], [b"usemtl"])
            for line in bytes(source).splitlines()
        )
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
