"""Formats written by trimesh's exporters (OBJ, PLY, STL)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..intake.formats._trimesh import TRIMESH_LOCK
from . import MeshEncoder


def trimesh_encoder(file_type: str, **options) -> Callable[[np.ndarray], MeshEncoder]:
    """An ``encoder(faces)`` that writes ``file_type`` with trimesh (under its lock).

    ``options`` go to trimesh's exporter; a callable option is called with the vertices first.
    """

    def encoder(faces: np.ndarray) -> MeshEncoder:
        F = np.asarray(faces)

        def encode(V: np.ndarray) -> bytes:
            import trimesh  # (imported when a file is written: `import shapespectra` stays quick)

            V = np.asarray(V, dtype=np.float64)
            mesh = trimesh.Trimesh(V, F, process=False)
            given = {k: (v(V) if callable(v) else v) for k, v in options.items()}
            with TRIMESH_LOCK:
                data = mesh.export(file_type=file_type, **given)
            return data.encode() if isinstance(data, str) else data

        return encode

    return encoder
