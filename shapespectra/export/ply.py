"""PLY: binary little-endian, float32 positions (trimesh's writer)."""

from . import EXPORT_FORMATS, ExportFormat
from ._trimesh import trimesh_encoder

EXPORT_FORMATS.register(
    ExportFormat(
        "ply",
        "application/x-ply",
        "Stanford PLY, binary, float32",
        trimesh_encoder("ply"),
        rank=2,
        vertex_dtype="float32",
    )
)
