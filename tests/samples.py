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


def needle_obj() -> bytes:
    """A thin closed cylinder (radius 0.02, length 10): under m2 it collapses far sooner than a
    sphere of its area, so a step the service accepts can leave it no second step."""
    import trimesh

    needle = trimesh.creation.cylinder(radius=0.02, height=10, sections=16)
    return needle.export(file_type="obj").encode()


NEEDLE_FAILING_M2 = {"method": "m2", "params": {"schedule": "uniform", "dt": 0.5, "steps": 3}}
"""A request the service accepts for any mesh and the needle fails at its first step."""
