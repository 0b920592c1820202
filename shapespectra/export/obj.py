"""OBJ: text ``v`` and ``f`` lines (trimesh's writer), to 1e-10 of the mesh's size."""

import numpy as np

from . import EXPORT_FORMATS, ExportFormat
from ._trimesh import trimesh_encoder


def decimals(V: np.ndarray) -> int:
    """Decimals that keep coordinates to 1e-10 of the mesh's extent (at least trimesh's 8)."""
    extent = float(np.ptp(V, axis=0).max()) if len(V) else 1.0
    return int(np.clip(np.ceil(10 - np.log10(max(extent, 1e-300))), 8, 20))


EXPORT_FORMATS.register(
    ExportFormat("obj", "model/obj", "Wavefront OBJ, text", trimesh_encoder("obj", digits=decimals), rank=1)
)
