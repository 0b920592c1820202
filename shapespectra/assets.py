"""Assets kept whole: the filtered shape written back into the file it came from.

The flow runs on the cleaned mesh, whose vertices were merged by position (:mod:`.mesh`): UV,
colour and normal seams split one surface point into several vertices of a file, and the flow
must not tear them apart. An asset, the uploaded file itself, keeps everything else: its vertex
layout, its materials and textures, its nodes. :class:`GlbAsset` moves each of the file's own
vertices to the filtered position of the cleaned vertex at its place (the merge is by position,
so every vertex of the file finds the one it was merged into, and the vertices of a seam move
together), recomputes the normals and leaves every other byte of the binary chunk as it was; in
the JSON only the positions' ``min`` and ``max`` change.

glTF binary (GLB) is kept this way. A scene of several nodes is one shape, as the reader sees it
(every primitive in world space, node transforms applied); positions are written back in each
node's local space. A mesh used by several nodes (instancing) is written for the first node that
uses it; tangents, skins and morph targets are kept as they were (the skin's bind pose is what
is filtered). What cannot be kept this way is said in :attr:`GlbAsset.notes`, and a file that
cannot be kept at all raises :class:`AssetError` (the caller writes bare geometry instead).
"""

from __future__ import annotations

import json
import struct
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
        self.notes: list[str] = []
        locator = VertexLocator(cleaned)
        self._targets = self._primitives(locator)

    @property
    def nbytes(self) -> int:
        """Memory held: the binary chunk and the vertex map."""
        return len(self.binary) + sum(t.where.nbytes for t in self._targets)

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
                    )
                )
                if "TANGENT" in attributes:
                    self.notes.append(f"tangents of mesh {mesh_index} kept from the input (not recomputed)")
        return targets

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
