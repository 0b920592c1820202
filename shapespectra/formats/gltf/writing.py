"""GLB: binary glTF 2.0, written directly: positions, area-weighted normals, indices, a material.

Every GLB the project writes comes from here (the re-filter, mesh downloads, the command line,
batches). The faces never change between re-filters of one decomposition, so :class:`GlbEncoder`
prepares everything that depends on them once.
Three encodings (:data:`COMPRESSIONS`):

* ``"none"``: float32 positions and normals, uint32 indices; every glTF reader takes it;
* ``"quantize"`` (``KHR_mesh_quantization``): positions as uint16 on a grid of the bounding box's
  longest side / 65535 (the node's uniform scale and translation map them back: at most 7.6e-6
  of that side off), normals as normalised int8, indices as uint16 where they fit: half the
  bytes (nefertiti: 1.20 MB of 2.40);
* ``"meshopt"`` (``EXT_meshopt_compression`` over the quantised data): meshoptimizer's vertex and
  index codecs, the faces reordered once for the vertex cache (the same triangles): a quarter of
  the bytes (0.60 MB), decoded by three.js's ``MeshoptDecoder``, glTF-Transform and Babylon.js.

Every output passes the Khronos glTF validator with no errors, warnings or hints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import ParameterError
from . import container as glb
from .container import ARRAY_BUFFER, BYTE, ELEMENT_ARRAY_BUFFER, FLOAT, UNSIGNED_INT, UNSIGNED_SHORT
from .normals import normals_and_bounds

MATERIAL = {
    "name": "shapespectra",
    "pbrMetallicRoughness": {
        "baseColorFactor": [0.72, 0.76, 0.81, 1.0],
        "metallicFactor": 0.0,
        "roughnessFactor": 0.6,
    },
    "doubleSided": True,
}
"""A matte light grey, both sides lit (glTF's default material is fully metallic, which renders
black without an environment; scans are often open)."""


COMPRESSIONS = ("none", "quantize", "meshopt")
"""The GLB encodings, plainest first (see the module docstring)."""

GRID = 65535
"""Quantisation steps along the bounding box's longest side."""

MESHOPT_EXTRA = "pip install 'shapespectra[meshopt]'"
"""What installs ``"meshopt"``'s codec: the ``meshoptimizer`` package, an optional extra (it ships
no wheels and needs a C++ compiler to install)."""


def meshoptimizer_module():
    """The ``meshoptimizer`` module (0.12 s to import: only where it is used).

    Raises
    ------
    ParameterError
        on ``compress`` when it is not installed, naming the extra that installs it (the service
        answers it as a 422).
    """
    try:
        import meshoptimizer
    except ImportError:
        raise ParameterError(
            "compress",
            f"meshopt needs the meshoptimizer package, which is not installed here ({MESHOPT_EXTRA}); "
            "quantize or none are written without it",
        ) from None
    return meshoptimizer


def grid_step(low: np.ndarray, high: np.ndarray) -> np.float32:
    """The quantisation step of positions within the box ``low``, ``high`` ``(3,)`` float32: the
    box's longest side / :data:`GRID` (a flat or empty box gets a tiny positive step)."""
    return np.float32(max(float((high - low).max()), 1e-30) / GRID)


def position_grid(
    positions: np.ndarray, low: np.ndarray, high: np.ndarray
) -> tuple[np.ndarray, np.float32, list[int]]:
    """Float32 ``positions`` ``(n, 3)`` within ``low``, ``high`` ``(3,)`` on the grid of
    ``KHR_mesh_quantization``: ``(n, 4)`` uint16 (stride 8: glTF aligns vertex attributes to 4
    bytes; the fourth column 0), the step (the node's uniform scale; ``low`` its translation) and
    the grid's top corner ``(3,)`` (the accessor's ``max``; its ``min`` is 0)."""
    step = grid_step(low, high)
    grid = np.zeros((len(positions), 4), "<u2")
    grid[:, :3] = np.rint((positions - low) / step)
    return grid, step, np.rint((high - low) / step).astype(int).tolist()


def snorm8(values: np.ndarray) -> np.ndarray:
    """Unit vectors ``(n, 3)`` (normals) or ``(n, 4)`` (tangents, w = +-1) as normalised int8,
    ``(n, 4)`` (padded to 4 bytes: the fourth column 0 for normals)."""
    packed = np.zeros((len(values), 4), "i1")
    packed[:, : values.shape[1]] = np.rint(values * 127)
    return packed


def unorm16(values: np.ndarray) -> np.ndarray:
    """Values in [0, 1] ``(n, k)`` (texture coordinates) as normalised uint16 ``(n, k)``: at most
    0.5 / 65535 off."""
    return np.rint(np.asarray(values, np.float64) * 65535).astype("<u2")


class GlbEncoder:
    """Encodes meshes of one fixed face list; the face-dependent parts are built once.

    Parameters
    ----------
    F : (m, 3) int faces
    compress : one of :data:`COMPRESSIONS`
    """

    def __init__(self, F: np.ndarray, compress: str = "none"):
        if compress not in COMPRESSIONS:
            raise ParameterError("compress", f"must be one of {', '.join(COMPRESSIONS)}, got {compress!r}")
        self.compress = compress
        if compress == "meshopt":
            meshoptimizer = meshoptimizer_module()
        F = np.ascontiguousarray(F, dtype=np.int32)
        if compress == "meshopt" and F.size:
            reordered = np.empty(F.size, np.uint32)
            meshoptimizer.optimize_vertex_cache(
                reordered, F.ravel().astype(np.uint32), F.size, int(F.max()) + 1
            )
            F = reordered.astype(np.int32).reshape(-1, 3)
        self.faces = F
        small = compress != "none" and (not F.size or F.max() < 65535)
        self.index_type = UNSIGNED_SHORT if small else UNSIGNED_INT
        indices = F.astype("<u2" if small else "<u4").ravel()
        if compress == "meshopt":
            meshoptimizer.encode_index_version(1)
            self.indices = View(
                meshoptimizer.encode_index_buffer(
                    indices.astype(np.uint32), F.size, int(F.max()) + 1 if F.size else 0
                ),
                indices.nbytes,
                indices.itemsize,
                F.size,
                "TRIANGLES",
            )
        else:
            self.indices = View(indices.tobytes(), indices.nbytes, None, F.size)

    def __call__(self, V: np.ndarray) -> bytes:
        return self.encode(V)

    def encode(self, V: np.ndarray) -> bytes:
        """GLB bytes of vertices ``V`` ``(n, 3)`` with this encoder's faces."""
        positions = np.ascontiguousarray(V, dtype="<f4")
        normals, low, high = normals_and_bounds(positions, self.faces)
        n = len(positions)
        if self.compress == "none":
            return _glb(
                [
                    View(_raw(positions), positions.nbytes, 12, n),
                    View(_raw(normals), normals.nbytes, 12, n),
                ],
                [FLOAT, FLOAT],
                self.indices,
                self.index_type,
                (low.tolist(), high.tolist()),
                node={},
            )
        grid, step, top = position_grid(positions, low, high)
        views = [grid, snorm8(normals)]
        if self.compress == "meshopt":
            meshoptimizer = meshoptimizer_module()
            meshoptimizer.encode_vertex_version(0)  # EXT_meshopt_compression's vertex codec
            views = [
                View(
                    meshoptimizer.encode_vertex_buffer(a, n, a.itemsize * 4),
                    a.nbytes,
                    a.itemsize * 4,
                    n,
                    "ATTRIBUTES",
                )
                for a in views
            ]
        else:
            views = [View(_raw(a), a.nbytes, a.itemsize * 4, n) for a in views]
        return _glb(
            views,
            [UNSIGNED_SHORT, BYTE],
            self.indices,
            self.index_type,
            ([0, 0, 0], top),
            node={"translation": low.tolist(), "scale": [float(step)] * 3},
        )


def _raw(array: np.ndarray) -> memoryview:
    """The bytes of a C-contiguous array without a copy (the GLB's join makes the one copy)."""
    return memoryview(array).cast("B")


@dataclass(frozen=True)
class View:
    """One buffer view's bytes: raw, or meshopt-compressed (``mode``) standing for ``length`` bytes."""

    data: bytes | memoryview
    length: int
    stride: int | None
    count: int
    mode: str | None = None


def _glb(
    attributes: list[View],
    types: list[int],
    indices: View,
    index_type: int,
    bounds: tuple[list, list],
    node: dict,
) -> bytes:
    """A GLB of one primitive: POSITION and NORMAL ``attributes`` of component ``types``, indices."""
    compressed = indices.mode is not None
    quantized = types[0] != FLOAT
    chunks, views, stored, fallback = [], [], 0, 0
    for view, target in zip(
        [*attributes, indices], (ARRAY_BUFFER, ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER), strict=True
    ):
        entry = {"buffer": 1 if compressed else 0, "byteOffset": fallback if compressed else stored}
        entry.update(byteLength=view.length, target=target)
        if view.stride is not None and target == ARRAY_BUFFER and quantized:
            entry["byteStride"] = view.stride
        if compressed:
            entry["extensions"] = {
                "EXT_meshopt_compression": {
                    "buffer": 0,
                    "byteOffset": stored,
                    "byteLength": len(view.data),
                    "byteStride": view.stride,
                    "count": view.count,
                    "mode": view.mode,
                }
            }
            fallback += view.length + (-view.length % 4)
        views.append(entry)
        chunks += [view.data, b"\x00" * (-len(view.data) % 4)]
        stored += len(view.data) + (-len(view.data) % 4)
    buffers = [{"byteLength": stored}]
    extensions = []
    if quantized:
        extensions.append("KHR_mesh_quantization")
    if compressed:
        extensions.append("EXT_meshopt_compression")
        buffers.append(
            {"byteLength": fallback, "extensions": {"EXT_meshopt_compression": {"fallback": True}}}
        )
    count = attributes[0].count
    doc = {
        "asset": {"version": "2.0", "generator": "shapespectra"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, **node}],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "material": 0, "mode": 4}
                ]
            }
        ],
        "materials": [MATERIAL],
        "buffers": buffers,
        "bufferViews": views,
        "accessors": [
            {
                "bufferView": 0,
                "componentType": types[0],
                "count": count,
                "type": "VEC3",
                "min": bounds[0],
                "max": bounds[1],
            },
            {"bufferView": 1, "componentType": types[1], "count": count, "type": "VEC3"}
            | ({"normalized": True} if quantized else {}),
            {"bufferView": 2, "componentType": index_type, "count": indices.count, "type": "SCALAR"},
        ],
    }
    if extensions:
        doc["extensionsUsed"] = doc["extensionsRequired"] = extensions
    return b"".join(
        [
            glb.head(glb.json_text(doc), stored),
            *chunks,
        ]
    )
