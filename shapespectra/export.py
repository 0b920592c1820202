"""Writing meshes: GLB (with normals), OBJ, PLY, STL, through trimesh."""

from __future__ import annotations

import os

import numpy as np
import trimesh

from .errors import ParameterError
from .mesh import TRIMESH_LOCK

EXPORT_FORMATS = ("glb", "obj", "ply", "stl")


def export_mesh(vertices: np.ndarray, faces: np.ndarray, format: str = "glb") -> bytes:
    """Encode a mesh ``(n, 3)``, ``(m, 3)`` as file bytes of ``format``."""
    fmt = format.lower().lstrip(".")
    if fmt not in EXPORT_FORMATS:
        raise ParameterError("format", f"must be one of {', '.join(EXPORT_FORMATS)}, got {format!r}")
    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces), process=False)
    with TRIMESH_LOCK:
        data = (
            mesh.export(file_type=fmt, include_normals=True) if fmt == "glb" else mesh.export(file_type=fmt)
        )
    return data.encode() if isinstance(data, str) else data


def write_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write a mesh to ``path``, the format taken from its suffix."""
    suffix = os.path.splitext(os.fspath(path))[1]
    data = export_mesh(vertices, faces, suffix or "glb")
    with open(path, "wb") as fh:
        fh.write(data)
