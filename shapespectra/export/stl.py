"""STL: binary, a triangle soup of float32 corners (trimesh's writer)."""

from . import EXPORT_FORMATS, ExportFormat
from ._trimesh import trimesh_encoder

EXPORT_FORMATS.register(
    ExportFormat(
        "stl",
        "model/stl",
        "STL, binary triangle soup",
        trimesh_encoder("stl"),
        rank=3,
        vertex_dtype="float32",
    )
)
