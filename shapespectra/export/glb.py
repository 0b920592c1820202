"""GLB: binary glTF 2.0, written directly: positions, area-weighted normals, indices, a material.

Every GLB the project writes comes from here (the re-filter, mesh downloads, the command line,
batches). The faces never change between re-filters of one decomposition, so :class:`GlbEncoder`
prepares everything that depends on them once (against trimesh's exporter: bench/README.md).
The output passes the Khronos glTF validator with no errors, warnings or hints.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import scipy.sparse as sp

from . import EXPORT_FORMATS, ExportFormat

_FLOAT, _UINT32 = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963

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


class GlbEncoder:
    """Encodes meshes of one fixed face list; the face-dependent parts are built once.

    Parameters
    ----------
    F : (m, 3) int faces
    """

    def __init__(self, F: np.ndarray):
        F = np.ascontiguousarray(F, dtype=np.int32)
        self.faces = F
        self._corners = [np.ascontiguousarray(F[:, i]) for i in range(3)]
        self._incidence: sp.csr_matrix | None = None
        self.indices = F.astype("<u4").tobytes()

    def _vertex_faces(self, n: int) -> sp.csr_matrix:
        """``(n, m)`` vertex-face incidence: sums face normals into vertices with one sparse product."""
        if self._incidence is None or self._incidence.shape[0] != n:
            F = self.faces
            self._incidence = sp.csr_matrix(
                (np.ones(F.size, np.float32), (F.ravel(), np.repeat(np.arange(len(F)), 3))), shape=(n, len(F))
            )
        return self._incidence

    def normals(self, VT: np.ndarray) -> np.ndarray:
        """Area-weighted unit vertex normals ``(n, 3)`` float32 of float32 vertices ``VT`` ``(3, n)``."""
        p0 = VT[:, self._corners[0]]
        a = VT[:, self._corners[1]] - p0
        b = VT[:, self._corners[2]] - p0
        face_n = np.empty((len(self.faces), 3), np.float32)
        face_n[:, 0] = a[1] * b[2] - a[2] * b[1]
        face_n[:, 1] = a[2] * b[0] - a[0] * b[2]
        face_n[:, 2] = a[0] * b[1] - a[1] * b[0]
        N = self._vertex_faces(VT.shape[1]) @ face_n
        length = np.sqrt(np.einsum("ij,ij->i", N, N))
        N /= np.maximum(length, 1e-30)[:, None]
        N[length < 1e-30] = (0.0, 0.0, 1.0)  # a vertex of only degenerate faces, or of none: any unit vector
        return N.astype("<f4", copy=False)

    def encode(self, V: np.ndarray) -> bytes:
        """GLB bytes of vertices ``V`` ``(n, 3)`` with this encoder's faces."""
        positions = np.ascontiguousarray(V, dtype="<f4")
        VT = np.ascontiguousarray(positions.T)  # row-wise reductions and gathers are much faster
        bounds = (VT.min(axis=1).tolist(), VT.max(axis=1).tolist())
        return _glb(positions, self.normals(VT), self.indices, bounds)


def _glb(positions: np.ndarray, normals: np.ndarray, index_blob: bytes, bounds: tuple[list, list]) -> bytes:
    sizes = [positions.nbytes, normals.nbytes, len(index_blob)]
    offsets = np.cumsum([0] + sizes)
    doc = {
        "asset": {"version": "2.0", "generator": "shapespectra"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "material": 0, "mode": 4}
                ]
            }
        ],
        "materials": [MATERIAL],
        "buffers": [{"byteLength": int(offsets[-1])}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": int(offsets[i]), "byteLength": sizes[i], "target": target}
            for i, target in enumerate((_ARRAY_BUFFER, _ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER))
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": _FLOAT,
                "count": len(positions),
                "type": "VEC3",
                "min": bounds[0],
                "max": bounds[1],
            },
            {"bufferView": 1, "componentType": _FLOAT, "count": len(positions), "type": "VEC3"},
            {"bufferView": 2, "componentType": _UINT32, "count": len(index_blob) // 4, "type": "SCALAR"},
        ],
    }
    header = json.dumps(doc, separators=(",", ":")).encode()
    header += b" " * (-len(header) % 4)
    pad = b"\x00" * (-int(offsets[-1]) % 4)
    binary_length = int(offsets[-1]) + len(pad)
    total = 12 + 8 + len(header) + 8 + binary_length
    return b"".join(
        [
            struct.pack("<4sII", b"glTF", 2, total),
            struct.pack("<I4s", len(header), b"JSON"),
            header,
            struct.pack("<I4s", binary_length, b"BIN\x00"),
            memoryview(positions).cast("B"),
            memoryview(normals).cast("B"),
            index_blob,
            pad,
        ]
    )


EXPORT_FORMATS.register(
    ExportFormat(
        "glb",
        "model/gltf-binary",
        "binary glTF 2.0 with normals",
        lambda faces: GlbEncoder(faces).encode,
        rank=0,
        vertex_dtype="float32",
    )
)
