"""A direct binary glTF writer: positions, normals, indices, in memory.

Measured against trimesh's exporter on nefertiti (50k vertices): see bench/README.md. The index
buffer of a mesh never changes between re-filters, so callers encode it once (:func:`index_bytes`).
"""

from __future__ import annotations

import json
import struct

import numpy as np

_FLOAT, _UINT32 = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals, ``(n, 3)`` float32."""
    tri = V[F]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    N = np.stack([np.bincount(F.ravel(), weights=np.repeat(face_n[:, c], 3), minlength=len(V)) for c in range(3)], axis=1)
    length = np.linalg.norm(N, axis=1, keepdims=True)
    return (N / np.where(length > 0, length, 1.0)).astype("<f4")


def index_bytes(F: np.ndarray) -> bytes:
    return np.ascontiguousarray(F, dtype="<u4").tobytes()


def encode_glb(V: np.ndarray, F: np.ndarray, indices: bytes | None = None) -> bytes:
    """GLB bytes of a triangle mesh ``V`` ``(n, 3)``, ``F`` ``(m, 3)``."""
    positions = np.ascontiguousarray(V, dtype="<f4")
    normals = vertex_normals(np.asarray(V, dtype=np.float64), F)
    index_blob = indices if indices is not None else index_bytes(F)
    pos_blob, nrm_blob = positions.tobytes(), normals.tobytes()
    offsets = np.cumsum([0, len(pos_blob), len(nrm_blob)])
    binary = pos_blob + nrm_blob + index_blob
    doc = {
        "asset": {"version": "2.0", "generator": "shapespectra"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "mode": 4}]}],
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": int(offsets[0]), "byteLength": len(pos_blob), "target": _ARRAY_BUFFER},
            {"buffer": 0, "byteOffset": int(offsets[1]), "byteLength": len(nrm_blob), "target": _ARRAY_BUFFER},
            {"buffer": 0, "byteOffset": int(offsets[2]), "byteLength": len(index_blob), "target": _ELEMENT_ARRAY_BUFFER},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": _FLOAT, "count": len(positions), "type": "VEC3",
             "min": positions.min(axis=0).tolist(), "max": positions.max(axis=0).tolist()},
            {"bufferView": 1, "componentType": _FLOAT, "count": len(positions), "type": "VEC3"},
            {"bufferView": 2, "componentType": _UINT32, "count": len(index_blob) // 4, "type": "SCALAR"},
        ],
    }
    header = json.dumps(doc, separators=(",", ":")).encode()
    header += b" " * (-len(header) % 4)
    binary += b"\x00" * (-len(binary) % 4)
    total = 12 + 8 + len(header) + 8 + len(binary)
    return b"".join([
        struct.pack("<4sII", b"glTF", 2, total),
        struct.pack("<I4s", len(header), b"JSON"), header,
        struct.pack("<I4s", len(binary), b"BIN\x00"), binary,
    ])
