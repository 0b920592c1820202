"""GLB kept whole: the uploaded file written back with filtered positions (:class:`GlbAsset`).

Each of the file's own vertices moves to the filtered position of the cleaned vertex at its place
(:class:`~shapespectra.assets.VertexLocator`), the normals are recomputed, and every other byte of
the binary chunk stays as it was; in the JSON only the positions' ``min`` and ``max`` change.

A scene of several nodes is one shape, as the reader sees it (every primitive in world space,
node transforms applied); positions are written back in each node's local space. A mesh used by
several nodes (instancing) is written for the first node that uses it; tangents are recomputed
from the new positions and normals and the UVs (kept where there is no float32 TEXCOORD_0 and
NORMAL, saying so); skins and morph targets are kept as they were (the skin's bind pose is what
is filtered). What cannot be kept this way is said in :attr:`GlbAsset.notes`. A kept GLB is
written compressed by :mod:`.compression` (``GlbAsset.write(filtered, compression)``).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...assets import AssetError, Plan, VertexLocator, object_nbytes
from ...operators import vertex_normals
from . import container
from .container import FLOAT, INDEX_DTYPES

if TYPE_CHECKING:
    from .compression import GlbCompression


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
        return container.chunks(source)
    except container.NotAGlb as exc:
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
        kind = INDEX_DTYPES[self.gltf["accessors"][target.indices]["componentType"]]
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
        return container.glb_file(gltf, bytes(binary))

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
