"""Small meshes written out by hand, for the library's and the service's tests."""

from __future__ import annotations

import json

import numpy as np

TETRA_V = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
TETRA_F = "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n"
TETRA_OBJ = (TETRA_V + TETRA_F).encode()
"""A tetrahedron with outward faces, as OBJ."""


def gltf_with_buffer_uri(uri: str) -> bytes:
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype="<f4")
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": uri, "byteLength": positions.nbytes}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": positions.nbytes}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 4,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 1],
            }
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 4}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    return json.dumps(doc).encode()
